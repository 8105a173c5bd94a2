//! The simulator's camera view: geometry of the projection, occlusion, and whether a real
//! detector sees the composited pedestrian.

mod support;

use camera::sim::{Renderer, Scene, SpriteSet};
use camera::{params::Intrinsics, SimViewParams, VTEST_AVI};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use opencv::core::{Mat, Rect, Size, Vector};
use opencv::prelude::*;
use shared_types::{SimTruth, Stamp};
use std::sync::{Arc, OnceLock};
use support::{look_at, palette, tree};
use world::geometry::{AxisAlignedBox, Primitive, Sphere, VerticalCylinder};

const W: u32 = 640;
const H: u32 = 480;

fn sprites() -> Arc<SpriteSet> {
    static SET: OnceLock<Arc<SpriteSet>> = OnceLock::new();
    SET.get_or_init(|| {
        assert!(
            std::path::Path::new(VTEST_AVI).exists(),
            "{VTEST_AVI} is missing: install Debian's opencv-doc (.ci/run does)"
        );
        Arc::new(SpriteSet::extract(std::path::Path::new(VTEST_AVI)).unwrap())
    })
    .clone()
}

fn default_params() -> SimViewParams {
    toml::from_str::<SimViewParams>("").unwrap()
}

fn intrinsics() -> Intrinsics {
    default_params().intrinsics(W, H)
}

/// A W x H renderer of `scene` with the default parameters.
fn renderer_of(scene: Scene) -> Renderer {
    Renderer::new(
        W,
        H,
        intrinsics(),
        palette(&default_params()),
        scene,
        sprites(),
    )
    .unwrap()
}

/// A renderer of `primitives` on flat ground.
fn renderer(primitives: Vec<Primitive>) -> Renderer {
    renderer_of(Scene {
        primitives,
        terrain: None,
    })
}

fn truth(eye: [f64; 3], q: [f64; 4], actor: [f64; 3], yaw: f64) -> SimTruth {
    SimTruth {
        stamp: Stamp {
            seq: 1,
            t_origin_ns: 1_000_000_000,
            t_publish_ns: 1_000_000_000,
        },
        t_sim_s: 0.0,
        drone_pos_enu_m: eye,
        drone_vel_enu_m_s: [0.0; 3],
        drone_acc_enu_m_s2: [0.0; 3],
        drone_q_enu_flu: q,
        camera_q_enu_flu: q,
        actor_pos_enu_m: actor,
        actor_yaw_enu_rad: yaw,
        actor_height_m: 1.8,
        actor_kind: 0,
        offboard: 0,
        _pad: [0; 6],
        setpoint: Default::default(),
    }
}

/// The bounding box of pixels that differ between two images by more than 40 in a channel.
fn changed_box(a: &Mat, b: &Mat) -> Option<(usize, usize, usize, usize)> {
    let (a, b) = (a.data_bytes().unwrap(), b.data_bytes().unwrap());
    let (mut u0, mut u1, mut v0, mut v1) = (usize::MAX, 0, usize::MAX, 0);
    for (i, (p, q)) in a.chunks_exact(3).zip(b.chunks_exact(3)).enumerate() {
        if p.iter().zip(q).any(|(x, y)| x.abs_diff(*y) > 40) {
            let (u, v) = (i % W as usize, i / W as usize);
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        }
    }
    (u0 <= u1).then_some((u0, u1, v0, v1))
}

/// The camera 0.9 m up, level, looking east.
const EYE_LOW: [f64; 3] = [0.0, 0.0, 0.9];
const LEVEL: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

/// From `EYE_LOW`, level: the view with the actor out of it (20 m behind the camera), then with
/// the actor 10 m straight ahead, yawed `yaw_rad`.
fn views_without_and_with_actor(r: &mut Renderer, yaw_rad: f64) -> (Mat, Mat) {
    let without = r
        .render(&truth(EYE_LOW, LEVEL, [-20.0, 0.0, 0.0], 0.0))
        .unwrap()
        .clone();
    let with = r
        .render(&truth(EYE_LOW, LEVEL, [10.0, 0.0, 0.0], yaw_rad))
        .unwrap()
        .clone();
    (without, with)
}

#[test]
fn actor_straight_ahead_at_10_m_is_centred_with_the_expected_pixel_height() {
    let mut r = renderer(vec![]);
    let (empty, with_actor) = views_without_and_with_actor(&mut r, 1.0);
    let (u0, u1, v0, v1) = changed_box(&empty, &with_actor).expect("the actor is drawn");
    let expected = intrinsics().fy * 1.8 / 10.0;
    let height = (v1 - v0 + 1) as f64;
    assert!(
        (height - expected).abs() <= 0.1 * expected,
        "height {height} px, expected {expected:.1} px"
    );
    let (uc, vc) = (0.5 * (u0 + u1) as f64, 0.5 * (v0 + v1) as f64);
    assert!((uc - 320.0).abs() < 0.1 * expected, "centre u {uc}");
    assert!((vc - 240.0).abs() < 0.1 * expected, "centre v {vc}");
    let seen = r.actor_in_view();
    assert!((seen.depth_m - 10.0).abs() < 1e-6, "{seen:?}");
    assert!(seen.pixels_drawn > 500, "{seen:?}");
}

#[test]
fn actor_behind_a_box_is_not_drawn() {
    let wall = Primitive::Box(AxisAlignedBox {
        center: Vector3::new(5.0, 0.0, 2.0),
        half_extents: Vector3::new(0.5, 2.0, 2.0),
    });
    let mut r = renderer(vec![wall]);
    let (empty, hidden) = views_without_and_with_actor(&mut r, 0.0);
    let seen = r.actor_in_view();
    assert!(
        seen.pixels_in_image > 500,
        "the actor is in the frame: {seen:?}"
    );
    assert_eq!(seen.pixels_drawn, 0, "{seen:?}");
    assert_eq!(changed_box(&empty, &hidden), None);
    // Beside the wall (the line of sight passes 1 m clear of its end), the actor is drawn.
    r.render(&truth(EYE_LOW, LEVEL, [10.0, 6.0, 0.0], 0.0))
        .unwrap();
    assert!(r.actor_in_view().pixels_drawn > 500);
}

#[test]
fn actor_partly_behind_a_trunk_is_cut_per_pixel() {
    let trunk = Primitive::Cylinder(VerticalCylinder {
        center_xy: Vector2::new(6.0, 0.0),
        radius: 0.12,
        z_min: 0.0,
        z_max: 3.0,
    });
    let mut r = renderer(vec![trunk]);
    r.render(&truth(EYE_LOW, LEVEL, [10.0, 0.0, 0.0], 0.0))
        .unwrap();
    let seen = r.actor_in_view();
    assert!(
        seen.pixels_drawn > 0 && seen.pixels_drawn < seen.pixels_in_image,
        "{seen:?}"
    );
}

#[test]
fn camera_pitched_up_sees_sky_only() {
    let tree = Primitive::Sphere(Sphere {
        center: Vector3::new(8.0, 2.0, 3.0),
        radius: 1.5,
    });
    let mut r = renderer(vec![tree]);
    // Pitched up 60 degrees: the lower edge of a 60 degree view is 30 degrees above the
    // horizon, over the tree's crown (19 degrees up from the camera).
    let q = UnitQuaternion::from_euler_angles(0.0, -60f64.to_radians(), 0.3);
    let img = r
        .render(&truth(
            [0.0, 0.0, 2.0],
            [q.w, q.i, q.j, q.k],
            [10.0, 0.0, 0.0],
            0.0,
        ))
        .unwrap()
        .clone();
    for v in 0..H as usize {
        for u in 0..W as usize {
            assert!(
                r.depth_at(u, v).is_infinite(),
                "pixel ({u}, {v}) hit something"
            );
        }
    }
    let px = img.data_bytes().unwrap();
    assert!(px.chunks_exact(3).all(|p| p[0] > p[2]), "sky is blue");
    // Brighter toward the horizon (bottom of the image).
    let row_mean = |v: usize| {
        px[v * W as usize * 3..(v + 1) * W as usize * 3]
            .iter()
            .map(|&b| b as u32)
            .sum::<u32>()
    };
    assert!(row_mean(H as usize - 1) > row_mean(0));
    assert_eq!(r.actor_in_view().pixels_in_image, 0);
}

fn hog() -> opencv::objdetect::HOGDescriptor {
    let mut hog = opencv::objdetect::HOGDescriptor::default().unwrap();
    hog.set_svm_detector(opencv::objdetect::HOGDescriptor::get_default_people_detector().unwrap());
    hog
}

/// Whether HOG finds a person overlapping `truth_box`; `upscale` enlarges the image first (the
/// default detector's window holds a ~96 px tall person).
fn hog_finds(
    hog: &opencv::objdetect::HOGDescriptor,
    img: &Mat,
    truth_box: Rect,
    upscale: f64,
) -> bool {
    let mut big = Mat::default();
    let input = if upscale > 1.0 {
        opencv::imgproc::resize(
            img,
            &mut big,
            Size::default(),
            upscale,
            upscale,
            opencv::imgproc::INTER_LINEAR,
        )
        .unwrap();
        &big
    } else {
        img
    };
    let mut found = Vector::<Rect>::new();
    hog.detect_multi_scale(
        input,
        &mut found,
        0.0,
        Size::new(8, 8),
        Size::new(16, 16),
        1.05,
        2.0,
        false,
    )
    .unwrap();
    found.iter().any(|d| {
        let d = Rect::new(
            (d.x as f64 / upscale) as i32,
            (d.y as f64 / upscale) as i32,
            (d.width as f64 / upscale) as i32,
            (d.height as f64 / upscale) as i32,
        );
        let inter = (d & truth_box).area() as f64;
        let union = (d.area() + truth_box.area()) as f64 - inter;
        inter / union > 0.3 || (inter / truth_box.area() as f64) > 0.6
    })
}

/// A park: trees (crown + trunk) and a building, the camera orbiting an actor who walks.
fn park() -> Vec<Primitive> {
    let mut p = Vec::new();
    for (x, y) in [
        (-15.0, 12.0),
        (18.0, -10.0),
        (25.0, 14.0),
        (-20.0, -16.0),
        (5.0, 25.0),
    ] {
        p.extend(tree(x, y));
    }
    p.push(Primitive::Box(AxisAlignedBox {
        center: Vector3::new(-30.0, 0.0, 6.0),
        half_extents: Vector3::new(5.0, 10.0, 6.0),
    }));
    p
}

/// HOG's default people detector finds a person about 96 px tall or more in its 64x128 window;
/// upscaling the image 2x first (as one does for small people) halves that.
const HOG_NATIVE_MIN_PX: i32 = 85;
const HOG_UPSCALED_MIN_PX: i32 = 50;

#[test]
fn hog_people_detector_finds_the_rendered_actor() {
    let mut r = renderer(park());
    let hog = hog();
    // (distance, actor height px, found natively, found 2x upscaled)
    let mut frames = Vec::new();
    let mut saved = false;
    for (k, distance) in [6.0, 8.0, 9.0, 10.0, 12.0, 14.0].into_iter().enumerate() {
        for pose in 0..6 {
            // The actor walks along +x; the camera looks from the side or obliquely, 3 m up.
            let walked = 0.3 * (pose * 4 + k) as f64;
            let actor = Vector3::new(walked, 0.0, 0.0);
            let bearing = (-90.0 + 25.0 * pose as f64 - 60.0).to_radians();
            let eye = actor + Vector3::new(distance * bearing.cos(), distance * bearing.sin(), 3.0);
            let target = actor + Vector3::new(0.0, 0.0, 1.0);
            // Advance the walk cycle to this pose's phase.
            for step in 0..=pose * 3 {
                let a = actor - Vector3::new(0.14 * (pose * 3 - step) as f64, 0.0, 0.0);
                r.render(&truth(eye.into(), look_at(eye, target), a.into(), 0.0))
                    .unwrap();
            }
            let img = r.image().clone();
            let seen = r.actor_in_view();
            let bbox = seen.bbox.expect("actor in view");
            assert_eq!(seen.pixels_drawn, seen.pixels_in_image, "unoccluded");
            if !saved && distance == 10.0 {
                opencv::imgcodecs::imwrite_def("/tmp/cinepilot_sim_view.png", &img).unwrap();
                saved = true;
            }
            frames.push((
                distance,
                bbox.height,
                hog_finds(&hog, &img, bbox, 1.0),
                hog_finds(&hog, &img, bbox, 2.0),
            ));
        }
    }
    for d in [6.0, 8.0, 9.0, 10.0, 12.0, 14.0] {
        let at: Vec<_> = frames.iter().filter(|f| f.0 == d).collect();
        let mean_h = at.iter().map(|f| f.1 as f64).sum::<f64>() / at.len() as f64;
        let native = at.iter().filter(|f| f.2).count();
        let up = at.iter().filter(|f| f.3).count();
        let n = at.len();
        eprintln!("distance {d:>4} m, actor {mean_h:>5.1} px tall: HOG native {native}/{n}, 2x upscaled {up}/{n}");
    }
    let rate = |min_px: i32, found: fn(&(f64, i32, bool, bool)) -> bool| {
        let big: Vec<_> = frames.iter().filter(|f| f.1 >= min_px).collect();
        assert!(!big.is_empty());
        (big.iter().filter(|f| found(f)).count(), big.len())
    };
    let (hits, n) = rate(HOG_NATIVE_MIN_PX, |f| f.2);
    assert!(
        hits * 10 >= n * 9,
        "HOG found the actor (>= {HOG_NATIVE_MIN_PX} px) in {hits}/{n} frames"
    );
    let (hits, n) = rate(HOG_UPSCALED_MIN_PX, |f| f.3);
    assert!(
        hits * 10 >= n * 9,
        "HOG on the 2x image found the actor (>= {HOG_UPSCALED_MIN_PX} px) in {hits}/{n} frames"
    );
}

#[test]
fn sprite_cache_gives_back_the_same_people() {
    let set = sprites();
    assert!(!set.tracks.is_empty());
    let dir = tempfile::tempdir().unwrap();
    set.save(dir.path()).unwrap();
    let back = SpriteSet::load(dir.path())
        .unwrap()
        .expect("a complete cache");
    assert_eq!(back.tracks.len(), set.tracks.len());
    for (a, b) in set.tracks.iter().zip(&back.tracks) {
        assert_eq!(a.frames.len(), b.frames.len());
        assert_eq!(a.height_px, b.height_px);
        for (s, t) in a.frames.iter().zip(&b.frames) {
            assert_eq!(s.bgr.data_bytes().unwrap(), t.bgr.data_bytes().unwrap());
            assert_eq!(s.alpha.data_bytes().unwrap(), t.alpha.data_bytes().unwrap());
            assert_eq!(s.anchor_x, t.anchor_x);
        }
    }
    let empty = tempfile::tempdir().unwrap();
    assert!(SpriteSet::load(empty.path()).unwrap().is_none());
}

#[test]
fn a_ridge_of_the_height_map_hides_the_actor_behind_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ridge.txt");
    // 1 m cells from (-20, -20); a 3 m ridge along x = 5.
    let mut text = String::from("cell_size 1\norigin -20 -20\n");
    for _row in 0..41 {
        let row: Vec<String> = (0..41)
            .map(|c| if c - 20 == 5 { "3.0" } else { "0.0" }.to_string())
            .collect();
        text.push_str(&row.join(" "));
        text.push('\n');
    }
    std::fs::write(&path, text).unwrap();
    let terrain = world::map::heightmap::load_text(&path).unwrap();
    let mut r = renderer_of(Scene {
        primitives: vec![],
        terrain: Some(terrain),
    });
    r.render(&truth(EYE_LOW, LEVEL, [10.0, 0.0, 0.0], 0.0))
        .unwrap();
    let seen = r.actor_in_view();
    assert!(seen.pixels_in_image > 500, "{seen:?}");
    assert_eq!(seen.pixels_drawn, 0, "the ridge hides the actor: {seen:?}");
    // The ridge's face straight ahead is about 4.5 m away; from 10 m up it no longer hides.
    let d = r.depth_at(320, 250);
    assert!((4.0..5.0).contains(&d), "depth straight ahead {d}");
    let eye = Vector3::new(0.0, 0.0, 10.0);
    let target = Vector3::new(10.0, 0.0, 1.0);
    r.render(&truth(
        eye.into(),
        look_at(eye, target),
        [10.0, 0.0, 0.0],
        0.0,
    ))
    .unwrap();
    assert!(
        r.actor_in_view().pixels_drawn > 200,
        "{:?}",
        r.actor_in_view()
    );
}

#[test]
fn sim_source_waits_for_truth_then_stamps_frames_with_the_truth_time() {
    use camera::FrameSource;
    let params = default_params();
    let mut src =
        camera::SimSource::open(&params, W, H, std::path::Path::new("x.toml"), sprites()).unwrap();
    let t0 = 5_000_000_000;
    assert!(!src.due(t0), "nothing to render before truth");
    let mut t = truth([0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0], [10.0, 0.0, 0.0], 0.0);
    t.stamp.t_origin_ns = t0 - 1_000_000;
    src.set_truth(&t);
    assert!(src.due(t0));
    let c = src.capture(t0).unwrap();
    assert_eq!(c.t_capture_ns, t0 - 1_000_000);
    assert_eq!((c.image.cols(), c.image.rows()), (640, 480));
    assert_eq!(src.late(), 0);
    let period = 1_000_000_000 / 30;
    assert!(
        !src.due(t0 + period / 3),
        "the next frame is a period later"
    );
    // Four periods later with the same truth: two frame slots were missed, the truth is stale.
    let c = src.capture(t0 + 4 * period).unwrap();
    assert_eq!(c.source_index, 3);
    assert_eq!(src.dropped(), 2);
    assert_eq!(src.late(), 1);
}

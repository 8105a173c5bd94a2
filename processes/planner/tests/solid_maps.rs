//! Maps that are solid where the world is, as the planner meets them: walking shots planned on a
//! sparse terrain cloud (hills, a ridge and a cliff sampled every 1.5 m, much coarser than the
//! voxels) and on a simulated LiDAR scan of boxes, J_occ on and off. No plan goes below the true
//! surface plus the drone's radius, and the planner's own verdict on each sight line agrees with
//! a line-of-sight check against the true world.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Vector3;
use planner::map::BuildDistanceMap;
use planner::sight::line_of_sight_is_clear;
use planner::{
    actor, DroneState, PlanRequest, Planner, PlannerConfig, Shot, ShotParams, ShotScale,
    SignedDistanceMap,
};
use world::MapSpec;

/// The true ground: two hills, a ridge running north-east, and a 5 m cliff along x = 30 m.
fn ground(x: f64, y: f64) -> f64 {
    let hill = |cx: f64, cy: f64, h: f64, w: f64| {
        h * (-((x - cx).powi(2) + (y - cy).powi(2)) / (w * w)).exp()
    };
    let ridge = 4.0 * (-((x - 0.6 * y + 10.0).powi(2)) / 30.0).exp();
    let cliff = if x > 30.0 { 5.0 } else { 0.0 };
    hill(10.0, 15.0, 8.0, 14.0) + hill(-25.0, -20.0, 6.0, 10.0) + ridge + cliff
}

/// A tiny deterministic generator, so every run flies the same 50 shots.
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

fn write_xyz(dir: &Path, name: &str, points: &[Vector3<f64>]) -> PathBuf {
    let path = dir.join(name);
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    for p in points {
        writeln!(f, "{} {} {}", p.x, p.y, p.z).unwrap();
    }
    path
}

/// The map of `map_json` (a `map` table) written beside its clouds in `dir`.
fn build(dir: &Path, map_json: serde_json::Value) -> SignedDistanceMap {
    let spec: MapSpec = serde_json::from_value(map_json).unwrap();
    let (map, report) = spec.build(&dir.join("scenario.json")).unwrap();
    eprintln!("map: {report:?}");
    map
}

/// One walking shot: the actor's straight walk on the ground and the drone on the shot above it.
struct Walk {
    path: Vec<(f64, Vector3<f64>)>,
    shot: Shot,
    drone: DroneState,
}

fn walk(
    rng: &mut Lcg,
    start_area: f64,
    on_ground: &dyn Fn(f64, f64) -> f64,
    free: &dyn Fn(&Vector3<f64>) -> bool,
) -> Walk {
    loop {
        let (x0, y0) = (
            rng.range(-start_area, start_area),
            rng.range(-start_area, start_area),
        );
        let heading = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        let speed = rng.range(0.8, 2.0);
        let path: Vec<(f64, Vector3<f64>)> = (0..=24)
            .map(|k| {
                let t = k as f64 * 0.5;
                let (x, y) = (
                    x0 + heading.cos() * speed * t,
                    y0 + heading.sin() * speed * t,
                );
                (t, Vector3::new(x, y, on_ground(x, y)))
            })
            .collect();
        let shot = Shot::Static {
            params: ShotParams {
                scale: ShotScale::Fraction(rng.range(0.12, 0.3)),
                phi_rel_rad: rng.range(-3.0, 3.0),
                theta_rel_rad: rng.range(0.25, 0.6),
                screen_x: 0.5,
                screen_y: 0.5,
            },
        };
        let framing = PlannerConfig::default().framing;
        let camera = shot
            .geometry_at(0.0, &framing)
            .camera_position(&path[0].1, heading);
        let camera = Vector3::new(
            camera.x,
            camera.y,
            camera.z.max(on_ground(camera.x, camera.y) + 3.0),
        );
        if path.iter().all(|(_, p)| free(p)) && free(&camera) {
            let velocity = (path[1].1 - path[0].1) / 0.5;
            return Walk {
                path,
                shot,
                drone: DroneState {
                    position: camera,
                    velocity,
                },
            };
        }
    }
}

/// Whether the camera at the first point sees the actor at the second in the true world (`None`:
/// beyond what the map can resolve).
type SightTruth<'a> = dyn Fn(&Vector3<f64>, &Vector3<f64>) -> Option<bool> + 'a;

/// What one plan did against the true world.
struct Flown {
    /// Samples along the plan lower than the world allows.
    below: usize,
    /// Points whose sight line the planner judges otherwise than the true world.
    disagree: usize,
    /// Points whose sight line passes too close to the surface for the map to resolve.
    unresolved: usize,
    points: usize,
    collision_free: bool,
    /// No plan was valid: the drone brakes (it started in unknown space or too fast).
    braking: bool,
}

/// Plans `walks` with J_occ on and off. For each plan: samples (every 0.1 m along it) lower than
/// `clear_of` allows, and the number of points where the planner's line of sight through its map
/// and `truly_visible` disagree.
fn fly(
    map: SignedDistanceMap,
    walks: &[Walk],
    clear_of: &dyn Fn(&Vector3<f64>) -> bool,
    truly_visible: &SightTruth<'_>,
) -> Vec<Flown> {
    let map = Arc::new(map);
    let mut out = Vec::new();
    for occlusion in [true, false] {
        let mut cfg = PlannerConfig::default();
        cfg.costs.occlusion = occlusion;
        let mut planner = Planner::new(map.clone(), cfg).unwrap();
        for w in walks {
            let forecast = actor::from_timed_positions(&w.path);
            let request = PlanRequest {
                t0: 0.0,
                drone: w.drone,
                actor_forecast: &forecast,
                shot: &w.shot,
            };
            let plan = planner.plan(&request, None).unwrap();
            let tr = &plan.trajectory.positions;
            let mut below = 0;
            for seg in tr.windows(2) {
                let steps = ((seg[1] - seg[0]).norm() / 0.1).ceil().max(1.0) as usize;
                below += (1..=steps)
                    .filter(|&k| !clear_of(&seg[0].lerp(&seg[1], k as f64 / steps as f64)))
                    .count();
            }
            let verdicts: Vec<(Option<bool>, bool)> = tr
                .iter()
                .zip(&plan.actor_path)
                .map(|(q, feet)| {
                    // Seen at the actor's middle, not its feet on the ground, where every sight
                    // line grazes the surface.
                    let a = feet + Vector3::new(0.0, 0.0, 0.5 * cfg.framing.actor_height_m);
                    let planner = line_of_sight_is_clear(&map, q, &a, cfg.actor_radius_m);
                    (truly_visible(q, &a), planner)
                })
                .collect();
            let disagree = verdicts
                .iter()
                .filter(|(truth, planner)| truth.is_some_and(|v| v != *planner))
                .count();
            let unresolved = verdicts.iter().filter(|(truth, _)| truth.is_none()).count();
            out.push(Flown {
                below,
                disagree,
                unresolved,
                points: tr.len(),
                collision_free: plan.collision_free,
                braking: plan.braking.is_some(),
            });
        }
    }
    out
}

/// Whether the segment `q`-`a` stays outside the solid until the actor's own sphere (1 m), by
/// `clearance` (the signed distance to the true solid, or a bound on it). `None` when the answer
/// is beyond what the map can resolve: the segment passes within `band(p)` of the surface, or
/// `alternative` (the world as its samples equally allow) gives the other answer.
fn marched_clear(
    q: &Vector3<f64>,
    a: &Vector3<f64>,
    band: &dyn Fn(&Vector3<f64>) -> f64,
    clearance: &dyn Fn(&Vector3<f64>) -> f64,
    alternative: &dyn Fn(&Vector3<f64>) -> f64,
) -> Option<bool> {
    let length = (a - q).norm();
    let steps = (length / 0.05).ceil() as usize;
    let along: Vec<Vector3<f64>> = (0..steps)
        .map(|k| q.lerp(a, k as f64 / steps as f64))
        .take_while(|p| (a - p).norm() > 1.0)
        .collect();
    if along.iter().any(|p| clearance(p).abs() < band(p)) {
        return None;
    }
    let clear = along.iter().all(|p| clearance(p) > 0.0);
    (clear == along.iter().all(|p| alternative(p) > 0.0)).then_some(clear)
}

/// The ground as high as the samples 1.5 m apart allow: where they straddle a cliff, its top may
/// reach out to the lower sample.
fn ground_high(x: f64, y: f64) -> f64 {
    let mut h = f64::NEG_INFINITY;
    for dx in [-1.5, 0.0, 1.5] {
        for dy in [-1.5, 0.0, 1.5] {
            h = h.max(ground(x + dx, y + dy));
        }
    }
    if (h - ground(x, y)).abs() > 3.0 {
        h
    } else {
        ground(x, y)
    }
}

fn check(results: &[Flown], what: &str) {
    let below: usize = results.iter().map(|r| r.below).sum();
    let worst = results.iter().map(|r| r.disagree).max().unwrap_or(0);
    let flagged = results.iter().filter(|r| !r.collision_free).count();
    let braking = results.iter().filter(|r| r.braking).count();
    let unresolved: usize = results.iter().map(|r| r.unresolved).sum();
    let points: usize = results.iter().map(|r| r.points).sum();
    let share = unresolved as f64 / points as f64;
    eprintln!(
        "{what}: {} plans, {below} samples too low, worst visibility disagreement {worst} points, {:.1} % of sight lines too close to the surface to tell, {flagged} flagged not collision-free, {braking} braking",
        results.len(),
        100.0 * share
    );
    assert_eq!(
        below, 0,
        "{what}: samples below the surface plus the drone radius"
    );
    assert!(
        worst <= 1,
        "{what}: the planner's visibility disagrees with the truth by {worst} points"
    );
    assert!(
        share < 0.15,
        "{what}: {:.1} % of sight lines unresolved leaves too little to compare",
        100.0 * share
    );
}

#[test]
fn walking_shots_over_a_sparse_terrain_cloud_stay_above_the_ground_and_see_what_it_lets_them_see() {
    let dir = tempfile::tempdir().unwrap();
    let mut samples = Vec::new();
    for j in 0..=80 {
        for i in 0..=80 {
            let (x, y) = (-60.0 + 1.5 * i as f64, -60.0 + 1.5 * j as f64);
            samples.push(Vector3::new(x, y, ground(x, y)));
        }
    }
    write_xyz(dir.path(), "dem.xyz", &samples);
    let map = build(
        dir.path(),
        serde_json::json!({
            "bounds": {"min": [-60, -60, -2], "max": [60, 60, 35]},
            "voxel_size_m": 0.5,
            "point_clouds": [{"file": "dem.xyz", "kind": "terrain"}],
        }),
    );
    let mut rng = Lcg(7);
    let walks: Vec<Walk> = (0..50)
        .map(|_| walk(&mut rng, 35.0, &ground, &|_| true))
        .collect();
    let radius = PlannerConfig::default().drone_radius_m;
    let results = fly(
        map,
        &walks,
        &|p| p.z >= ground(p.x, p.y) + radius,
        &|q, a| {
            marched_clear(q, a, &|_| 0.5, &|p| p.z - ground(p.x, p.y), &|p| {
                p.z - ground_high(p.x, p.y)
            })
        },
    );
    check(&results, "terrain cloud");
}

/// Boxes standing on flat ground at z = 0: (centre xy, half extents xyz).
const BOXES: [([f64; 2], [f64; 3]); 5] = [
    ([8.0, 6.0], [3.0, 2.0, 4.0]),
    ([-10.0, 4.0], [2.0, 5.0, 6.0]),
    ([2.0, -12.0], [6.0, 1.5, 3.0]),
    ([-6.0, -8.0], [1.5, 1.5, 8.0]),
    ([15.0, -6.0], [2.0, 4.0, 2.5]),
];

fn in_box(p: &Vector3<f64>, inflate: f64) -> bool {
    BOXES.iter().any(|(c, h)| {
        (p.x - c[0]).abs() < h[0] + inflate
            && (p.y - c[1]).abs() < h[1] + inflate
            && p.z < 2.0 * h[2] + inflate
    })
}

/// Distance from `p` to the nearest box, negative inside one (a bound: exact outside).
fn box_clearance(p: &Vector3<f64>) -> f64 {
    BOXES
        .iter()
        .map(|(c, h)| {
            let centre = Vector3::new(c[0], c[1], h[2]);
            let q = (p - centre).abs() - Vector3::from(*h);
            q.sup(&Vector3::zeros()).norm() + q.max().min(0.0)
        })
        .fold(f64::INFINITY, f64::min)
}

/// The first return along `dir` from `o`: a box face or the ground.
fn lidar_return(o: &Vector3<f64>, dir: &Vector3<f64>) -> Option<Vector3<f64>> {
    let mut t = 0.0;
    while t < 120.0 {
        let p = o + dir * t;
        if p.z <= 0.0 || in_box(&p, 0.0) {
            return Some(p);
        }
        t += 0.02;
    }
    None
}

#[test]
fn walking_shots_in_a_lidar_scan_of_boxes_keep_out_of_them_and_see_what_they_let_them_see() {
    let dir = tempfile::tempdir().unwrap();
    let origin = Vector3::new(0.0, 0.0, 25.0);
    // A scan 0.8 degrees apart: at 30 m its returns are 0.4 m apart, at the map's edge 0.6 m.
    let step = 0.8_f64.to_radians();
    let mut returns = Vec::new();
    let mut el = -std::f64::consts::FRAC_PI_2 + step;
    while el < -0.35 {
        let n_az = ((2.0 * std::f64::consts::PI * el.cos()) / step).ceil() as usize;
        for k in 0..n_az {
            let az = k as f64 * 2.0 * std::f64::consts::PI / n_az as f64;
            let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            returns.extend(lidar_return(&origin, &d));
        }
        el += step;
    }
    let path = dir.path().join("scan.pcd");
    let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    write!(
        f,
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 25 1 0 0 0\nPOINTS {n}\nDATA ascii\n",
        n = returns.len()
    )
    .unwrap();
    for p in &returns {
        writeln!(f, "{} {} {}", p.x, p.y, p.z).unwrap();
    }
    drop(f);
    let map = build(
        dir.path(),
        serde_json::json!({
            "bounds": {"min": [-30, -30, -2], "max": [30, 30, 25]},
            "voxel_size_m": 0.25,
            "point_clouds": [{"file": "scan.pcd", "kind": "surface"}],
        }),
    );
    let mut rng = Lcg(11);
    let walks: Vec<Walk> = (0..50)
        .map(|_| {
            walk(&mut rng, 18.0, &|_, _| 0.0, &|p| {
                !in_box(p, 2.5) && p.x.abs() < 26.0 && p.y.abs() < 26.0
            })
        })
        .collect();
    let radius = PlannerConfig::default().drone_radius_m;
    let results = fly(
        map,
        &walks,
        &|p| p.z >= radius && !in_box(p, radius),
        // The scan resolves the world to a voxel plus its bins' width (1.5 times its 0.8°)
        // at the range of each point.
        &|q, a| {
            let solid = |p: &Vector3<f64>| box_clearance(p).min(p.z);
            marched_clear(
                q,
                a,
                &|p| 0.25 + 1.5 * step * (p - origin).norm(),
                &solid,
                &solid,
            )
        },
    );
    check(&results, "surface scan");
}

#[test]
fn an_online_map_starts_unknown_solid_for_collision_and_clear_for_sight_and_takes_no_world() {
    let dir = tempfile::tempdir().unwrap();
    let map = build(
        dir.path(),
        serde_json::json!({
            "bounds": { "min": [-5.0, -5.0, -1.0], "max": [5.0, 5.0, 4.0] },
            "voxel_size_m": 0.5,
            "online": true
        }),
    );
    let p = Vector3::new(0.3, -1.2, 2.0);
    assert!(
        map.distance(&p) < 0.0,
        "unknown space is solid for collision"
    );
    assert!(
        map.sight().distance(&p) > 0.0,
        "and does not hide the actor"
    );
    let spec: MapSpec = serde_json::from_value(serde_json::json!({
        "bounds": { "min": [-5.0, -5.0, -1.0], "max": [5.0, 5.0, 4.0] },
        "voxel_size_m": 0.5,
        "online": true,
        "primitives": [{ "type": "sphere", "center": [0.0, 0.0, 1.0], "radius": 1.0 }]
    }))
    .unwrap();
    let err = spec
        .build(&dir.path().join("s.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("map.online"), "{err}");
}

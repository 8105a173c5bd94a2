//! Foxglove's own message types made from bus messages, so that Foxglove's panels show them
//! without a user script: detections and the track as image annotations on the camera image,
//! trajectory, forecast, vehicle state and sim truth as 3-D scene entities in the `world` frame
//! (ENU metres, which is what Foxglove's 3-D panel takes), the drone as a frame transform.
//!
//! Pure conversions, no I/O: `channels.rs` logs them.

use foxglove::messages::{
    points_annotation, ArrowPrimitive, Color, CubePrimitive, FrameTransform, ImageAnnotations,
    LinePrimitive, Point2, Point3, PointsAnnotation, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, Timestamp, Vector3,
};
use shared_types::{
    track_status, ActorForecast, BoxPx, Detections, SimTruth, Track, Trajectory, VehicleState,
};

/// The frame of every scene entity: CinePilot's local ENU frame.
pub const WORLD_FRAME: &str = "world";
/// The drone's body frame (child of `world`, from `vehicle_state`).
pub const DRONE_FRAME: &str = "drone";
/// The frame id of the camera image and its annotations.
pub const CAMERA_FRAME: &str = "camera";
/// The depth camera's optical frame.
pub const DEPTH_FRAME: &str = "depth_camera";

/// A Foxglove timestamp from Unix nanoseconds.
pub fn timestamp(unix_ns: u64) -> Timestamp {
    Timestamp::new(
        (unix_ns / 1_000_000_000) as u32,
        (unix_ns % 1_000_000_000) as u32,
    )
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn box_outline(b: &BoxPx, unix_ns: u64, c: Option<Color>, thickness: f64) -> PointsAnnotation {
    let (x0, y0) = (b.x as f64, b.y as f64);
    let (x1, y1) = (x0 + b.w as f64, y0 + b.h as f64);
    PointsAnnotation {
        timestamp: Some(timestamp(unix_ns)),
        r#type: points_annotation::Type::LineLoop as i32,
        points: [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
            .into_iter()
            .map(|(x, y)| Point2 { x, y })
            .collect(),
        outline_color: c,
        thickness,
        ..Default::default()
    }
}

/// The detector's boxes (green) on the image of the frame they came from.
pub fn detection_boxes(d: &Detections, unix_ns: u64) -> ImageAnnotations {
    let n = (d.n as usize).min(d.items.len());
    ImageAnnotations {
        timestamp: Some(timestamp(unix_ns)),
        points: d.items[..n]
            .iter()
            .map(|item| box_outline(&item.bbox, unix_ns, color(0.0, 0.8, 0.0, 1.0), 1.0))
            .collect(),
        ..Default::default()
    }
}

/// The tracker's box: yellow while tracking, orange while coasting, nothing when lost.
pub fn track_box(t: &Track, unix_ns: u64) -> ImageAnnotations {
    let c = match t.status {
        track_status::TRACKING => color(1.0, 0.9, 0.0, 1.0),
        track_status::COASTING => color(1.0, 0.55, 0.0, 1.0),
        _ => None,
    };
    ImageAnnotations {
        timestamp: Some(timestamp(unix_ns)),
        points: c
            .map(|c| vec![box_outline(&t.bbox, unix_ns, Some(c), 2.0)])
            .unwrap_or_default(),
        ..Default::default()
    }
}

fn point(p: &[f64; 3]) -> Point3 {
    Point3 {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn pose(p: &[f64; 3], q_wxyz: &[f64; 4]) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 {
            x: p[0],
            y: p[1],
            z: p[2],
        }),
        orientation: Some(Quaternion {
            x: q_wxyz[1],
            y: q_wxyz[2],
            z: q_wxyz[3],
            w: q_wxyz[0],
        }),
    })
}

const IDENTITY: [f64; 4] = [1.0, 0.0, 0.0, 0.0];

fn entity(id: &str, unix_ns: u64) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(unix_ns)),
        frame_id: WORLD_FRAME.into(),
        id: id.into(),
        ..Default::default()
    }
}

fn line(points: &[[f64; 3]], c: Option<Color>, thickness_px: f64) -> LinePrimitive {
    LinePrimitive {
        r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
        pose: pose(&[0.0; 3], &IDENTITY),
        thickness: thickness_px,
        scale_invariant: true,
        points: points.iter().map(point).collect(),
        color: c,
        ..Default::default()
    }
}

fn update(e: SceneEntity) -> SceneUpdate {
    SceneUpdate {
        entities: vec![e],
        ..Default::default()
    }
}

/// The planner's path (blue; red when it is a hold).
pub fn trajectory_scene(t: &Trajectory, unix_ns: u64) -> SceneUpdate {
    let n = (t.n as usize).min(t.pos_enu_m.len());
    let c = if t.hold == 1 {
        color(0.9, 0.2, 0.2, 1.0)
    } else {
        color(0.2, 0.5, 1.0, 1.0)
    };
    let mut e = entity("trajectory", unix_ns);
    e.lines.push(line(&t.pos_enu_m[..n], c, 3.0));
    update(e)
}

/// The forecast actor path (orange).
pub fn forecast_scene(f: &ActorForecast, unix_ns: u64) -> SceneUpdate {
    let n = (f.n as usize).min(f.pos_enu_m.len());
    let mut e = entity("forecast", unix_ns);
    e.lines
        .push(line(&f.pos_enu_m[..n], color(1.0, 0.6, 0.1, 1.0), 2.0));
    update(e)
}

/// The drone as the flight controller reports it: a box with an arrow along its heading.
pub fn vehicle_scene(s: &VehicleState, unix_ns: u64) -> SceneUpdate {
    let mut e = entity("vehicle", unix_ns);
    let p = pose(&s.pos_enu_m, &s.q_enu_flu);
    e.cubes.push(CubePrimitive {
        pose: p,
        size: Some(Vector3 {
            x: 0.6,
            y: 0.6,
            z: 0.2,
        }),
        color: color(0.2, 0.5, 1.0, 0.8),
    });
    e.arrows.push(ArrowPrimitive {
        pose: p,
        shaft_length: 0.8,
        shaft_diameter: 0.05,
        head_length: 0.2,
        head_diameter: 0.12,
        color: color(0.2, 0.5, 1.0, 1.0),
    });
    update(e)
}

/// The drone's frame in the world, so panels can follow it.
pub fn vehicle_transform(s: &VehicleState, unix_ns: u64) -> FrameTransform {
    let p = pose(&s.pos_enu_m, &s.q_enu_flu).expect("built above");
    FrameTransform {
        timestamp: Some(timestamp(unix_ns)),
        parent_frame_id: WORLD_FRAME.into(),
        child_frame_id: DRONE_FRAME.into(),
        translation: p.position,
        rotation: p.orientation,
    }
}

/// The simulator's truth: the actor as a standing box of its height, the true drone as a sphere.
pub fn truth_scene(t: &SimTruth, unix_ns: u64) -> SceneUpdate {
    let mut e = entity("truth", unix_ns);
    let yaw = t.actor_yaw_enu_rad;
    let q = [(0.5 * yaw).cos(), 0.0, 0.0, (0.5 * yaw).sin()];
    let mut centre = t.actor_pos_enu_m;
    centre[2] += 0.5 * t.actor_height_m;
    e.cubes.push(CubePrimitive {
        pose: pose(&centre, &q),
        size: Some(Vector3 {
            x: 0.5,
            y: 0.4,
            z: t.actor_height_m,
        }),
        color: color(1.0, 0.6, 0.1, 0.9),
    });
    e.spheres.push(SpherePrimitive {
        pose: pose(&t.drone_pos_enu_m, &t.drone_q_enu_flu),
        size: Some(Vector3 {
            x: 0.5,
            y: 0.5,
            z: 0.5,
        }),
        color: color(0.9, 0.9, 0.9, 0.6),
    });
    update(e)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::Message;

    #[test]
    fn boxes_become_closed_outlines_in_pixels_and_only_valid_slots_count() {
        let mut d = Detections::zeroed();
        d.n = 1;
        d.items[0].bbox = BoxPx {
            x: 10.0,
            y: 20.0,
            w: 5.0,
            h: 8.0,
        };
        let a = detection_boxes(&d, 1_700_000_000_500_000_000);
        assert_eq!(a.points.len(), 1);
        let p = &a.points[0].points;
        assert_eq!((p[2].x, p[2].y), (15.0, 28.0));
        let ts = a.timestamp.unwrap();
        assert_eq!((ts.sec(), ts.nsec()), (1_700_000_000, 500_000_000));
        let mut t = Track::zeroed();
        t.status = track_status::LOST;
        assert!(
            track_box(&t, 0).points.is_empty(),
            "a lost track draws nothing"
        );
    }

    #[test]
    fn scene_entities_live_in_the_world_frame_with_valid_points_only() {
        let mut t = Trajectory::zeroed();
        t.n = 4;
        t.pos_enu_m[3] = [1.0, 2.0, 3.0];
        let u = trajectory_scene(&t, 0);
        assert_eq!(u.entities[0].frame_id, WORLD_FRAME);
        assert_eq!(u.entities[0].lines[0].points.len(), 4);
        let mut s = VehicleState::zeroed();
        s.q_enu_flu = IDENTITY;
        s.pos_enu_m = [4.0, 5.0, 6.0];
        let tf = vehicle_transform(&s, 0);
        assert_eq!(tf.translation.unwrap().z, 6.0);
        assert_eq!(tf.rotation.unwrap().w, 1.0);
    }
}

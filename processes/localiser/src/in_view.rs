//! The forecast actor as the camera saw it at a frame's time: the direction of its centre from
//! the optical axis, its projection into the image and its uncertainty as an angle
//! ([`ActorInView`]). The tracker searches around it when its track is lost, and prefers the
//! detection nearest to it when it re-acquires.
//!
//! The forecast is sampled at the frame's capture time (linear between its samples; before its
//! first sample it holds the first); the camera pose is the localiser's, interpolated at the same
//! time. Pure: no IPC, no clock.

use crate::localise::{CameraPose, Intrinsics};
use nalgebra::Vector3;
use shared_types::{ActorForecast, ActorInView, Message};

/// The forecast's position (m, ENU) and position variance (m², E N U) at `t_ns`, with how far
/// past the forecast's first sample `t_ns` is (s); `None` past its last sample.
pub fn forecast_at(f: &ActorForecast, t_ns: u64) -> Option<(Vector3<f64>, [f64; 3], f64)> {
    let n = (f.n as usize).min(f.pos_enu_m.len());
    if n < 2 || f.dt_s.is_nan() || f.dt_s <= 0.0 {
        return None;
    }
    let age_s = (t_ns as f64 - f.t0_ns as f64) * 1e-9;
    let x = (age_s / f.dt_s).max(0.0);
    let i = x.floor() as usize;
    if i + 1 >= n {
        return None;
    }
    let a = x - i as f64;
    let lerp = |p: &[f64; 3], q: &[f64; 3]| {
        Vector3::new(
            p[0] + (q[0] - p[0]) * a,
            p[1] + (q[1] - p[1]) * a,
            p[2] + (q[2] - p[2]) * a,
        )
    };
    let pos = lerp(&f.pos_enu_m[i], &f.pos_enu_m[i + 1]);
    let var = lerp(&f.pos_var_m2[i], &f.pos_var_m2[i + 1]);
    Some((pos, var.into(), age_s))
}

/// The view of `centre` (the centre of an actor `height_m` tall, m ENU, with variance `var_m2`)
/// from `pose` in an image `width` x `height` with intrinsics `k`. `None` when the actor is at
/// the camera.
pub fn view_of(
    centre: &Vector3<f64>,
    height_m: f64,
    var_m2: &[f64; 3],
    pose: &CameraPose,
    k: &Intrinsics,
    size_px: (f64, f64),
) -> Option<ActorInView> {
    // Camera FLU: x along the optical axis, y left, z up.
    let to_camera = |p: Vector3<f64>| pose.q_enu_cam.inverse() * (p - pose.pos_enu_m);
    let d = to_camera(*centre);
    let range_m = d.norm();
    if range_m.is_nan() || range_m <= 1e-6 {
        return None;
    }
    let mut v = ActorInView::zeroed();
    v.yaw_rad = (-d.y).atan2(d.x);
    v.pitch_rad = d.z.atan2(d.x.hypot(d.y));
    v.range_m = range_m;
    let sigma_m = var_m2.iter().copied().fold(0.0, f64::max).max(0.0).sqrt();
    v.sigma_rad = (sigma_m / range_m).atan().min(10.0);
    v.sigma_px = (k.fx_px.max(k.fy_px) * v.sigma_rad.min(1.5).tan()).min(1e7) as f32;
    // The box's height: the head and the feet projected (both must be in front).
    let half = Vector3::new(0.0, 0.0, 0.5 * height_m);
    let (head, feet) = (to_camera(centre + half), to_camera(centre - half));
    if head.x > 1e-6 && feet.x > 1e-6 {
        let rows = k.fy_px * (head.z / head.x - feet.z / feet.x);
        v.height_px = rows.abs().min(1e7) as f32;
    }
    if d.x > 1e-6 {
        let u = k.cx_px - k.fx_px * d.y / d.x;
        let w = k.cy_px - k.fy_px * d.z / d.x;
        if (0.0..size_px.0).contains(&u) && (0.0..size_px.1).contains(&w) {
            v.x_px = u as f32;
            v.y_px = w as f32;
            v.in_image = 1;
        }
    }
    Some(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn pose(yaw_rad: f64) -> CameraPose {
        CameraPose {
            pos_enu_m: Vector3::new(0.0, 0.0, 5.0),
            q_enu_cam: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            pos_std_m: 0.0,
            att_std_rad: 0.0,
        }
    }

    const K: Intrinsics = Intrinsics {
        fx_px: 400.0,
        fy_px: 400.0,
        cx_px: 320.0,
        cy_px: 240.0,
    };

    #[test]
    fn an_actor_ahead_and_to_the_right_projects_right_of_centre_with_a_right_yaw() {
        // Camera looks east from 5 m up; actor 20 m east, 2 m south (right), at camera height.
        let c = Vector3::new(20.0, -2.0, 5.0);
        let v = view_of(&c, 1.8, &[1.0, 1.0, 0.25], &pose(0.0), &K, (640.0, 480.0)).unwrap();
        assert!(
            (v.yaw_rad - (2.0f64 / 20.0).atan()).abs() < 1e-9,
            "{}",
            v.yaw_rad
        );
        assert!(v.pitch_rad.abs() < 1e-9);
        assert_eq!(v.in_image, 1);
        assert!((v.x_px - (320.0 + 400.0 * 0.1) as f32).abs() < 1e-3);
        assert!((v.y_px - 240.0).abs() < 1e-3);
        let range = (c - Vector3::new(0.0, 0.0, 5.0)).norm();
        assert!((v.sigma_rad - (1.0f64 / range).atan()).abs() < 1e-9);
        assert!((v.range_m - range).abs() < 1e-9);
        assert!(
            (v.sigma_px - 400.0 / range as f32).abs() < 1e-3,
            "{}",
            v.sigma_px
        );
        // At camera height, 20 m ahead: a 1.8 m actor is 400 * 1.8 / 20 rows tall.
        assert!((v.height_px - 36.0).abs() < 1e-3, "{}", v.height_px);
        v.validate().unwrap();
    }

    #[test]
    fn an_actor_seen_from_above_is_shorter_on_the_image_than_one_seen_level() {
        // The camera 10 m up, pitched down at an actor 10 m ahead: the vertical actor is seen
        // at 45 degrees and spans fewer rows than at the same range level with the camera.
        let down = CameraPose {
            q_enu_cam: UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_4, 0.0),
            pos_enu_m: Vector3::new(0.0, 0.0, 10.9),
            ..pose(0.0)
        };
        let c = Vector3::new(10.0, 0.0, 0.9);
        let v = view_of(&c, 1.8, &[0.0; 3], &down, &K, (640.0, 480.0)).unwrap();
        let level = 400.0 * 1.8 / 200f64.sqrt();
        assert_eq!(v.in_image, 1);
        assert!(
            v.height_px > 0.5 * level as f32 && v.height_px < 0.9 * level as f32,
            "{} against {level} level",
            v.height_px
        );
        v.validate().unwrap();
    }

    #[test]
    fn an_actor_behind_the_camera_has_a_direction_but_no_projection() {
        // Camera turned north; the actor is to the south-east, behind and right.
        let c = Vector3::new(3.0, -20.0, 5.0);
        let v = view_of(
            &c,
            1.8,
            &[0.0; 3],
            &pose(std::f64::consts::FRAC_PI_2),
            &K,
            (640.0, 480.0),
        )
        .unwrap();
        assert_eq!(v.in_image, 0);
        assert_eq!(v.height_px, 0.0, "no box behind the camera");
        assert!(
            v.yaw_rad > std::f64::consts::FRAC_PI_2,
            "behind, to the right: {}",
            v.yaw_rad
        );
        v.validate().unwrap();
    }

    #[test]
    fn the_forecast_is_sampled_at_the_frame_time_and_not_past_its_end() {
        let mut f = ActorForecast::zeroed();
        f.t0_ns = 1_000_000_000;
        f.dt_s = 0.1;
        f.n = 3;
        f.pos_enu_m[0] = [0.0, 0.0, 0.0];
        f.pos_enu_m[1] = [1.0, 0.0, 0.0];
        f.pos_enu_m[2] = [2.0, 0.0, 0.0];
        f.pos_var_m2 = [[1.0; 3]; shared_types::MAX_HORIZON_POINTS];
        let (p, _, age) = forecast_at(&f, 1_150_000_000).unwrap();
        assert!((p.x - 1.5).abs() < 1e-9 && (age - 0.15).abs() < 1e-9);
        let (p, _, age) = forecast_at(&f, 900_000_000).unwrap();
        assert!(
            p.x == 0.0 && age < 0.0,
            "before the first sample: the first"
        );
        assert!(forecast_at(&f, 1_250_000_000).is_none());
    }
}

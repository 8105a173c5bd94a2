//! How well the camera framed the actor: its true centre projected with the camera's true pose
//! through a pinhole model, against the shot's desired screen position.

use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

use super::Spread;

/// A pinhole camera for scoring the framing: image size and vertical field of view.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pinhole {
    pub width_px: f64,
    pub height_px: f64,
    pub vertical_fov_rad: f64,
}

impl Pinhole {
    /// [px] focal length (square pixels).
    pub fn focal_px(&self) -> f64 {
        0.5 * self.height_px / (0.5 * self.vertical_fov_rad).tan()
    }

    /// Pixel coordinates (origin top-left, x right, y down) of `p` (ENU) seen from a camera at
    /// `eye` with attitude `q` (camera FLU -> ENU: x along the optical axis, y left, z up), or
    /// None behind the camera.
    pub fn project(
        &self,
        eye: &Vector3<f64>,
        q: &UnitQuaternion<f64>,
        p: &Vector3<f64>,
    ) -> Option<(f64, f64)> {
        let c = q.inverse_transform_vector(&(p - eye));
        if c.x <= 1e-6 {
            return None;
        }
        let f = self.focal_px();
        Some((
            0.5 * self.width_px - f * c.y / c.x,
            0.5 * self.height_px - f * c.z / c.x,
        ))
    }
}

/// How well the camera framed the actor.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FramingScore {
    pub frames: usize,
    /// Share of samples with the actor's centre inside the image.
    pub in_image: f64,
    /// Distance in pixels between the actor's projected centre and the desired screen position,
    /// as a fraction of the image width (samples with the actor in front of the camera).
    pub error_of_width: Spread,
}

/// Scores the framing: the actor's true centre projected with the camera's true pose against
/// the desired screen position `(sp_x, sp_y)` (fractions of width and height).
pub fn framing(
    camera: &Pinhole,
    samples: &[(Vector3<f64>, UnitQuaternion<f64>, Vector3<f64>)],
    desired: (f64, f64),
) -> FramingScore {
    let (mut inside, mut errors) = (0usize, Vec::with_capacity(samples.len()));
    let goal = (desired.0 * camera.width_px, desired.1 * camera.height_px);
    for (eye, q, actor) in samples {
        if let Some((u, v)) = camera.project(eye, q, actor) {
            if (0.0..camera.width_px).contains(&u) && (0.0..camera.height_px).contains(&v) {
                inside += 1;
            }
            errors.push(((u - goal.0).powi(2) + (v - goal.1).powi(2)).sqrt() / camera.width_px);
        }
    }
    FramingScore {
        frames: samples.len(),
        in_image: if samples.is_empty() {
            0.0
        } else {
            inside as f64 / samples.len() as f64
        },
        error_of_width: Spread::of(&errors),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CAM: Pinhole = Pinhole {
        width_px: 640.0,
        height_px: 480.0,
        vertical_fov_rad: std::f64::consts::FRAC_PI_3,
    };

    #[test]
    fn an_actor_straight_ahead_is_at_the_image_centre_and_one_to_the_left_is_left() {
        let eye = Vector3::new(0.0, 0.0, 2.0);
        let q = UnitQuaternion::identity(); // looking east
        let (u, v) = CAM
            .project(&eye, &q, &Vector3::new(10.0, 0.0, 2.0))
            .unwrap();
        assert!((u - 320.0).abs() < 1e-9 && (v - 240.0).abs() < 1e-9);
        let (u, _) = CAM
            .project(&eye, &q, &Vector3::new(10.0, 1.0, 2.0))
            .unwrap();
        assert!(u < 320.0, "north of the axis is left in the image: {u}");
        let (_, v) = CAM
            .project(&eye, &q, &Vector3::new(10.0, 0.0, 0.0))
            .unwrap();
        assert!(v > 240.0, "below the axis is down in the image: {v}");
        assert!(CAM
            .project(&eye, &q, &Vector3::new(-10.0, 0.0, 2.0))
            .is_none());
    }

    #[test]
    fn framing_error_is_a_fraction_of_the_width_and_out_of_image_frames_are_counted() {
        let eye = Vector3::new(0.0, 0.0, 2.0);
        let q = UnitQuaternion::identity();
        let f = CAM.focal_px();
        // 64 px right of the centre: 10 % of the width.
        let right = Vector3::new(10.0, -64.0 * 10.0 / f, 2.0);
        // Far outside the image.
        let outside = Vector3::new(10.0, -30.0, 2.0);
        let s = framing(&CAM, &[(eye, q, right), (eye, q, outside)], (0.5, 0.5));
        assert!((s.in_image - 0.5).abs() < 1e-9);
        assert!(
            s.error_of_width.max > 1.0,
            "the outside frame's error counts: {s:?}"
        );
        let s = framing(&CAM, &[(eye, q, right)], (0.5, 0.5));
        assert!((s.error_of_width.median - 0.1).abs() < 1e-9, "{s:?}");
    }
}

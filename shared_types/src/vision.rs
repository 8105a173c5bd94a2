//! Vision-loop topics: detections, the track, and the gimbal command.
//!
//! Image coordinates are pixels of the frame the message derives from, origin top-left, x right,
//! y down; `stamp.t_origin_ns` is that frame's capture time.

use crate::message;
use crate::validate::{count, finite, in_range, Invalid, Message};
use crate::{message_common, Stamp};

/// Most boxes one detections message carries (after NMS).
pub const MAX_DETECTIONS: usize = 32;

message! {
    /// An axis-aligned box in image pixels.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct BoxPx (version = 1, layout = 0x9b63_0f61_bc20_9f71) {
        /// [px] left edge.
        pub x: f32 => value,
        /// [px] top edge.
        pub y: f32 => value,
        /// [px]
        pub w: f32 => value,
        /// [px]
        pub h: f32 => value,
    }
}

impl BoxPx {
    /// [px²]
    pub fn area(&self) -> f32 {
        self.w * self.h
    }

    /// [px²] the area this box shares with `other`.
    pub fn overlap_area(&self, other: &BoxPx) -> f32 {
        let ix = ((self.x + self.w).min(other.x + other.w) - self.x.max(other.x)).max(0.0);
        let iy = ((self.y + self.h).min(other.y + other.h) - self.y.max(other.y)).max(0.0);
        ix * iy
    }

    /// Intersection over union with `other` (0 when both are empty).
    pub fn iou(&self, other: &BoxPx) -> f32 {
        let inter = self.overlap_area(other);
        let union = self.area() + other.area() - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }

    fn validate(&self, field: &'static str) -> Result<(), Invalid> {
        for v in [self.x, self.y] {
            in_range(field, v as f64, -100_000.0, 100_000.0)?;
        }
        for v in [self.w, self.h] {
            in_range(field, v as f64, 0.0, 100_000.0)?;
        }
        Ok(())
    }
}

message! {
    /// One detected object.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct Detection (version = 1, layout = 0xccd6_3c2d_7e4c_d4d3) {
        pub bbox: BoxPx => value,
        /// [0..1] detector confidence.
        pub score: f32 => value,
        /// An [`crate::ActorKind`] as u8.
        pub class: u8 => value,
        pub _pad: [u8; 3] => pad,
    }
}

message! {
    /// The detector's output for one frame.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Detections (version = 1, layout = 0x666d_ea16_ef3d_1b4f) {
        pub stamp: Stamp => stamp,
        /// Sequence number of the frame these boxes are on.
        pub frame_seq: u64 => value,
        pub n: u32 => count(items),
        pub _pad: u32 => pad,
        pub items: [Detection; MAX_DETECTIONS] => list(n),
    }
}

impl Message for Detections {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        count("n", self.n, MAX_DETECTIONS)?;
        for d in &self.items[..self.n as usize] {
            d.bbox.validate("items.bbox")?;
            in_range("items.score", d.score as f64, 0.0, 1.0)?;
            if crate::ActorKind::from_u8(d.class).is_none() {
                return Err(Invalid {
                    field: "items.class",
                    reason: "unknown class",
                });
            }
        }
        Ok(())
    }
}

/// Tracker state values.
pub mod track_status {
    /// No target yet, or lost and not re-acquired.
    pub const LOST: u8 = 0;
    /// Tracking, confirmed by a recent detection.
    pub const TRACKING: u8 = 1;
    /// Tracking on the tracker alone, no detection for a while.
    pub const COASTING: u8 = 2;
}

message! {
    /// The tracker's current target.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Track (version = 1, layout = 0x7719_6b85_a3db_9882) {
        pub stamp: Stamp => stamp,
        pub frame_seq: u64 => value,
        pub bbox: BoxPx => value,
        /// [0..1] normalised screen error (box centre - desired position), x and y.
        pub err_x: f32 => value,
        pub err_y: f32 => value,
        /// One of [`track_status`].
        pub status: u8 => value,
        pub _pad: [u8; 7] => pad,
    }
}

impl Message for Track {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        self.bbox.validate("bbox")?;
        finite("err_x", self.err_x as f64)?;
        finite("err_y", self.err_y as f64)?;
        if self.status > track_status::COASTING {
            return Err(Invalid {
                field: "status",
                reason: "unknown track status",
            });
        }
        Ok(())
    }
}

message! {
    /// Gimbal command from the tracker's PD loop. NaN means "not commanded" (as in MAVLink).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct GimbalCmd (version = 1, layout = 0xa232_0749_d7b3_9bab) {
        pub stamp: Stamp => stamp,
        /// [rad/s] yaw rate, positive to the right (clockwise seen from above, as MAVLink).
        pub yaw_rate_rad_s: f32 => value,
        /// [rad/s] pitch rate, positive up.
        pub pitch_rate_rad_s: f32 => value,
        /// 1 when the tracker has no target and the gimbal should hold.
        pub hold: u8 => value,
        pub _pad: [u8; 7] => pad,
    }
}

impl Message for GimbalCmd {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        for (field, v) in [
            ("yaw_rate_rad_s", self.yaw_rate_rad_s),
            ("pitch_rate_rad_s", self.pitch_rate_rad_s),
        ] {
            if !v.is_nan() {
                in_range(field, v as f64, -10.0, 10.0)?;
            }
        }
        Ok(())
    }
}

message! {
    /// Where the forecast puts the actor as the camera saw it at a frame's capture time: the cue
    /// the tracker searches around when its track is lost. Angles are from the optical axis, in the
    /// gimbal's command convention (yaw positive to the right, pitch positive up), so they stay
    /// meaningful when the actor is outside the image or behind the camera.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ActorInView (version = 1, layout = 0x822c_72e8_da83_0929) {
        /// `t_origin_ns`: the frame's capture time.
        pub stamp: Stamp => stamp,
        pub frame_seq: u64 => value,
        /// [rad] the forecast actor's centre right of the optical axis, -pi..pi.
        pub yaw_rad: f64 => value,
        /// [rad] ... and above it, -pi/2..pi/2.
        pub pitch_rad: f64 => value,
        /// [rad] one standard deviation of the forecast's position, as an angle at its range.
        pub sigma_rad: f64 => value,
        /// [m] camera to the forecast actor.
        pub range_m: f64 => value,
        /// [s] frame time minus the forecast's first sample (how far it was extrapolated).
        pub forecast_age_s: f64 => value,
        /// [px] its projection into the frame (meaningful when `in_image` is 1).
        pub x_px: f32 => value,
        pub y_px: f32 => value,
        /// [px] `sigma_rad` at the image's scale (the focal length times its tangent).
        pub sigma_px: f32 => value,
        /// [px] the height a box around the actor would have at the forecast (its class height
        /// projected from head to feet); 0 when that cannot be known (behind the camera).
        pub height_px: f32 => value,
        /// 1 when the projection falls inside the frame, in front of the camera.
        pub in_image: u8 => value,
        pub _pad: [u8; 7] => pad,
    }
}

impl Message for ActorInView {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        use core::f64::consts::{FRAC_PI_2, PI};
        in_range("yaw_rad", self.yaw_rad, -PI - 1e-9, PI + 1e-9)?;
        in_range(
            "pitch_rad",
            self.pitch_rad,
            -FRAC_PI_2 - 1e-9,
            FRAC_PI_2 + 1e-9,
        )?;
        in_range("sigma_rad", self.sigma_rad, 0.0, 10.0)?;
        in_range("range_m", self.range_m, 0.0, 100_000.0)?;
        in_range("forecast_age_s", self.forecast_age_s, -60.0, 60.0)?;
        if self.in_image > 1 {
            return Err(Invalid {
                field: "in_image",
                reason: "must be 0 or 1",
            });
        }
        if self.in_image == 1 {
            in_range("x_px", self.x_px as f64, -100_000.0, 100_000.0)?;
            in_range("y_px", self.y_px as f64, -100_000.0, 100_000.0)?;
        }
        in_range("sigma_px", self.sigma_px as f64, 0.0, 1e7)?;
        in_range("height_px", self.height_px as f64, 0.0, 1e7)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::BoxPx;

    fn bx(x: f32, y: f32, w: f32, h: f32) -> BoxPx {
        BoxPx { x, y, w, h }
    }

    #[test]
    fn iou_of_identical_disjoint_and_half_overlapping_boxes() {
        let a = bx(0.0, 0.0, 10.0, 10.0);
        assert_eq!(a.iou(&a), 1.0);
        assert_eq!(a.iou(&bx(20.0, 0.0, 10.0, 10.0)), 0.0);
        assert!((a.iou(&bx(5.0, 0.0, 10.0, 10.0)) - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(a.overlap_area(&bx(5.0, 5.0, 10.0, 10.0)), 25.0);
        assert_eq!(
            bx(1.0, 1.0, 0.0, 0.0).iou(&bx(1.0, 1.0, 0.0, 0.0)),
            0.0,
            "empty boxes"
        );
    }
}

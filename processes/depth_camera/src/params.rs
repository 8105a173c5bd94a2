//! `[depth_camera.params]`: where the depth images come from, the size and intrinsics they are
//! taken with, the depth unit and valid range, and where the sensor sits on the drone.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rt_config::ParamError;
use serde::Deserialize;
use shared_types::{DepthFormat, DepthFrameHeader, Stamp};
use std::path::PathBuf;

/// `[depth_camera.params]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthCameraParams {
    pub source: DepthSourceParams,
    /// [px] the image size the intrinsics are for; a frame of another size is dropped and
    /// counted (its pixels would be placed with the wrong rays).
    pub width: u32,
    pub height: u32,
    /// The pinhole intrinsics of this size, px (for a RealSense: `rs-enumerate-devices -c`).
    pub intrinsics: IntrinsicsParams,
    /// [m] one count of depth: 0.001 for RealSense and most Z16 devices, 0.0002 for the TUM
    /// RGB-D datasets' PNGs (5000 counts per metre).
    #[serde(default = "default_unit")]
    pub depth_unit_m: f64,
    /// [m] counts closer than this are not returns (the sensor's minimum depth).
    #[serde(default = "default_min_range")]
    pub min_range_m: f32,
    /// [m] counts further than this are not returns (beyond it, depth noise grows with the
    /// square of the range).
    #[serde(default = "default_max_range")]
    pub max_range_m: f32,
    /// Where the sensor sits on the drone.
    #[serde(default)]
    pub mount: MountParams,
}

/// Pinhole intrinsics [px].
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsParams {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// The sensor's pose on the drone: its optical centre in the body frame (FLU: x forward, y left,
/// z up) and where it looks, as angles from looking straight ahead.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountParams {
    /// [m] the optical centre, body frame FLU.
    pub offset_flu_m: [f64; 3],
    /// [deg] the optical axis tilted down from the body's forward axis (positive: down).
    pub pitch_down_deg: f64,
    /// [deg] the optical axis turned left of forward (positive: left).
    pub yaw_left_deg: f64,
    /// [deg] the image rotated about the optical axis (positive: clockwise as the sensor sees).
    pub roll_deg: f64,
}

impl Default for MountParams {
    fn default() -> Self {
        Self {
            offset_flu_m: [0.1, 0.0, 0.0],
            pitch_down_deg: 0.0,
            yaw_left_deg: 0.0,
            roll_deg: 0.0,
        }
    }
}

/// Where the depth images come from: `[depth_camera.params.source] kind = ...`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum DepthSourceParams {
    /// A V4L2 depth node (`/dev/videoN` of a RealSense or another UVC depth camera) streaming
    /// 16-bit depth (`Z16 `, or `Y16 `).
    V4l2 {
        device: PathBuf,
        /// Four characters: `Z16 ` (default) or `Y16 `.
        #[serde(default = "default_fourcc")]
        fourcc: String,
        /// [Hz] the frame rate asked of the device; absent: the driver's.
        fps: Option<u32>,
    },
    /// A GStreamer pipeline ending in `appsink` that delivers `GRAY16_LE`, through OpenCV's
    /// GStreamer back end (an OpenCV built with GStreamer is needed; Debian's is not).
    Gstreamer { pipeline: String },
    /// A directory of 16-bit single-channel PNG images, read in name order and paced at
    /// `fps`: a recorded dataset (TUM RGB-D's `depth/`, a RealSense `.bag` exported to PNG).
    PngSequence {
        dir: PathBuf,
        /// [Hz]
        #[serde(default = "default_fps")]
        fps: f64,
        /// Start again after the last image instead of stopping.
        #[serde(default, rename = "loop")]
        looping: bool,
    },
}

fn default_unit() -> f64 {
    0.001
}
fn default_min_range() -> f32 {
    0.2
}
fn default_max_range() -> f32 {
    10.0
}
fn default_fourcc() -> String {
    "Z16 ".into()
}
fn default_fps() -> f64 {
    30.0
}

impl MountParams {
    /// Rotation from the optical frame (x right, y down, z forward) to the body frame FLU.
    pub fn q_flu_optical(&self) -> UnitQuaternion<f64> {
        // Looking straight ahead: the optical z is the body's x, the optical x (right) its -y,
        // the optical y (down) its -z.
        let ahead = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
            -Vector3::y(),
            -Vector3::z(),
            Vector3::x(),
        ]));
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_left_deg.to_radians());
        // A positive turn about the left axis brings the forward axis down.
        let pitch =
            Rotation3::from_axis_angle(&Vector3::y_axis(), self.pitch_down_deg.to_radians());
        // About the optical axis, clockwise as the sensor sees it: positive about optical z.
        let roll = Rotation3::from_axis_angle(&Vector3::z_axis(), self.roll_deg.to_radians());
        UnitQuaternion::from_rotation_matrix(&(yaw * pitch * ahead * roll))
    }
}

impl DepthCameraParams {
    /// The header every frame of this sensor carries (the stamp and index are the frame's).
    pub fn header(&self, t_capture_ns: u64, source_index: u64) -> DepthFrameHeader {
        let q = self.mount.q_flu_optical();
        DepthFrameHeader {
            stamp: Stamp {
                t_origin_ns: t_capture_ns,
                ..Stamp::default()
            },
            width: self.width,
            height: self.height,
            stride: self.width * 2,
            depth_format: DepthFormat::Z16 as u32,
            source_index,
            fx: self.intrinsics.fx,
            fy: self.intrinsics.fy,
            cx: self.intrinsics.cx,
            cy: self.intrinsics.cy,
            depth_unit_m: self.depth_unit_m,
            min_range_m: self.min_range_m,
            max_range_m: self.max_range_m,
            mount_flu_m: self.mount.offset_flu_m,
            q_flu_optical: [q.w, q.i, q.j, q.k],
        }
    }

    /// Bytes of one frame.
    pub fn frame_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 2
    }
}

impl rt_config::Params for DepthCameraParams {
    fn validate(&self) -> Result<(), ParamError> {
        let check = ParamError::check_range;
        for (key, v) in [("width", self.width), ("height", self.height)] {
            if !(1..=4096).contains(&v) {
                return Err(ParamError::new(key, format!("{v} px is outside 1..=4096")));
            }
        }
        let i = &self.intrinsics;
        check("intrinsics.fx", i.fx, 1.0, 1e5)?;
        check("intrinsics.fy", i.fy, 1.0, 1e5)?;
        check("intrinsics.cx", i.cx, 0.0, self.width as f64)?;
        check("intrinsics.cy", i.cy, 0.0, self.height as f64)?;
        check("depth_unit_m", self.depth_unit_m, 1e-6, 1.0)?;
        check("min_range_m", self.min_range_m as f64, 0.0, 100.0)?;
        check("max_range_m", self.max_range_m as f64, 0.1, 1000.0)?;
        if self.min_range_m >= self.max_range_m {
            return Err(ParamError::new(
                "max_range_m",
                format!(
                    "{} m is not beyond min_range_m ({} m)",
                    self.max_range_m, self.min_range_m
                ),
            ));
        }
        let m = &self.mount;
        for (k, v) in m.offset_flu_m.iter().enumerate() {
            check(&format!("mount.offset_flu_m[{k}]"), *v, -10.0, 10.0)?;
        }
        check("mount.pitch_down_deg", m.pitch_down_deg, -90.0, 90.0)?;
        check("mount.yaw_left_deg", m.yaw_left_deg, -180.0, 180.0)?;
        check("mount.roll_deg", m.roll_deg, -180.0, 180.0)?;
        match &self.source {
            DepthSourceParams::V4l2 { fourcc, fps, .. } => {
                if !matches!(fourcc.as_str(), "Z16 " | "Y16 ") {
                    return Err(ParamError::new(
                        "source.fourcc",
                        format!("'{fourcc}' is not a 16-bit depth format: use 'Z16 ' or 'Y16 '"),
                    ));
                }
                if fps.is_some_and(|f| !(1..=1000).contains(&f)) {
                    return Err(ParamError::new(
                        "source.fps",
                        format!("{fps:?} is outside 1..=1000 Hz"),
                    ));
                }
            }
            DepthSourceParams::Gstreamer { pipeline } => {
                if pipeline.trim().is_empty() {
                    return Err(ParamError::new("source.pipeline", "is empty"));
                }
            }
            DepthSourceParams::PngSequence { fps, .. } => check("source.fps", *fps, 0.1, 1000.0)?,
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_config::Params;

    fn params(extra: &str) -> DepthCameraParams {
        toml::from_str(&format!(
            "width = 640\nheight = 480\nintrinsics = {{ fx = 380.0, fy = 380.0, cx = 320.0, cy = 240.0 }}\n{extra}\n[source]\nkind = \"png_sequence\"\ndir = \"d\"\n"
        ))
        .unwrap()
    }

    #[test]
    fn a_sensor_looking_ahead_sees_along_the_body_forward_axis() {
        let q = MountParams::default().q_flu_optical();
        let close = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() < 1e-12;
        assert!(
            close(q * Vector3::z(), Vector3::x()),
            "optical z is forward"
        );
        assert!(
            close(q * Vector3::x(), -Vector3::y()),
            "image right is body right"
        );
        assert!(
            close(q * Vector3::y(), -Vector3::z()),
            "image down is body down"
        );
    }

    #[test]
    fn a_mount_pitched_down_and_turned_left_looks_down_and_left() {
        let m = MountParams {
            pitch_down_deg: 30.0,
            yaw_left_deg: 90.0,
            ..MountParams::default()
        };
        let axis = m.q_flu_optical() * Vector3::z();
        let want = Vector3::new(0.0, 30f64.to_radians().cos(), -30f64.to_radians().sin());
        assert!((axis - want).norm() < 1e-12, "{axis}");
        // Image right stays level when only pitch and yaw are set.
        let right = m.q_flu_optical() * Vector3::x();
        assert!(right.z.abs() < 1e-12, "{right}");
    }

    #[test]
    fn the_header_carries_the_sensor_and_passes_its_own_check() {
        let p = params("depth_unit_m = 0.0002");
        let h = p.header(7, 3);
        assert_eq!((h.width, h.height, h.stride), (640, 480, 1280));
        assert_eq!(h.depth_unit_m, 0.0002);
        assert_eq!(h.stamp.t_origin_ns, 7);
        shared_types::SliceHeader::validate(&h, p.frame_bytes()).unwrap();
        // 5000 counts of 0.2 mm are 1 m; 0 is no return, nor is anything beyond the range.
        assert_eq!(h.depth_m(5000), Some(1.0));
        assert_eq!(h.depth_m(0), None);
        assert_eq!(h.depth_m(60000), None);
    }

    #[test]
    fn careless_values_are_refused_naming_their_key() {
        let key = |extra: &str| params(extra).validate().unwrap_err().key;
        assert_eq!(key("depth_unit_m = 0.0"), "depth_unit_m");
        assert_eq!(key("min_range_m = 5.0\nmax_range_m = 4.0"), "max_range_m");
        assert_eq!(
            key("mount = { pitch_down_deg = 120.0 }"),
            "mount.pitch_down_deg"
        );
        assert_eq!(
            key("mount = { offset_flu_m = [0.0, 0.0, nan] }"),
            "mount.offset_flu_m[2]"
        );
        let bad_cx: DepthCameraParams = toml::from_str(
            "width = 640\nheight = 480\nintrinsics = { fx = 380.0, fy = 380.0, cx = 900.0, cy = 240.0 }\n[source]\nkind = \"v4l2\"\ndevice = \"/dev/video2\"\n",
        )
        .unwrap();
        assert_eq!(bad_cx.validate().unwrap_err().key, "intrinsics.cx");
        let bad_fourcc: DepthCameraParams = toml::from_str(
            "width = 640\nheight = 480\nintrinsics = { fx = 380.0, fy = 380.0, cx = 320.0, cy = 240.0 }\n[source]\nkind = \"v4l2\"\ndevice = \"/dev/video2\"\nfourcc = \"YUYV\"\n",
        )
        .unwrap();
        assert_eq!(bad_fourcc.validate().unwrap_err().key, "source.fourcc");
        assert!(params("").validate().is_ok());
    }
}

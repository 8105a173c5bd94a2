//! The two kinds of sensor input, as the caller hands them over, and their checks: a bad value
//! is refused with the field named, never a panic and never a silently wrong map.

use nalgebra::{Isometry3, Vector3};

use crate::error::{invalid, MapperError};

/// A pinhole depth image in the camera's optical frame (z forward, x right, y down).
///
/// `depth_m` is row-major, `width * height` values of z-depth (along the optical axis, as RGB-D
/// and stereo cameras report it), m; 0, NaN, inf or beyond the mapper's range mean no return.
/// Pixel centres are at integer coordinates (OpenCV's convention): pixel (`col`, `row`) looks
/// along `((col - cx) / fx, (row - cy) / fy, 1)`.
#[derive(Debug, Clone, Copy)]
pub struct DepthImage<'a> {
    pub width: usize,
    pub height: usize,
    /// Focal lengths, pixels.
    pub fx: f64,
    pub fy: f64,
    /// Principal point, pixels.
    pub cx: f64,
    pub cy: f64,
    pub depth_m: &'a [f32],
}

impl DepthImage<'_> {
    /// Refuses intrinsics or a buffer that cannot be a depth image, and a pose that is not finite.
    pub(crate) fn validate(&self, camera_to_world: &Isometry3<f64>) -> Result<(), MapperError> {
        if self.width == 0 || self.height == 0 {
            return Err(invalid(
                "depth.width",
                format!("image is {} x {} pixels", self.width, self.height),
            ));
        }
        if self.width.checked_mul(self.height) != Some(self.depth_m.len()) {
            return Err(invalid(
                "depth.depth_m",
                format!(
                    "{} values for a {} x {} image",
                    self.depth_m.len(),
                    self.width,
                    self.height
                ),
            ));
        }
        for (field, v) in [("depth.fx", self.fx), ("depth.fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(
                    field,
                    format!("focal length must be positive pixels, got {v}"),
                ));
            }
        }
        for (field, v) in [("depth.cx", self.cx), ("depth.cy", self.cy)] {
            if !v.is_finite() {
                return Err(invalid(field, format!("must be finite, got {v}")));
            }
        }
        validate_pose(camera_to_world)
    }
}

/// Refuses a camera pose with a non-finite translation or rotation.
fn validate_pose(pose: &Isometry3<f64>) -> Result<(), MapperError> {
    if !pose.translation.vector.iter().all(|v| v.is_finite()) {
        return Err(invalid("pose.translation", "must be finite"));
    }
    let q = pose.rotation.quaternion();
    if !(q.coords.iter().all(|v| v.is_finite()) && (q.norm() - 1.0).abs() < 1e-6) {
        return Err(invalid("pose.rotation", "must be a finite unit quaternion"));
    }
    Ok(())
}

/// One LiDAR sweep: the returns of beams cast from one `origin`, world frame, m, and the
/// directions of the beams that returned nothing within range (`open`: the sensor saw through
/// them, so the space along them is free out to the range). Directions the sweep never sampled
/// (above and below its fan) stay unknown.
#[derive(Debug, Clone, Copy)]
pub struct PointBatch<'a> {
    pub origin: Vector3<f64>,
    pub points: &'a [Vector3<f64>],
    /// Directions (any length) of the beams without a return.
    pub open: &'a [Vector3<f64>],
}

impl PointBatch<'_> {
    /// Refuses a non-finite origin or point (naming its index).
    pub(crate) fn validate(&self) -> Result<(), MapperError> {
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(invalid("points.origin", "must be finite"));
        }
        if let Some(i) = self
            .points
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            return Err(invalid(format!("points.points[{i}]"), "must be finite"));
        }
        if let Some(i) = self
            .open
            .iter()
            .position(|d| !(d.iter().all(|v| v.is_finite()) && d.norm() > 1e-9))
        {
            return Err(invalid(
                format!("points.open[{i}]"),
                "must be a finite, non-zero direction",
            ));
        }
        Ok(())
    }
}

/// A depth image looked up as a sensor: the pixel a voxel centre projects to.
pub(crate) struct Camera<'a> {
    pub image: &'a DepthImage<'a>,
    pub max_range_m: f64,
}

impl crate::tsdf::Sensor for Camera<'_> {
    #[inline]
    fn sample(&self, p: &Vector3<f64>) -> crate::tsdf::Sample {
        use crate::tsdf::Sample;
        let im = self.image;
        if p.z <= 1e-6 {
            return Sample::Outside;
        }
        let col = (im.fx * p.x / p.z + im.cx + 0.5).floor();
        let row = (im.fy * p.y / p.z + im.cy + 0.5).floor();
        if !(col >= 0.0 && col < im.width as f64 && row >= 0.0 && row < im.height as f64) {
            return Sample::Outside;
        }
        let d = im.depth_m[row as usize * im.width + col as usize] as f64;
        if d > 0.0 && d <= self.max_range_m {
            Sample::Return {
                measured_m: d,
                depth_m: p.z,
            }
        } else {
            Sample::NoReturn { depth_m: p.z }
        }
    }
}

/// The world box the camera sees within `range_m` (its origin and the far corners of its
/// pyramid).
pub(crate) fn view_bounds(
    image: &DepthImage,
    camera_to_world: &Isometry3<f64>,
    range_m: f64,
) -> (Vector3<f64>, Vector3<f64>) {
    let origin = camera_to_world.translation.vector;
    let (mut lo, mut hi) = (origin, origin);
    for (u, v) in [
        (-0.5, -0.5),
        (image.width as f64 - 0.5, -0.5),
        (-0.5, image.height as f64 - 0.5),
        (image.width as f64 - 0.5, image.height as f64 - 0.5),
    ] {
        let ray = Vector3::new((u - image.cx) / image.fx, (v - image.cy) / image.fy, 1.0);
        let far = origin + camera_to_world.rotation * (ray * range_m);
        lo = lo.inf(&far);
        hi = hi.sup(&far);
    }
    (lo, hi)
}

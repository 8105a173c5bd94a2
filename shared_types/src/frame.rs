//! Camera frames: a [`FrameHeader`] (the iceoryx2 user header) in front of a slice of pixel
//! bytes in shared memory. The camera writes the pixels straight into the loaned slice; readers
//! use them in place. No copy of the pixels anywhere on the path.

use crate::message;
use crate::validate::Invalid;
use crate::Stamp;
use iceoryx2::prelude::ZeroCopySend;

/// Pixel layouts a frame may carry (travels as `u32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    /// 8-bit blue, green, red, interleaved (OpenCV's native order).
    Bgr8 = 1,
    /// 8-bit grey.
    Mono8 = 2,
}

impl PixelFormat {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Bgr8),
            2 => Some(Self::Mono8),
            _ => None,
        }
    }
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Bgr8 => 3,
            Self::Mono8 => 1,
        }
    }
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "bgr8" => Some(Self::Bgr8),
            "mono8" => Some(Self::Mono8),
            _ => None,
        }
    }
}

message! {
    /// Describes the pixels that follow it.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
    pub struct FrameHeader (version = 1, layout = 0x81ac_4504_b4fe_748d) {
        /// `stamp.t_origin_ns` is the capture time [ns, CLOCK_MONOTONIC].
        pub stamp: Stamp => stamp,
        /// [px]
        pub width: u32 => value,
        /// [px]
        pub height: u32 => value,
        /// [bytes] from the start of one row to the next.
        pub stride: u32 => value,
        /// A [`PixelFormat`] as u32.
        pub pixel_format: u32 => value,
        /// Index of the frame in its source (file frame number, device sequence), for matching.
        pub source_index: u64 => value,
    }
}

impl FrameHeader {
    /// Bytes of pixel data this header describes.
    pub fn payload_len(&self) -> usize {
        self.stride as usize * self.height as usize
    }

    /// Checks the header against itself and against the slice it came with.
    pub fn validate(&self, payload_len: usize) -> Result<(), Invalid> {
        let Some(fmt) = PixelFormat::from_u32(self.pixel_format) else {
            return Err(Invalid {
                field: "pixel_format",
                reason: "unknown pixel format",
            });
        };
        if self.width == 0 || self.height == 0 || self.width > 16_384 || self.height > 16_384 {
            return Err(Invalid {
                field: "width/height",
                reason: "out of range",
            });
        }
        if (self.stride as usize) < self.width as usize * fmt.bytes_per_pixel() {
            return Err(Invalid {
                field: "stride",
                reason: "shorter than a row of pixels",
            });
        }
        if self.payload_len() > payload_len {
            return Err(Invalid {
                field: "stride*height",
                reason: "larger than the pixel slice",
            });
        }
        Ok(())
    }
}

/// A header in front of a slice of shared memory (camera frames, depth frames): what the bus
/// needs to stamp it on sending and to check it against its slice on receiving.
pub trait SliceHeader:
    crate::Topic + ZeroCopySend + Copy + Default + core::fmt::Debug + 'static
{
    fn stamp(&self) -> &Stamp;
    fn stamp_mut(&mut self) -> &mut Stamp;
    /// Bytes of the slice this header describes.
    fn payload_len(&self) -> usize;
    /// Checks the header against itself and against the slice it came with.
    fn validate(&self, payload_len: usize) -> Result<(), Invalid>;
}

impl SliceHeader for FrameHeader {
    fn stamp(&self) -> &Stamp {
        &self.stamp
    }
    fn stamp_mut(&mut self) -> &mut Stamp {
        &mut self.stamp
    }
    fn payload_len(&self) -> usize {
        FrameHeader::payload_len(self)
    }
    fn validate(&self, payload_len: usize) -> Result<(), Invalid> {
        FrameHeader::validate(self, payload_len)
    }
}

/// Depth pixel encodings a depth frame may carry (travels as `u32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum DepthFormat {
    /// 16-bit unsigned little-endian counts of `depth_unit_m` along the optical axis (z-depth,
    /// as RGB-D cameras report it: V4L2 `Z16`, GStreamer `GRAY16_LE`, 16-bit PNG datasets);
    /// 0 means no return.
    Z16 = 1,
}

impl DepthFormat {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Z16),
            _ => None,
        }
    }
    pub fn bytes_per_pixel(self) -> usize {
        2
    }
}

message! {
    /// Describes a depth image that follows it, and the sensor that took it: its pinhole intrinsics,
    /// its depth unit and where it sits on the drone. The mapper needs nothing else but the drone's
    /// pose at `stamp.t_origin_ns` to place every pixel in the world.
    ///
    /// The optical frame is OpenCV's: z forward, x right, y down; pixel (`col`, `row`) looks along
    /// `((col - cx) / fx, (row - cy) / fy, 1)`.
    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    pub struct DepthFrameHeader (version = 1, layout = 0x3800_ae4e_d166_85f1) {
        /// `stamp.t_origin_ns` is the capture time [ns, CLOCK_MONOTONIC].
        pub stamp: Stamp => stamp,
        /// [px]
        pub width: u32 => value,
        /// [px]
        pub height: u32 => value,
        /// [bytes] from the start of one row to the next.
        pub stride: u32 => value,
        /// A [`DepthFormat`] as u32.
        pub depth_format: u32 => value,
        /// Index of the frame in its source (file number, device sequence).
        pub source_index: u64 => value,
        /// [px] focal lengths and principal point of this image.
        pub fx: f64 => value,
        pub fy: f64 => value,
        pub cx: f64 => value,
        pub cy: f64 => value,
        /// [m] one count of depth.
        pub depth_unit_m: f64 => value,
        /// [m] the sensor's valid range: closer or further counts are not returns.
        pub min_range_m: f32 => value,
        pub max_range_m: f32 => value,
        /// [m] the optical centre on the drone, body frame FLU.
        pub mount_flu_m: [f64; 3] => value,
        /// Rotation optical frame -> body FLU, quaternion [w, x, y, z].
        pub q_flu_optical: [f64; 4] => value,
    }
}

impl SliceHeader for DepthFrameHeader {
    fn stamp(&self) -> &Stamp {
        &self.stamp
    }
    fn stamp_mut(&mut self) -> &mut Stamp {
        &mut self.stamp
    }
    fn payload_len(&self) -> usize {
        self.stride as usize * self.height as usize
    }
    fn validate(&self, payload_len: usize) -> Result<(), Invalid> {
        let bad = |field, reason| Err(Invalid { field, reason });
        let Some(fmt) = DepthFormat::from_u32(self.depth_format) else {
            return bad("depth_format", "unknown depth format");
        };
        if self.width == 0 || self.height == 0 || self.width > 16_384 || self.height > 16_384 {
            return bad("width/height", "out of range");
        }
        if (self.stride as usize) < self.width as usize * fmt.bytes_per_pixel() {
            return bad("stride", "shorter than a row of pixels");
        }
        if self.payload_len() > payload_len {
            return bad("stride*height", "larger than the depth slice");
        }
        for (field, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0 && v < 1e6) {
                return bad(field, "focal length must be positive pixels");
            }
        }
        for (field, v) in [("cx", self.cx), ("cy", self.cy)] {
            if !(v.is_finite() && v.abs() < 1e6) {
                return bad(field, "principal point must be finite pixels");
            }
        }
        if !(self.depth_unit_m.is_finite() && self.depth_unit_m > 0.0 && self.depth_unit_m <= 1.0) {
            return bad("depth_unit_m", "must be in (0, 1] m per count");
        }
        let (lo, hi) = (self.min_range_m, self.max_range_m);
        if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi && hi <= 1_000.0) {
            return bad("min_range_m/max_range_m", "need 0 <= min < max <= 1000 m");
        }
        if !self
            .mount_flu_m
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 10.0)
        {
            return bad("mount_flu_m", "must be finite, within 10 m of the body");
        }
        let n2: f64 = self.q_flu_optical.iter().map(|c| c * c).sum();
        if !(n2.is_finite() && (n2 - 1.0).abs() < 1e-3) {
            return bad("q_flu_optical", "not a unit quaternion");
        }
        Ok(())
    }
}

impl DepthFrameHeader {
    /// Depth in metres of the `count` a pixel holds, or `None` when it is no return (0, or
    /// outside the sensor's range).
    pub fn depth_m(&self, count: u16) -> Option<f32> {
        let d = (count as f64 * self.depth_unit_m) as f32;
        (count != 0 && d >= self.min_range_m && d <= self.max_range_m).then_some(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_header() -> DepthFrameHeader {
        DepthFrameHeader {
            width: 4,
            height: 2,
            stride: 8,
            depth_format: DepthFormat::Z16 as u32,
            fx: 100.0,
            fy: 100.0,
            cx: 2.0,
            cy: 1.0,
            depth_unit_m: 0.001,
            min_range_m: 0.2,
            max_range_m: 8.0,
            q_flu_optical: [0.5, -0.5, 0.5, -0.5],
            ..DepthFrameHeader::default()
        }
    }

    #[test]
    fn a_depth_header_that_cannot_place_its_pixels_is_refused_naming_the_field() {
        assert!(depth_header().validate(16).is_ok());
        let field = |h: DepthFrameHeader, len: usize| h.validate(len).unwrap_err().field;
        assert_eq!(field(depth_header(), 15), "stride*height");
        let bad = |f: fn(&mut DepthFrameHeader)| {
            let mut h = depth_header();
            f(&mut h);
            field(h, 1 << 20)
        };
        assert_eq!(bad(|h| h.depth_format = 7), "depth_format");
        assert_eq!(bad(|h| h.stride = 7), "stride");
        assert_eq!(bad(|h| h.fx = f64::NAN), "fx");
        assert_eq!(bad(|h| h.cy = f64::INFINITY), "cy");
        assert_eq!(bad(|h| h.depth_unit_m = 0.0), "depth_unit_m");
        assert_eq!(bad(|h| h.max_range_m = 0.1), "min_range_m/max_range_m");
        assert_eq!(bad(|h| h.mount_flu_m[1] = 50.0), "mount_flu_m");
        assert_eq!(
            bad(|h| h.q_flu_optical = [1.0, 1.0, 0.0, 0.0]),
            "q_flu_optical"
        );
    }
}

//! Camera frames: a [`FrameHeader`] (the iceoryx2 user header) in front of a slice of pixel
//! bytes in shared memory. The camera writes the pixels straight into the loaned slice; readers
//! use them in place. No copy of the pixels anywhere on the path.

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

/// Describes the pixels that follow it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
#[type_name("cinepilot.FrameHeader.v1")]
pub struct FrameHeader {
    /// `stamp.t_origin_ns` is the capture time [ns, CLOCK_MONOTONIC].
    pub stamp: Stamp,
    /// [px]
    pub width: u32,
    /// [px]
    pub height: u32,
    /// [bytes] from the start of one row to the next.
    pub stride: u32,
    /// A [`PixelFormat`] as u32.
    pub pixel_format: u32,
    /// Index of the frame in its source (file frame number, device sequence), for matching.
    pub source_index: u64,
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

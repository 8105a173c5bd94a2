//! The depth camera: 16-bit depth images from a real sensor or a recording, behind one trait,
//! chosen by `[depth_camera.params.source] kind`. The process (`main.rs`) writes each image
//! straight into a loaned slice of shared memory on `depth_frames`, behind a
//! [`shared_types::DepthFrameHeader`] that carries the sensor's intrinsics, depth unit and mount,
//! so the mapper can place every pixel with nothing but the drone's pose at the capture time.
//!
//! | kind | source |
//! |---|---|
//! | `v4l2` | a V4L2 depth node streaming `Z16 ` or `Y16 ` ([`V4l2Source`], the `v4l` crate) |
//! | `gstreamer` | a pipeline ending in `appsink` that delivers `GRAY16_LE` ([`GstSource`], the camera's [`LiveSource`]) |
//! | `png_sequence` | a directory of 16-bit PNGs in name order, paced ([`PngSequence`]) |

pub mod params;
mod png;
mod v4l2;

pub use params::{DepthCameraParams, DepthSourceParams, IntrinsicsParams, MountParams};
pub use png::PngSequence;
pub use v4l2::V4l2Source;

use camera::{FrameSource, LiveSource};
use opencv::core::Mat;
use opencv::prelude::*;
use shared_types::monotonic_ns;

/// A failure of a depth source, naming the device, pipeline or file.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("depth source '{source_name}': {reason}")]
    Open { source_name: String, reason: String },
    /// One frame could not be had; the next may be fine (dropped and counted).
    #[error("depth source '{source_name}': {reason}")]
    Frame { source_name: String, reason: String },
    #[error("depth source '{source_name}': end of stream")]
    End { source_name: String },
}

/// One depth image as the source delivered it: rows of little-endian `u16` counts.
pub struct DepthImage<'a> {
    pub width: u32,
    pub height: u32,
    /// [bytes] from one row to the next in `bytes`.
    pub stride: usize,
    pub bytes: &'a [u8],
    /// [ns, CLOCK_MONOTONIC]
    pub t_capture_ns: u64,
    pub source_index: u64,
}

impl DepthImage<'_> {
    /// Copies the image into `out` as packed rows (`width * 2` bytes each), after checking it
    /// has the size the intrinsics are for.
    pub fn write_packed(&self, width: u32, height: u32, out: &mut [u8]) -> Result<(), String> {
        if (self.width, self.height) != (width, height) {
            return Err(format!(
                "image is {}x{}, the intrinsics are for {width}x{height}",
                self.width, self.height
            ));
        }
        let row = width as usize * 2;
        if self.stride < row || self.bytes.len() < self.stride * (height as usize - 1) + row {
            return Err(format!(
                "{} bytes with stride {} cannot hold {width}x{height} 16-bit pixels",
                self.bytes.len(),
                self.stride
            ));
        }
        if out.len() < row * height as usize {
            return Err("the frame slice is too small".into());
        }
        for (r, dst) in out.chunks_exact_mut(row).take(height as usize).enumerate() {
            dst.copy_from_slice(&self.bytes[r * self.stride..r * self.stride + row]);
        }
        Ok(())
    }
}

/// Where depth images come from.
pub trait DepthSource {
    /// The device, pipeline or directory, for logs and errors.
    fn name(&self) -> &str;
    /// Whether an image is due at `now_ns` (paced sources say no between images; live ones
    /// always say yes and block in [`DepthSource::capture`]).
    fn due(&mut self, now_ns: u64) -> bool;
    /// The next image.
    fn capture(&mut self) -> Result<DepthImage<'_>, SourceError>;
}

/// Opens the configured source; relative directories are resolved from `base`.
pub fn open_source(
    params: &DepthSourceParams,
    width: u32,
    height: u32,
    base: &std::path::Path,
) -> Result<Box<dyn DepthSource>, SourceError> {
    Ok(match params {
        DepthSourceParams::V4l2 {
            device,
            fourcc,
            fps,
        } => Box::new(V4l2Source::open(device, fourcc, width, height, *fps)?),
        DepthSourceParams::Gstreamer { pipeline } => Box::new(GstSource::open(pipeline)?),
        DepthSourceParams::PngSequence { dir, fps, looping } => {
            Box::new(PngSequence::open(&base.join(dir), *fps, *looping)?)
        }
    })
}

/// A GStreamer pipeline through the camera's OpenCV source, delivering 16-bit single-channel
/// images (`GRAY16_LE` reaches OpenCV as `CV_16UC1`, unconverted).
pub struct GstSource {
    live: LiveSource,
}

impl GstSource {
    pub fn open(pipeline: &str) -> Result<Self, SourceError> {
        let mut live = LiveSource::gstreamer(pipeline).map_err(SourceError::from)?;
        // Keep the 16-bit samples: no conversion to 8-bit colour.
        live.keep_native_format();
        Ok(Self { live })
    }
}

impl DepthSource for GstSource {
    fn name(&self) -> &str {
        self.live.name()
    }
    fn due(&mut self, _now_ns: u64) -> bool {
        true
    }
    fn capture(&mut self) -> Result<DepthImage<'_>, SourceError> {
        let name = self.live.name().to_string();
        let c = self.live.capture(monotonic_ns())?;
        image_of_mat(c.image, &name, c.t_capture_ns, c.source_index)
    }
}

/// The camera's source errors, as the depth camera's (a failed read is a failed frame).
impl From<camera::SourceError> for SourceError {
    fn from(e: camera::SourceError) -> Self {
        match e {
            camera::SourceError::Open {
                source_name,
                reason,
            } => Self::Open {
                source_name,
                reason,
            },
            camera::SourceError::Read {
                source_name,
                reason,
            } => Self::Frame {
                source_name,
                reason: format!("read failed: {reason}"),
            },
            camera::SourceError::End { source_name } => Self::End { source_name },
        }
    }
}

/// A 16-bit single-channel `Mat` as a depth image (refused, naming `name`, if it is not one).
pub(crate) fn image_of_mat<'a>(
    m: &'a Mat,
    name: &str,
    t_capture_ns: u64,
    source_index: u64,
) -> Result<DepthImage<'a>, SourceError> {
    let frame_err = |reason: String| SourceError::Frame {
        source_name: name.to_string(),
        reason,
    };
    if m.typ() != opencv::core::CV_16UC1 {
        return Err(frame_err(format!(
            "image type {} is not 16-bit single-channel depth",
            opencv::core::type_to_string(m.typ()).unwrap_or_default()
        )));
    }
    let stride = m.step1(0).map_err(|e| frame_err(e.to_string()))? * 2;
    let rows = m.rows() as usize;
    let len = if rows == 0 {
        0
    } else {
        stride * (rows - 1) + m.cols() as usize * 2
    };
    // SAFETY: the Mat owns at least `len` bytes from `data()`: `rows - 1` whole strides and one
    // row of `cols` 16-bit pixels; the slice lives as long as the borrow of `m`.
    let bytes = unsafe { std::slice::from_raw_parts(m.data(), len) };
    Ok(DepthImage {
        width: m.cols() as u32,
        height: m.rows() as u32,
        stride,
        bytes,
        t_capture_ns,
        source_index,
    })
}

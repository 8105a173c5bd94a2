//! The camera: frame sources behind one trait, and the writer that puts their images straight
//! into loaned shared memory at the configured size and pixel format.

pub mod file;
pub mod shm;

pub use file::FileSource;
pub use shm::{write_into, FrameGeometry};

use opencv::core::Mat;

/// A failure of a frame source, naming the device or file.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    #[error("camera source '{source_name}': {reason}")]
    Open { source_name: String, reason: String },
    #[error("camera source '{source_name}': read failed: {reason}")]
    Read { source_name: String, reason: String },
    #[error("camera source '{source_name}': end of stream")]
    End { source_name: String },
}

/// One captured image, still in the source's own size and format.
pub struct Captured<'a> {
    pub image: &'a Mat,
    /// [ns, CLOCK_MONOTONIC] when the image was captured (for a file: when it was read).
    pub t_capture_ns: u64,
    /// The frame's index in its source.
    pub source_index: u64,
}

/// Where frames come from: a video file now; a V4L2 device, a GStreamer pipeline and the
/// simulator's rendered view slot in behind the same trait.
pub trait FrameSource {
    /// A human-readable name for logs and errors (the path or device).
    fn name(&self) -> &str;
    /// Whether a new frame is due at `now_ns` (sources paced in real time say no between frames).
    fn due(&mut self, now_ns: u64) -> bool;
    /// Captures the next frame. Frames skipped to keep real-time pacing are counted in
    /// [`FrameSource::dropped`].
    fn capture(&mut self, now_ns: u64) -> Result<Captured<'_>, SourceError>;
    /// Frames skipped so far because the process fell behind the source's pace.
    fn dropped(&self) -> u64;
}

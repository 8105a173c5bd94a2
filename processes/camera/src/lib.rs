//! The camera: frame sources behind one trait, chosen by `[camera.params.source] kind`. The
//! process (`main.rs`) puts their images straight into loaned shared memory at the configured
//! size and pixel format with `frame_codec::FrameWriter`.
//!
//! | kind | source |
//! |---|---|
//! | `file` | a video file, paced in real time ([`FileSource`]) |
//! | `v4l2` | a `/dev/videoN` device ([`LiveSource::v4l2`]) |
//! | `gstreamer` | a GStreamer pipeline ending in `appsink` ([`LiveSource::gstreamer`]) |
//! | `sim` | the simulator's rendered view of its ground truth ([`SimSource`]) |

pub mod file;
pub mod live;
pub mod params;
pub mod sim;

pub use file::FileSource;
pub use live::LiveSource;
pub use params::{CameraParams, CameraSource, SimViewParams, V4l2Params, VTEST_AVI};
pub use sim::SimSource;

use opencv::core::Mat;
use shared_types::SimTruth;
use std::path::Path;
use std::sync::Arc;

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
    /// [ns, CLOCK_MONOTONIC] when the image was captured (a file: when it was read; a live
    /// camera: when the driver handed it over; the sim view: the time of the truth it shows).
    pub t_capture_ns: u64,
    /// The frame's index in its source.
    pub source_index: u64,
}

/// Where frames come from: a video file, a V4L2 device, a GStreamer pipeline or the
/// simulator's rendered view.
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
    /// Frames published late: a live camera delivered them late, or the sim view rendered them
    /// from stale truth.
    fn late(&self) -> u64 {
        0
    }
    /// Whether the source renders the simulator's ground truth (then feed it with
    /// [`FrameSource::set_truth`]).
    fn wants_truth(&self) -> bool {
        false
    }
    /// The latest ground truth, for the sim view; other sources ignore it.
    fn set_truth(&mut self, _truth: &SimTruth) {}
}

/// Opens the configured source. `config_file` anchors the sim view's relative map paths;
/// `width` x `height` is the `[frames]` size the sim view renders at.
pub fn open_source(
    source: &CameraSource,
    width: u32,
    height: u32,
    config_file: &Path,
) -> Result<Box<dyn FrameSource>, SourceError> {
    Ok(match source {
        CameraSource::File { path, looping, fps } => {
            let s = FileSource::open(path, *fps, *looping)?;
            tracing::info!(file = %path.display(), fps = s.fps(), frames = s.frames_in_file(), "file source open");
            Box::new(s)
        }
        CameraSource::V4l2(p) => Box::new(LiveSource::v4l2(p)?),
        CameraSource::Gstreamer { pipeline } => Box::new(LiveSource::gstreamer(pipeline)?),
        CameraSource::Sim(p) => {
            let started = std::time::Instant::now();
            let sprites = Arc::new(sim::SpriteSet::load_or_extract(&p.actor_video)?);
            tracing::info!(
                video = %p.actor_video.display(),
                tracks = sprites.tracks.len(),
                frames = sprites.tracks.iter().map(|t| t.frames.len()).sum::<usize>(),
                seconds = started.elapsed().as_secs_f64(),
                "pedestrian sprites ready (cut out, or from the cache)"
            );
            Box::new(SimSource::open(p, width, height, config_file, sprites)?)
        }
    })
}

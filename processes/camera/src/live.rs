//! Live cameras through OpenCV's `VideoCapture`: a V4L2 device or a GStreamer pipeline.
//!
//! A live camera paces itself: `read` blocks until the next frame, so a frame is always due.
//! Frames are stamped when `read` returns (the driver's own timestamps are not trusted across
//! back ends). Drops are inferred from the gaps between frames: a gap of more than 1.5 nominal
//! periods counts the frames that should have filled it; a frame the camera took more than 1.5
//! periods to deliver after it was asked for counts as late.

use crate::params::V4l2Params;
use crate::{Captured, FrameSource, SourceError};
use opencv::core::Mat;
use opencv::prelude::*;
use opencv::videoio::{self, VideoCapture, VideoWriter};
use shared_types::monotonic_ns;

pub struct LiveSource {
    name: String,
    cap: VideoCapture,
    image: Mat,
    period_ns: u64,
    last_capture_ns: Option<u64>,
    index: u64,
    dropped: u64,
    late: u64,
}

impl LiveSource {
    /// Opens the V4L2 device and asks for the configured mode.
    pub fn v4l2(p: &V4l2Params) -> Result<Self, SourceError> {
        let name = p.device.display().to_string();
        let open_err = |reason: String| SourceError::Open {
            source_name: name.clone(),
            reason,
        };
        if !p.device.exists() {
            return Err(open_err(
                "no such device (is the camera plugged in? `v4l2-ctl --list-devices` lists them)"
                    .into(),
            ));
        }
        require_backend(videoio::CAP_V4L2, "V4L2", &name)?;
        let mut cap = VideoCapture::from_file(&name, videoio::CAP_V4L2)
            .map_err(|e| open_err(e.to_string()))?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(open_err(
                "OpenCV's V4L2 back end cannot open it (busy, or not a capture device)".into(),
            ));
        }
        let set = |cap: &mut VideoCapture, prop: i32, v: f64| cap.set(prop, v).unwrap_or(false);
        if let Some(f) = &p.fourcc {
            let c: Vec<char> = f.chars().collect();
            let code =
                VideoWriter::fourcc(c[0], c[1], c[2], c[3]).map_err(|e| open_err(e.to_string()))?;
            set(&mut cap, videoio::CAP_PROP_FOURCC, code as f64);
        }
        if let Some(w) = p.width {
            set(&mut cap, videoio::CAP_PROP_FRAME_WIDTH, w as f64);
        }
        if let Some(h) = p.height {
            set(&mut cap, videoio::CAP_PROP_FRAME_HEIGHT, h as f64);
        }
        if let Some(fps) = p.fps {
            set(&mut cap, videoio::CAP_PROP_FPS, fps);
        }
        let got = |prop| cap.get(prop).unwrap_or(0.0);
        tracing::info!(
            device = %name,
            width = got(videoio::CAP_PROP_FRAME_WIDTH),
            height = got(videoio::CAP_PROP_FRAME_HEIGHT),
            fps = got(videoio::CAP_PROP_FPS),
            "V4L2 mode in effect"
        );
        Ok(Self::new(name, cap, p.fps))
    }

    /// Opens a GStreamer pipeline that ends in `appsink`.
    pub fn gstreamer(pipeline: &str) -> Result<Self, SourceError> {
        let name = format!("gstreamer pipeline '{pipeline}'");
        require_backend(videoio::CAP_GSTREAMER, "GStreamer", &name)?;
        let cap = VideoCapture::from_file(pipeline, videoio::CAP_GSTREAMER).map_err(|e| {
            SourceError::Open {
                source_name: name.clone(),
                reason: e.to_string(),
            }
        })?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(SourceError::Open {
                source_name: name,
                reason: "GStreamer cannot start it (check it with gst-launch-1.0; it must end in \
                         appsink and deliver BGR, e.g. '... ! videoconvert ! appsink', or for a \
                         depth camera 16-bit grey, '... ! video/x-raw,format=GRAY16_LE ! appsink')"
                    .into(),
            });
        }
        Ok(Self::new(name, cap, None))
    }

    /// Asks the back end to hand over the source's own samples (16-bit depth) instead of
    /// converting them to 8-bit colour (`CAP_PROP_CONVERT_RGB`; back ends that never convert
    /// ignore it).
    pub fn keep_native_format(&mut self) {
        let _ = self.cap.set(videoio::CAP_PROP_CONVERT_RGB, 0.0);
    }

    fn new(name: String, cap: VideoCapture, fps: Option<f64>) -> Self {
        let reported = cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0);
        let fps = fps
            .or((reported.is_finite() && reported > 0.0).then_some(reported))
            .unwrap_or(30.0);
        Self {
            name,
            cap,
            image: Mat::default(),
            period_ns: (1e9 / fps) as u64,
            last_capture_ns: None,
            index: 0,
            dropped: 0,
            late: 0,
        }
    }
}

/// Fails with a clear message when this OpenCV build has no `api` back end.
fn require_backend(api: i32, label: &str, source_name: &str) -> Result<(), SourceError> {
    let built: Vec<videoio::VideoCaptureAPIs> = videoio::get_backends()
        .map(|v| v.iter().collect())
        .unwrap_or_default();
    if built.iter().any(|&b| b as i32 == api) {
        return Ok(());
    }
    let names: Vec<String> = built
        .iter()
        .filter_map(|&b| videoio::get_backend_name(b).ok())
        .collect();
    Err(SourceError::Open {
        source_name: source_name.to_string(),
        reason: format!(
            "this OpenCV build has no {label} support (videoio back ends: {})",
            names.join(", ")
        ),
    })
}

impl FrameSource for LiveSource {
    fn name(&self) -> &str {
        &self.name
    }

    fn due(&mut self, _now_ns: u64) -> bool {
        true
    }

    fn capture(&mut self, now_ns: u64) -> Result<Captured<'_>, SourceError> {
        let ok = self
            .cap
            .read(&mut self.image)
            .map_err(|e| SourceError::Read {
                source_name: self.name.clone(),
                reason: e.to_string(),
            })?;
        if !ok || self.image.empty() {
            return Err(SourceError::End {
                source_name: self.name.clone(),
            });
        }
        let t = monotonic_ns();
        if let Some(last) = self.last_capture_ns {
            let gap = t.saturating_sub(last);
            if gap * 2 > self.period_ns * 3 {
                self.dropped += (gap + self.period_ns / 2) / self.period_ns - 1;
            }
        }
        if t.saturating_sub(now_ns) * 2 > self.period_ns * 3 {
            self.late += 1;
        }
        self.last_capture_ns = Some(t);
        let index = self.index;
        self.index += 1;
        Ok(Captured {
            image: &self.image,
            t_capture_ns: t,
            source_index: index,
        })
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }

    fn late(&self) -> u64 {
        self.late
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    #[test]
    fn missing_v4l2_device_is_named_at_start_up() {
        let p = V4l2Params {
            device: PathBuf::from("/dev/video99"),
            width: Some(640),
            height: Some(480),
            fps: Some(30.0),
            fourcc: Some("MJPG".into()),
        };
        let e = LiveSource::v4l2(&p).err().expect("no /dev/video99 here");
        let text = e.to_string();
        assert!(text.contains("/dev/video99"), "{text}");
        assert!(text.contains("no such device"), "{text}");
    }

    #[test]
    fn gstreamer_test_pattern_streams_or_is_reported_unsupported() {
        match LiveSource::gstreamer(
            "videotestsrc num-buffers=20 ! video/x-raw,width=320,height=240 ! videoconvert ! \
             video/x-raw,format=BGR ! appsink",
        ) {
            Ok(mut src) => {
                let c = src.capture(monotonic_ns()).expect("a test-pattern frame");
                assert_eq!((c.image.cols(), c.image.rows()), (320, 240));
                assert!(c.t_capture_ns > 0);
                eprintln!("GStreamer streamed the test pattern");
            }
            Err(e) => {
                let text = e.to_string();
                assert!(
                    text.contains("no GStreamer support") || text.contains("gst-launch"),
                    "{text}"
                );
                eprintln!("GStreamer unavailable: {text}");
            }
        }
    }

    #[test]
    fn broken_gstreamer_pipeline_is_a_clear_error() {
        let e = LiveSource::gstreamer("nosuchelement ! appsink")
            .err()
            .unwrap();
        assert!(e.to_string().contains("nosuchelement"), "{e}");
    }
}

//! The annotated camera video of a simulated flight (`camera.avi` in `--out`): every frame the
//! recorder receives, with the detector's boxes (green), the tracker's box (yellow while
//! tracking, orange while coasting) and the shot's desired screen position (a blue cross).

use std::path::{Path, PathBuf};

use opencv::core::{Mat, Point, Rect, Scalar, Size};
use opencv::prelude::*;
use opencv::{imgproc, videoio};
use shared_types::{track_status, Detections, FrameHeader, Track};

/// Writes annotated frames; counts what it wrote and what it could not.
pub struct VideoRecorder {
    path: PathBuf,
    writer: Option<videoio::VideoWriter>,
    fps: f64,
    desired: (f64, f64),
    detections: Option<Detections>,
    track: Option<Track>,
    pub frames: u64,
    pub failed: u64,
    canvas: Mat,
}

impl VideoRecorder {
    /// A recorder writing to `path` at `fps`, marking `desired` (fractions of width, height).
    pub fn new(path: &Path, fps: f64, desired: (f64, f64)) -> Self {
        Self {
            path: path.to_path_buf(),
            writer: None,
            fps,
            desired,
            detections: None,
            track: None,
            frames: 0,
            failed: 0,
            canvas: Mat::default(),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn on_detections(&mut self, d: &Detections) {
        self.detections = Some(*d);
    }

    pub fn on_track(&mut self, t: &Track) {
        self.track = Some(*t);
    }

    /// Annotates and writes one frame. Errors are counted (and the first logged), never fatal:
    /// the flight and its report matter more than the video.
    pub fn on_frame(&mut self, header: &FrameHeader, pixels: &[u8]) {
        if let Err(e) = self.write(header, pixels) {
            self.failed += 1;
            if self.failed == 1 {
                tracing::warn!("camera video {}: {e}", self.path.display());
            }
        }
    }

    fn write(&mut self, header: &FrameHeader, pixels: &[u8]) -> Result<(), String> {
        let msg = |e: opencv::Error| e.to_string();
        let m = frame_codec::FrameView::from_slice(header, pixels).map_err(|e| e.to_string())?;
        if m.channels() == 1 {
            imgproc::cvt_color_def(&*m, &mut self.canvas, imgproc::COLOR_GRAY2BGR)
        } else {
            m.copy_to(&mut self.canvas)
        }
        .map_err(msg)?;
        let (w, h) = (header.width as i32, header.height as i32);
        if self.writer.is_none() {
            let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').map_err(msg)?;
            let writer =
                videoio::VideoWriter::new(&self.path, fourcc, self.fps, Size::new(w, h), true)
                    .map_err(msg)?;
            if !writer.is_opened().map_err(msg)? {
                return Err("OpenCV cannot open the video for writing".into());
            }
            self.writer = Some(writer);
        }
        let rect = |b: &shared_types::BoxPx| {
            Rect::new(
                b.x as i32,
                b.y as i32,
                b.w.max(1.0) as i32,
                b.h.max(1.0) as i32,
            )
        };
        if let Some(d) = &self.detections {
            for item in &d.items[..(d.n as usize).min(d.items.len())] {
                imgproc::rectangle(
                    &mut self.canvas,
                    rect(&item.bbox),
                    Scalar::new(0.0, 200.0, 0.0, 0.0),
                    1,
                    imgproc::LINE_8,
                    0,
                )
                .map_err(msg)?;
            }
        }
        if let Some(t) = &self.track {
            let color = match t.status {
                track_status::TRACKING => Some(Scalar::new(0.0, 230.0, 255.0, 0.0)),
                track_status::COASTING => Some(Scalar::new(0.0, 140.0, 255.0, 0.0)),
                _ => None,
            };
            if let Some(c) = color {
                imgproc::rectangle(&mut self.canvas, rect(&t.bbox), c, 2, imgproc::LINE_8, 0)
                    .map_err(msg)?;
            }
        }
        let (x, y) = (
            (self.desired.0 * w as f64) as i32,
            (self.desired.1 * h as f64) as i32,
        );
        let blue = Scalar::new(255.0, 80.0, 0.0, 0.0);
        for (a, b) in [
            (Point::new(x - 10, y), Point::new(x + 10, y)),
            (Point::new(x, y - 10), Point::new(x, y + 10)),
        ] {
            imgproc::line(&mut self.canvas, a, b, blue, 2, imgproc::LINE_8, 0).map_err(msg)?;
        }
        let status = match self.track.map(|t| t.status) {
            Some(track_status::TRACKING) => "tracking",
            Some(track_status::COASTING) => "coasting",
            Some(_) => "lost",
            None => "no track",
        };
        imgproc::put_text(
            &mut self.canvas,
            &format!("frame {}  {status}", header.stamp.seq),
            Point::new(8, 20),
            imgproc::FONT_HERSHEY_SIMPLEX,
            0.5,
            Scalar::new(255.0, 255.0, 255.0, 0.0),
            1,
            imgproc::LINE_AA,
            false,
        )
        .map_err(msg)?;
        self.writer
            .as_mut()
            .expect("opened above")
            .write(&self.canvas)
            .map_err(msg)?;
        self.frames += 1;
        Ok(())
    }

    /// Closes the file.
    pub fn finish(&mut self) {
        if let Some(mut w) = self.writer.take() {
            let _ = w.release();
        }
    }
}

//! The reading end of the frame codec for the processes that consume frames (the detector, the
//! tracker): take the latest frame as a [`FrameView`], run the algorithm on it, and record in
//! one latency series both how long that took and how many frames could not be read (logged
//! at the first, then at most every 10 s).

use crate::{FrameError, FrameView};
use harness::{FrameSubscriber, Recorder, Throttle};
use opencv::core::Mat;
use shared_types::monotonic_ns;

/// Reads frames for one process, timing its work per frame in the series `series` of its
/// [`Recorder`] and counting the unreadable frames in that series' `invalid`.
#[derive(Debug, Clone)]
pub struct FrameReader {
    series: &'static str,
    dropped_log: Throttle,
}

impl FrameReader {
    /// A reader recording into `series` (`inference` for the detector, `track` for the
    /// tracker: `cinepilot top` and the flight report show them under these names).
    pub fn new(series: &'static str) -> Self {
        Self {
            series,
            dropped_log: Throttle::default(),
        }
    }

    /// The newest frame queued on `frames` as a view over shared memory, or `None` when no new
    /// frame came or the newest cannot be read as an image (then it is dropped and counted).
    pub fn take_latest(
        &mut self,
        frames: &FrameSubscriber,
        rec: &mut Recorder,
    ) -> Option<FrameView<'static>> {
        let sample = frames.take_latest()?;
        self.accept(rec, FrameView::from_sample(sample))
    }

    /// Runs `f` on the frame's image and records how long it took. The frame is released to
    /// the camera as soon as `f` returns, before the caller publishes anything.
    pub fn process<R>(
        &self,
        rec: &mut Recorder,
        frame: FrameView<'_>,
        f: impl FnOnce(&Mat) -> R,
    ) -> R {
        let t0 = monotonic_ns();
        let out = f(&frame);
        rec.series(self.series).record_ns(monotonic_ns() - t0);
        drop(frame);
        out
    }

    /// The view, or `None` after counting (and, rate-limited, logging) why there is none.
    fn accept<'a>(
        &mut self,
        rec: &mut Recorder,
        view: Result<FrameView<'a>, FrameError>,
    ) -> Option<FrameView<'a>> {
        match view {
            Ok(view) => Some(view),
            Err(e) => {
                let series = rec.series(self.series);
                series.invalid += 1;
                if let Some(since_last) = self.dropped_log.hit() {
                    tracing::warn!(dropped = series.invalid, since_last, "dropped a frame: {e}");
                }
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FrameGeometry, FrameWriter};
    use harness::Bus;
    use opencv::core::{Scalar, CV_8UC3};
    use opencv::prelude::*;
    use shared_types::{FrameHeader, PixelFormat};

    #[test]
    fn a_header_larger_than_its_pixels_is_refused_and_counted() {
        let mut reader = FrameReader::new("inference");
        let mut rec = Recorder::new("test", None);
        let pixels = vec![0u8; 4 * 3 * 2];
        let fits = FrameGeometry {
            width: 4,
            height: 2,
            format: PixelFormat::Bgr8,
        }
        .header(0, 0);
        let too_tall = FrameHeader { height: 3, ..fits };
        for (header, pixels) in [(too_tall, &pixels[..]), (fits, &pixels[..6])] {
            let view = FrameView::from_slice(&header, pixels);
            assert!(reader.accept(&mut rec, view).is_none());
        }
        assert_eq!(rec.series("inference").invalid, 2);
        let view = FrameView::from_slice(&fits, &pixels);
        assert!(reader.accept(&mut rec, view).is_some());
        assert_eq!(rec.series("inference").invalid, 2);
    }

    #[test]
    fn processing_a_frame_is_timed_in_the_readers_series() {
        let reader = FrameReader::new("track");
        let mut rec = Recorder::new("test", None);
        let pixels = [9u8; 6];
        let header = FrameGeometry {
            width: 3,
            height: 2,
            format: PixelFormat::Mono8,
        }
        .header(0, 0);
        let view = FrameView::from_slice(&header, &pixels).unwrap();
        let cols = reader.process(&mut rec, view, |image| image.cols());
        assert_eq!(cols, 3);
        assert_eq!(rec.series("track").hist.len(), 1);
        assert_eq!(rec.series("track").invalid, 0);
    }

    #[test]
    fn a_frame_written_into_a_loan_is_read_from_shared_memory_unchanged() {
        let domain = format!("cpfc_codec_{}", std::process::id());
        let bus = Bus::open(&domain, "frame_codec_test").unwrap();
        let geometry = FrameGeometry {
            width: 32,
            height: 24,
            format: PixelFormat::Bgr8,
        };
        let writer = FrameWriter::open(&bus, geometry).unwrap();
        let frames = bus.frame_subscriber(1).unwrap();
        let image =
            Mat::new_rows_cols_with_default(24, 32, CV_8UC3, Scalar::new(1.0, 2.0, 3.0, 0.0))
                .unwrap();
        writer.send(&image, 1_234, 7).unwrap();

        let mut reader = FrameReader::new("inference");
        let mut rec = Recorder::new("test", None);
        let frame = reader
            .take_latest(&frames, &mut rec)
            .expect("the frame just sent");
        assert_eq!(frame.header().stamp.t_origin_ns, 1_234);
        assert_eq!(frame.header().source_index, 7);
        let same = reader.process(&mut rec, frame, |m| {
            m.data_bytes().unwrap() == image.data_bytes().unwrap()
        });
        assert!(same, "pixels read back differ from those written");
        assert!(reader.take_latest(&frames, &mut rec).is_none());
    }
}

//! cinepilot-detector: boxes on the latest frame, published as `detections` with the frame's
//! sequence number and capture time.

use detector::{Detector, DetectorError, DetectorParams};
use frame_codec::FrameReader;
use harness::{
    Control, Counter, Cycle, Event, Exit, FrameSubscriber, Port, Publisher, Schedule, Setup, Stage,
    StartError, Throttle,
};
use rt_config::ParamError;
use shared_types::Detections;

fn main() {
    harness::run::<DetectorStage>("detector");
}

struct DetectorStage {
    detector: Detector,
    /// Latest frame only (the configured queue): a detector slower than the camera skips
    /// frames, never queues them.
    frames: Port<FrameSubscriber>,
    publisher: Publisher<Detections>,
    reader: FrameReader,
    failures: Counter,
    failures_log: Throttle,
    silent: bool,
}

impl Stage for DetectorStage {
    type Params = DetectorParams;
    const SCHEDULE: Schedule = Schedule::OnData;

    fn new(params: DetectorParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let detector = match Detector::new(&params) {
            Ok(d) => d,
            Err(e @ DetectorError::ModelMissing { .. }) => {
                let key = match &e {
                    DetectorError::ModelMissing { path }
                        if params
                            .config_path()
                            .is_some_and(|c| c.display().to_string() == *path) =>
                    {
                        "model.config"
                    }
                    _ => "model.weights",
                };
                return Err(ParamError::new(key, e.to_string()).into());
            }
            Err(e) => return Err(StartError::startup(e)),
        };
        tracing::info!(
            backend = detector.backend_name(),
            threads = params.threads,
            "detector ready"
        );
        Ok(Self {
            detector,
            frames: ctx.subscribe_frames()?,
            publisher: ctx.publish()?,
            reader: FrameReader::new("inference"),
            failures: ctx.counter("failures"),
            failures_log: Throttle::default(),
            silent: false,
        })
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if self.frames.missed(event) {
            if !self.silent {
                self.silent = true;
                tracing::warn!("no frames within the deadline");
            }
            return Control::Continue;
        }
        if !self.frames.has_data(event) {
            return Control::Continue;
        }
        let rec = &mut *cycle.recorder;
        let Some(frame) = self.reader.take_latest(&self.frames, rec) else {
            return Control::Continue;
        };
        if self.silent {
            self.silent = false;
            tracing::info!("frames again");
        }
        let header = *frame.header();
        let detector = &mut self.detector;
        let found = match self
            .reader
            .process(rec, frame, |image| detector.detect(image))
        {
            Ok(f) => f,
            Err(e) => {
                self.failures.incr();
                if let Some(since_last) = self.failures_log.hit() {
                    let failures = self.failures.get();
                    tracing::warn!(failures, since_last, "detection failed: {e}");
                }
                return Control::Continue;
            }
        };
        let sent = self.publisher.send_with(header.stamp.t_origin_ns, |m| {
            m.frame_seq = header.stamp.seq;
            m.n = found.len() as u32;
            for (slot, f) in m.items.iter_mut().zip(&found) {
                *slot = f.to_detection();
            }
        });
        if let Err(e) = sent {
            tracing::warn!("cannot publish detections: {e}");
        }
        Control::Continue
    }

    fn stop(&mut self, exit: Exit) {
        tracing::info!(?exit, "detector stopped");
    }
}

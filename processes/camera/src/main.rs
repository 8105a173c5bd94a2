//! cinepilot-camera: publishes `frames` from the configured source at the configured size.
//! With the sim view it also reads `sim_truth` and renders the latest truth each frame.
//! Counters: `dropped_frames` and `late_frames` (the source's), `not_published`.

use camera::{open_source, CameraParams, FrameSource};
use frame_codec::{FrameError, FrameGeometry, FrameWriter};
use harness::{
    Control, Counter, Cycle, Event, Exit, Schedule, Setup, Stage, StartError, Subscriber, Throttle,
};
use shared_types::{monotonic_ns, PixelFormat, SimTruth};
use std::time::Duration;

fn main() {
    harness::run::<Camera>("camera");
}

struct Camera {
    source: Box<dyn FrameSource>,
    /// The sim view's truth, taken once per frame (it does not wake the loop).
    truth: Option<Subscriber<SimTruth>>,
    writer: FrameWriter,
    /// Frames captured or written that could not be published.
    not_published: Counter,
    not_published_log: Throttle,
    dropped: Counter,
    late: Counter,
    truth_seen: bool,
    waiting_logged: bool,
}

impl Stage for Camera {
    type Params = CameraParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(33));

    fn new(params: CameraParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let config = ctx.config();
        let frames = &config.frames;
        let geometry = FrameGeometry {
            width: frames.width,
            height: frames.height,
            format: PixelFormat::parse(&frames.pixel_format).expect("validated at load"),
        };
        let source = open_source(
            &params.source,
            geometry.width,
            geometry.height,
            &config.source,
        )
        .map_err(StartError::startup)?;
        let truth = match source.wants_truth() {
            true => Some(ctx.subscribe_polled()?),
            false => None,
        };
        let writer = FrameWriter::open(ctx.bus_for_output("frames")?, geometry)
            .map_err(StartError::from)?
            .with_fit(params.fit);
        Ok(Self {
            source,
            truth,
            writer,
            not_published: ctx.counter("not_published"),
            not_published_log: Throttle::default(),
            dropped: ctx.counter("dropped_frames"),
            late: ctx.counter("late_frames"),
            truth_seen: false,
            waiting_logged: false,
        })
    }

    fn process(&mut self, event: Event, _: &mut Cycle<'_>) -> Control {
        if event != Event::Tick {
            return Control::Continue;
        }
        if let Some(sub) = &self.truth {
            match sub.take_latest() {
                Some(t) => {
                    self.source.set_truth(&t);
                    self.truth_seen = true;
                }
                None if !self.truth_seen && !self.waiting_logged => {
                    tracing::info!("no sim_truth yet: rendering nothing until it arrives");
                    self.waiting_logged = true;
                }
                None => {}
            }
        }
        let now = monotonic_ns();
        if !self.source.due(now) {
            return Control::Continue;
        }
        let result = publish_one(self.source.as_mut(), &self.writer, now);
        self.dropped.set(self.source.dropped());
        self.late.set(self.source.late());
        match result {
            Ok(()) => Control::Continue,
            Err(e) => {
                self.not_published.incr();
                if let Some(since_last) = self.not_published_log.hit() {
                    tracing::warn!(
                        errors = self.not_published.get(),
                        since_last,
                        "frame not published: {e}"
                    );
                }
                if matches!(e, PublishError::Source(camera::SourceError::End { .. })) {
                    tracing::info!("end of the stream; stopping");
                    return Control::Stop;
                }
                Control::Continue
            }
        }
    }

    fn stop(&mut self, exit: Exit) {
        tracing::info!(?exit, "camera stopped");
    }
}

#[derive(Debug)]
enum PublishError {
    Source(camera::SourceError),
    Write(FrameError),
}

impl std::fmt::Display for PublishError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Source(e) => write!(f, "{e}"),
            Self::Write(e) => write!(f, "{e}"),
        }
    }
}

/// Captures one frame and writes it straight into a loaned slice of shared memory.
fn publish_one(
    source: &mut dyn FrameSource,
    writer: &FrameWriter,
    now: u64,
) -> Result<(), PublishError> {
    let captured = source.capture(now).map_err(PublishError::Source)?;
    writer
        .send(captured.image, captured.t_capture_ns, captured.source_index)
        .map_err(PublishError::Write)?;
    Ok(())
}

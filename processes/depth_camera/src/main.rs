//! cinepilot-depth_camera: publishes `depth_frames` from the configured depth source. Each image
//! is copied once, from the driver's (or decoder's) buffer into a loaned slice of shared memory,
//! behind a header with the sensor's intrinsics, depth unit and mount. An image of the wrong
//! size or type is dropped and counted (`bad_frames`), never published.

use depth_camera::{open_source, DepthCameraParams, DepthSource, SourceError};
use harness::{
    Control, Counter, Cycle, Event, Exit, Schedule, Setup, SlicePublisher, Stage, StartError,
    Throttle,
};
use shared_types::{monotonic_ns, DepthFrameHeader};
use std::time::Duration;

fn main() {
    harness::run::<DepthCamera>("depth_camera");
}

struct DepthCamera {
    params: DepthCameraParams,
    source: Box<dyn DepthSource>,
    publisher: SlicePublisher<DepthFrameHeader>,
    published: Counter,
    bad_frames: Counter,
    bad_frames_log: Throttle,
}

impl Stage for DepthCamera {
    type Params = DepthCameraParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(10));

    fn new(params: DepthCameraParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let source = open_source(
            &params.source,
            params.width,
            params.height,
            ctx.config().dir(),
        )
        .map_err(StartError::startup)?;
        let publisher = ctx.publish_slices::<DepthFrameHeader>(params.frame_bytes())?;
        tracing::info!(
            source = source.name(),
            width = params.width,
            height = params.height,
            depth_unit_m = params.depth_unit_m,
            "depth camera open"
        );
        Ok(Self {
            params,
            source,
            publisher,
            published: ctx.counter("published"),
            bad_frames: ctx.counter("bad_frames"),
            bad_frames_log: Throttle::default(),
        })
    }

    fn process(&mut self, event: Event, _: &mut Cycle<'_>) -> Control {
        if event != Event::Tick || !self.source.due(monotonic_ns()) {
            return Control::Continue;
        }
        match self.publish_one() {
            Ok(()) => self.published.incr(),
            Err(Failure::End) => {
                tracing::info!(
                    published = self.published.get(),
                    "end of the depth stream; stopping"
                );
                return Control::Stop;
            }
            Err(Failure::Bad(e)) => {
                self.bad_frames.incr();
                if let Some(since_last) = self.bad_frames_log.hit() {
                    tracing::warn!(
                        bad_frames = self.bad_frames.get(),
                        since_last,
                        "depth frame dropped: {e}"
                    );
                }
            }
        }
        Control::Continue
    }

    fn stop(&mut self, exit: Exit) {
        tracing::info!(
            ?exit,
            published = self.published.get(),
            bad_frames = self.bad_frames.get(),
            "depth camera stopped"
        );
    }
}

enum Failure {
    End,
    Bad(String),
}

impl DepthCamera {
    fn publish_one(&mut self) -> Result<(), Failure> {
        let name = self.source.name().to_string();
        let image = match self.source.capture() {
            Ok(i) => i,
            Err(SourceError::End { .. }) => return Err(Failure::End),
            Err(e) => return Err(Failure::Bad(e.to_string())),
        };
        let (w, h) = (self.params.width, self.params.height);
        let mut loan = self
            .publisher
            .loan(self.params.frame_bytes())
            .map_err(|e| Failure::Bad(e.to_string()))?;
        image
            .write_packed(w, h, loan.pixels_mut())
            .map_err(|e| Failure::Bad(format!("{name}: {e}")))?;
        let header = self.params.header(image.t_capture_ns, image.source_index);
        loan.send(header).map_err(|e| Failure::Bad(e.to_string()))?;
        Ok(())
    }
}

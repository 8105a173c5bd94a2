//! cinepilot-camera: publishes `frames` from the configured source at the configured size.
//! With the sim view it also subscribes to `sim_truth` and renders the latest truth each frame.

use camera::{open_source, CameraParams, FrameSource};
use frame_codec::{FrameError, FrameGeometry, FrameWriter};
use harness::process::{ProcessContext, EXIT_STARTUP};
use harness::{Control, Wake};
use shared_types::{monotonic_ns, PixelFormat, SimTruth};

fn main() {
    let ctx = ProcessContext::init("camera");
    let frames = &ctx.config.frames;
    let geometry = FrameGeometry {
        width: frames.width,
        height: frames.height,
        format: PixelFormat::parse(&frames.pixel_format).expect("validated at load"),
    };
    let params: CameraParams = ctx.params(&ctx.config.camera.params);
    if let Err((key, why)) = params.validate() {
        ctx.bad_param(&key, why);
    }
    let mut source = open_source(
        &params.source,
        geometry.width,
        geometry.height,
        &ctx.config.source,
    )
    .unwrap_or_else(|e| {
        tracing::error!("{e}");
        std::process::exit(EXIT_STARTUP);
    });
    let truth = source.wants_truth().then(|| {
        ctx.bus
            .subscriber::<SimTruth>(1)
            .unwrap_or_else(|e| harness::process::fail(e))
    });
    let writer = FrameWriter::open(&ctx.bus, geometry).unwrap_or_else(|e| {
        tracing::error!("{e}");
        std::process::exit(EXIT_STARTUP);
    });
    ctx.apply_rt();

    let mut lp = ctx.new_loop();
    let interval = ctx
        .interval()
        .unwrap_or(std::time::Duration::from_millis(33));
    let mut errors = 0u64;
    let (mut last_dropped, mut last_late) = (0, 0);
    let (mut truth_seen, mut waiting_logged) = (false, false);
    let exit = lp.run(&[], Some(interval), |wake, rec| {
        if wake != Wake::Tick {
            return Control::Continue;
        }
        if let Some(sub) = &truth {
            match sub.take_latest() {
                Some(t) => {
                    source.set_truth(&t);
                    truth_seen = true;
                }
                None if !truth_seen && !waiting_logged => {
                    tracing::info!("no sim_truth yet: rendering nothing until it arrives");
                    waiting_logged = true;
                }
                None => {}
            }
        }
        let now = monotonic_ns();
        if !source.due(now) {
            return Control::Continue;
        }
        let result = publish_one(source.as_mut(), &writer, now);
        let dropped = source.dropped();
        if dropped > last_dropped {
            rec.series("dropped_frames").misses = dropped;
            last_dropped = dropped;
        }
        let late = source.late();
        if late > last_late {
            rec.series("late_frames").misses = late;
            last_late = late;
        }
        match result {
            Ok(()) => Control::Continue,
            Err(e) => {
                errors += 1;
                if errors.is_power_of_two() {
                    tracing::warn!(errors, "frame not published: {e}");
                }
                if matches!(e, PublishError::Source(camera::SourceError::End { .. })) {
                    tracing::info!("end of the stream; stopping");
                    return Control::Stop;
                }
                Control::Continue
            }
        }
    });
    match exit {
        Ok(exit) => tracing::info!(?exit, "camera stopped"),
        Err(e) => {
            tracing::error!("{e}");
            std::process::exit(EXIT_STARTUP);
        }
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

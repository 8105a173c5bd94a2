//! cinepilot-camera: publishes `frames` from the configured source at the configured size.

use camera::{write_into, FileSource, FrameGeometry, FrameSource};
use harness::process::{ProcessContext, EXIT_STARTUP};
use harness::{Control, Wake};
use rt_config::CameraSource;
use shared_types::{monotonic_ns, FrameHeader, PixelFormat, Stamp};

fn main() {
    let ctx = ProcessContext::init("camera");
    let frames = &ctx.config.frames;
    let geometry = FrameGeometry {
        width: frames.width,
        height: frames.height,
        format: PixelFormat::parse(&frames.pixel_format).expect("validated at load"),
    };
    let mut source: Box<dyn FrameSource> = match &ctx.config.camera.params.source {
        CameraSource::File { path, looping, fps } => match FileSource::open(path, *fps, *looping) {
            Ok(s) => {
                tracing::info!(file = %path.display(), fps = s.fps(), frames = s.frames_in_file(), "file source open");
                Box::new(s)
            }
            Err(e) => {
                tracing::error!("{e}");
                std::process::exit(EXIT_STARTUP);
            }
        },
    };
    let publisher = ctx
        .bus
        .frame_publisher(geometry.bytes())
        .unwrap_or_else(|e| {
            tracing::error!("{e}");
            std::process::exit(EXIT_STARTUP);
        });
    ctx.apply_rt();

    let mut lp = ctx.new_loop();
    let interval = ctx
        .interval()
        .unwrap_or(std::time::Duration::from_millis(33));
    let mut errors = 0u64;
    let mut last_dropped = 0;
    let exit = lp.run(&[], Some(interval), |wake, rec| {
        if wake != Wake::Tick {
            return Control::Continue;
        }
        let now = monotonic_ns();
        if !source.due(now) {
            return Control::Continue;
        }
        let result = publish_one(source.as_mut(), &publisher, geometry, now);
        let dropped = source.dropped();
        if dropped > last_dropped {
            rec.series("dropped_frames").misses = dropped;
            last_dropped = dropped;
        }
        match result {
            Ok(()) => Control::Continue,
            Err(e) => {
                errors += 1;
                if errors.is_power_of_two() {
                    tracing::warn!(errors, "frame not published: {e}");
                }
                if matches!(e, PublishError::Source(camera::SourceError::End { .. })) {
                    tracing::info!("end of the video file; stopping");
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
    Write(String),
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
    publisher: &harness::FramePublisher,
    geometry: FrameGeometry,
    now: u64,
) -> Result<(), PublishError> {
    let captured = source.capture(now).map_err(PublishError::Source)?;
    let mut loan = publisher
        .loan(geometry.bytes())
        .map_err(|e| PublishError::Write(e.to_string()))?;
    write_into(captured.image, geometry, loan.pixels_mut())
        .map_err(|e| PublishError::Write(e.to_string()))?;
    let header = FrameHeader {
        stamp: Stamp {
            t_origin_ns: captured.t_capture_ns,
            ..Stamp::default()
        },
        width: geometry.width,
        height: geometry.height,
        stride: geometry.stride() as u32,
        pixel_format: geometry.format as u32,
        source_index: captured.source_index,
    };
    loan.send(header)
        .map_err(|e| PublishError::Write(e.to_string()))?;
    Ok(())
}

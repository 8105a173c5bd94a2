//! cinepilot-detector: boxes on the latest frame, published as `detections` with the frame's
//! sequence number and capture time.

use cinepilot_detector::{with_frame_mat, Detector, DetectorError, DetectorParams};
use harness::process::{fail, ProcessContext};
use harness::{Control, LoopInput, Wake};
use shared_types::{monotonic_ns, Detections};

fn main() {
    let ctx = ProcessContext::init("detector");
    let params: DetectorParams = ctx.params(&ctx.config.detector.params);
    if let Err(e) = params.validate() {
        ctx.bad_param(&e.key, e.why);
    }
    let mut detector = match Detector::new(&params) {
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
            ctx.bad_param(key, e)
        }
        Err(e) => fail(e),
    };
    tracing::info!(
        backend = detector.backend_name(),
        threads = params.threads,
        "detector ready"
    );
    // Latest frame only: a detector slower than the camera skips frames, never queues them.
    let frames = ctx.bus.frame_subscriber(1).unwrap_or_else(|e| fail(e));
    let publisher = ctx
        .bus
        .publisher::<Detections>()
        .unwrap_or_else(|e| fail(e));
    ctx.apply_rt();

    let inputs = [LoopInput {
        source: &frames,
        deadline: ctx.input_deadline("frames"),
    }];
    let (mut bad_frames, mut failures) = (0u64, 0u64);
    let mut silent = false;
    let mut lp = ctx.new_loop();
    let exit = lp.run(&inputs, None, |wake, rec| {
        match wake {
            Wake::Data(_) => {
                let Some(sample) = frames.take_latest() else {
                    return Control::Continue;
                };
                if silent {
                    silent = false;
                    tracing::info!("frames again");
                }
                let header = *sample.header();
                let t0 = monotonic_ns();
                let found = match with_frame_mat(&header, sample.pixels(), |image| {
                    detector.detect(image)
                }) {
                    Ok(found) => {
                        rec.series("inference").record_ns(monotonic_ns() - t0);
                        found
                    }
                    Err(e) => {
                        bad_frames += 1;
                        rec.series("inference").invalid = bad_frames;
                        if bad_frames.is_power_of_two() {
                            tracing::warn!(dropped = bad_frames, "dropped a frame: {e}");
                        }
                        return Control::Continue;
                    }
                };
                drop(sample);
                let found = match found {
                    Ok(f) => f,
                    Err(e) => {
                        failures += 1;
                        if failures.is_power_of_two() {
                            tracing::warn!(failures, "detection failed: {e}");
                        }
                        return Control::Continue;
                    }
                };
                let sent = publisher.send_with(header.stamp.t_origin_ns, |m| {
                    m.frame_seq = header.stamp.seq;
                    m.n = found.len() as u32;
                    for (slot, f) in m.items.iter_mut().zip(&found) {
                        *slot = f.to_detection();
                    }
                });
                if let Err(e) = sent {
                    tracing::warn!("cannot publish detections: {e}");
                }
            }
            Wake::Missed(_) => {
                if !silent {
                    silent = true;
                    tracing::warn!("no frames within the deadline");
                }
            }
            Wake::Tick => {}
        }
        Control::Continue
    });
    match exit {
        Ok(exit) => tracing::info!(?exit, "detector stopped"),
        Err(e) => fail(e),
    }
}

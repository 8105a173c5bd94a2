//! cinepilot-detector: boxes on the latest frame, published as `detections` with the frame's
//! sequence number and capture time.

use cinepilot_detector::{Detector, DetectorError, DetectorParams};
use frame_codec::FrameReader;
use harness::process::{fail, ProcessContext};
use harness::{Control, LoopInput, Wake};
use shared_types::Detections;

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
    let reader = FrameReader::new("inference");
    let mut failures = 0u64;
    let mut silent = false;
    let mut lp = ctx.new_loop();
    let exit = lp.run(&inputs, None, |wake, rec| {
        match wake {
            Wake::Data(_) => {
                let Some(frame) = reader.take_latest(&frames, rec) else {
                    return Control::Continue;
                };
                if silent {
                    silent = false;
                    tracing::info!("frames again");
                }
                let header = *frame.header();
                let found = reader.process(rec, frame, |image| detector.detect(image));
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

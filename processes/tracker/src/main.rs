//! cinepilot-tracker: KCF on every frame, re-initialised from `detections`, aimed by the
//! `shot`; publishes `track` and `gimbal_cmd` per frame, stamped with the frame's capture time.

use cinepilot_tracker::{gimbal_command, GimbalPd, Target, TargetTracker, TrackerParams};
use frame_codec::FrameReader;
use harness::process::{fail, ProcessContext};
use harness::{Control, LoopInput, Wake};
use shared_types::{ActorKind, Detection, Detections, GimbalCmd, Shot, Track};

const FRAMES: usize = 0;
const DETECTIONS: usize = 1;
const SHOT: usize = 2;

fn main() {
    let ctx = ProcessContext::init("tracker");
    let params: TrackerParams = ctx.params(&ctx.config.tracker.params);
    if let Err(e) = params.validate() {
        ctx.bad_param(&e.key, e.why);
    }
    let mut target = Target {
        kind: params.kind().expect("validated"),
        sp_x: params.sp_x,
        sp_y: params.sp_y,
    };
    let frames = ctx
        .bus
        .frame_subscriber(ctx.input_queue("frames"))
        .unwrap_or_else(|e| fail(e));
    let detections = ctx
        .bus
        .subscriber::<Detections>(ctx.input_queue("detections"))
        .unwrap_or_else(|e| fail(e));
    let shots = ctx.bus.subscriber::<Shot>(1).unwrap_or_else(|e| fail(e));
    let track_pub = ctx.bus.publisher::<Track>().unwrap_or_else(|e| fail(e));
    let gimbal_pub = ctx.bus.publisher::<GimbalCmd>().unwrap_or_else(|e| fail(e));
    let mut tracker = TargetTracker::new(params.clone());
    let mut pd = GimbalPd::new(params.pd.clone());
    ctx.apply_rt();

    let inputs = [
        LoopInput {
            source: &frames,
            deadline: ctx.input_deadline("frames"),
        },
        LoopInput {
            source: &detections,
            deadline: ctx.input_deadline("detections"),
        },
        LoopInput {
            source: &shots,
            deadline: None,
        },
    ];
    // The newest detections not yet given to the tracker.
    let mut pending: Option<Vec<Detection>> = None;
    let mut last_status = u8::MAX;
    let mut detector_silent = false;
    let reader = FrameReader::new("track");
    let mut failures = 0u64;
    let mut lp = ctx.new_loop();
    let exit = lp.run(&inputs, None, |wake, rec| {
        match wake {
            Wake::Data(FRAMES) => {
                let Some(frame) = reader.take_latest(&frames, rec) else {
                    return Control::Continue;
                };
                let header = *frame.header();
                let t_frame = header.stamp.t_origin_ns;
                let state = reader.process(rec, frame, |image| {
                    tracker.step(image, t_frame, pending.as_deref(), &target)
                });
                let state = match state {
                    Ok(s) => s,
                    Err(e) => {
                        failures += 1;
                        if failures.is_power_of_two() {
                            tracing::warn!(failures, "tracking failed: {e}");
                        }
                        return Control::Continue;
                    }
                };
                pending = None;
                if state.status != last_status {
                    tracing::info!(status = state.status, counters = ?tracker.counters(), "track status");
                    last_status = state.status;
                }
                let (yaw, pitch, hold) = gimbal_command(&mut pd, &state, t_frame);
                rec.series("pd_ignored").invalid = pd.ignored();
                let sent = track_pub
                    .send_with(t_frame, |m| {
                        m.frame_seq = header.stamp.seq;
                        m.bbox = state.bbox;
                        m.err_x = state.err_x as f32;
                        m.err_y = state.err_y as f32;
                        m.status = state.status;
                    })
                    .and_then(|()| {
                        gimbal_pub.send_with(t_frame, |m| {
                            m.yaw_rate_rad_s = yaw;
                            m.pitch_rate_rad_s = pitch;
                            m.hold = hold as u8;
                        })
                    });
                if let Err(e) = sent {
                    tracing::warn!("cannot publish track / gimbal command: {e}");
                }
            }
            Wake::Data(DETECTIONS) => {
                detections.take_each(|d| {
                    pending = Some(d.items[..d.n as usize].to_vec());
                });
                if detector_silent && pending.is_some() {
                    detector_silent = false;
                    tracing::info!("re-detections again");
                }
            }
            Wake::Data(SHOT) => {
                if let Some(shot) = shots.take_latest() {
                    let kind = ActorKind::from_u8(shot.actor_kind).unwrap_or(target.kind);
                    if kind != target.kind {
                        tracker.drop_track();
                        pd.reset();
                    }
                    target = Target {
                        kind,
                        sp_x: shot.sp_x,
                        sp_y: shot.sp_y,
                    };
                    tracing::info!(?kind, sp_x = shot.sp_x, sp_y = shot.sp_y, "new shot");
                }
            }
            Wake::Missed(FRAMES) => {
                tracing::debug!("no frames within the deadline");
            }
            Wake::Missed(_) => {
                if !detector_silent {
                    detector_silent = true;
                    tracing::warn!("no re-detections within the deadline; tracking on KCF alone");
                }
            }
            Wake::Data(_) | Wake::Tick => {}
        }
        Control::Continue
    });
    match exit {
        Ok(exit) => tracing::info!(?exit, "tracker stopped"),
        Err(e) => fail(e),
    }
}

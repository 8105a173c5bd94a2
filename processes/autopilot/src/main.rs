//! cinepilot-autopilot: the bridge between the bus and the flight controller. Every 10 ms it
//! hands the latest `trajectory` and `gimbal_cmd` to the MAVLink link, which streams setpoints
//! (a hold when the trajectory has run out), heartbeats, mode requests and gimbal commands, and
//! publishes `vehicle_state` and the actor's `actor_fix` from what the link received.

use autopilot::{AutopilotLink, AutopilotParams};
use harness::process::{fail, ProcessContext};
use harness::{Control, LoopInput, Wake};
use shared_types::{ActorFix, GimbalCmd, Trajectory, VehicleState};
use std::time::Duration;

fn main() {
    let ctx = ProcessContext::init("autopilot");
    let params: AutopilotParams = ctx.params(&ctx.config.autopilot.params);
    if let Err(e) = params.validate() {
        ctx.bad_param(e.key, e.reason);
    }
    let bus = &ctx.bus;
    let trajectories = bus.subscriber::<Trajectory>(1).unwrap_or_else(|e| fail(e));
    let gimbal = bus.subscriber::<GimbalCmd>(1).unwrap_or_else(|e| fail(e));
    let states = bus.publisher::<VehicleState>().unwrap_or_else(|e| fail(e));
    let fixes = bus.publisher::<ActorFix>().unwrap_or_else(|e| fail(e));
    let mut link = AutopilotLink::open(&params).unwrap_or_else(|e| fail(e));
    ctx.apply_rt();

    // The trajectory's own deadline: the link holds by itself when it runs out; this only
    // reports a silent planner to the stats.
    let inputs = [
        LoopInput {
            source: &trajectories,
            deadline: ctx.input_deadline("trajectory"),
        },
        LoopInput {
            source: &gimbal,
            deadline: ctx.input_deadline("gimbal_cmd"),
        },
    ];
    let interval = ctx.interval().unwrap_or(Duration::from_millis(10));
    let mut pending_trajectory = None;
    let mut pending_gimbal = None;
    let mut last_report = std::time::Instant::now();
    let mut lp = ctx.new_loop();
    let result = lp.run(&inputs, Some(interval), |wake, _| {
        match wake {
            Wake::Data(0) => pending_trajectory = trajectories.take_latest().or(pending_trajectory),
            Wake::Data(1) => pending_gimbal = gimbal.take_latest().or(pending_gimbal),
            Wake::Tick => {
                let now = shared_types::monotonic_ns();
                let out = link.tick(
                    now,
                    pending_trajectory.take().as_ref(),
                    pending_gimbal.take().as_ref(),
                );
                for s in out.vehicle_states {
                    if let Err(e) = states.send(s, s.stamp.t_origin_ns) {
                        tracing::warn!("cannot publish the vehicle state: {e}");
                    }
                }
                for f in out.actor_fixes {
                    if let Err(e) = fixes.send(f, f.stamp.t_origin_ns) {
                        tracing::warn!("cannot publish the actor fix: {e}");
                    }
                }
                if last_report.elapsed() > Duration::from_secs(10) {
                    last_report = std::time::Instant::now();
                    let c = link.counters();
                    tracing::info!(
                        setpoints = c.tx_setpoints,
                        holds = c.tx_hold_setpoints,
                        malformed = c.rx_malformed,
                        offboard_entered = c.offboard_entered,
                        offboard_lost = c.offboard_lost,
                        "link counters"
                    );
                }
            }
            _ => {}
        }
        Control::Continue
    });
    if let Err(e) = result {
        fail(e)
    }
}

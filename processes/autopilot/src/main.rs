//! cinepilot-autopilot: the bridge between the bus and the flight controller. Every 10 ms it
//! hands the latest `trajectory` and `gimbal_cmd` to the MAVLink link, which streams setpoints
//! (a hold when the trajectory has run out), heartbeats, mode requests and gimbal commands, and
//! publishes `vehicle_state` and the actor's `actor_fix` from what the link received.

use autopilot::{AutopilotLink, AutopilotParams};
use harness::{Control, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError};
use shared_types::{ActorFix, GimbalCmd, Trajectory, VehicleState};
use std::time::{Duration, Instant};

fn main() {
    harness::run::<AutopilotStage>("autopilot");
}

struct AutopilotStage {
    link: AutopilotLink,
    /// The trajectory's deadline only reports a silent planner to the stats: the link holds
    /// by itself when the trajectory runs out.
    trajectories: Input<Trajectory>,
    gimbal: Option<Input<GimbalCmd>>,
    states: Publisher<VehicleState>,
    fixes: Publisher<ActorFix>,
    /// The camera's attitude, when the configuration lists `gimbal_state` (vision
    /// localisation reads it).
    gimbal_states: Option<Publisher<shared_types::GimbalState>>,
    pending_trajectory: Option<Trajectory>,
    pending_gimbal: Option<GimbalCmd>,
    last_report: Instant,
}

impl Stage for AutopilotStage {
    type Params = AutopilotParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(10));

    fn new(params: AutopilotParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let trajectories = ctx.subscribe()?;
        let gimbal = ctx.subscribe_optional()?;
        let states = ctx.publish()?;
        let fixes = ctx.publish()?;
        Ok(Self {
            link: AutopilotLink::open(&params).map_err(|e| match e.is_config() {
                true => StartError::Config(e.to_string()),
                false => StartError::startup(e),
            })?,
            trajectories,
            gimbal,
            states,
            fixes,
            gimbal_states: ctx.publish_optional()?,
            pending_trajectory: None,
            pending_gimbal: None,
            last_report: Instant::now(),
        })
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if self.trajectories.has_data(event) {
            self.pending_trajectory = self.trajectories.take_latest().or(self.pending_trajectory);
        } else if let Some(g) = self.gimbal.as_ref().filter(|g| g.has_data(event)) {
            self.pending_gimbal = g.take_latest().or(self.pending_gimbal);
        } else if event == Event::Tick {
            self.tick(cycle.now_ns);
            cycle.recorder.status = self.link.session().waiting().unwrap_or_default();
        }
        Control::Continue
    }
}

impl AutopilotStage {
    fn tick(&mut self, now_ns: u64) {
        let out = self.link.tick(
            now_ns,
            self.pending_trajectory.take().as_ref(),
            self.pending_gimbal.take().as_ref(),
        );
        for s in out.vehicle_states {
            if let Err(e) = self.states.send(s, s.stamp.t_origin_ns) {
                tracing::warn!("cannot publish the vehicle state: {e}");
            }
        }
        for f in out.actor_fixes {
            if let Err(e) = self.fixes.send(f, f.stamp.t_origin_ns) {
                tracing::warn!("cannot publish the actor fix: {e}");
            }
        }
        if let Some(p) = &self.gimbal_states {
            for g in out.gimbal_states {
                if let Err(e) = p.send(g, g.stamp.t_origin_ns) {
                    tracing::warn!("cannot publish the gimbal state: {e}");
                }
            }
        }
        if self.last_report.elapsed() > Duration::from_secs(10) {
            self.last_report = Instant::now();
            let c = self.link.counters();
            let rx = c.rx;
            tracing::info!(
                setpoints = c.tx_setpoints,
                holds = c.tx_hold_setpoints,
                without_position = c.setpoints_without_position,
                feedforward_clamped = c.feedforward_clamped,
                malformed = c.rx_malformed,
                offboard_entered = c.offboard_entered,
                offboard_lost = c.offboard_lost,
                states = rx.vehicle_states,
                no_attitude = rx.no_attitude_yet,
                reordered = rx.reordered,
                ahead_of_stream = rx.ahead_of_stream,
                behind_stream = rx.behind_stream,
                clock_resyncs = rx.clock_resyncs,
                actor_fixes = rx.actor_fixes,
                actor_implausible = rx.actor_implausible,
                actor_reanchors = rx.actor_reanchors,
                foreign = rx.foreign + rx.foreign_global_position,
                "link counters"
            );
            let t = self.link.transport_counters();
            let g = t.gate;
            tracing::info!(
                datagrams = g.datagrams,
                accepted = g.accepted,
                garbage = g.garbage,
                foreign_system = g.foreign_system,
                foreign_address = g.foreign_address,
                before_lock = g.before_lock,
                unsigned = g.unsigned,
                mavlink1 = g.mavlink1,
                bad_signature = g.bad_signature,
                replayed = g.replayed,
                stale = g.stale,
                undecodable = g.undecodable,
                peer_changes = g.peer_changes,
                queue_full = t.rx_queue_full,
                no_peer = t.tx_no_peer,
                "link gate: refused by reason"
            );
        }
    }
}

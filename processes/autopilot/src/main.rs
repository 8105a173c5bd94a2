//! cinepilot-autopilot: the bridge between the bus and the flight controller. Every 10 ms it
//! hands the latest `trajectory` and `gimbal_cmd` to the MAVLink link, which streams setpoints
//! (a hold when the trajectory has run out), heartbeats, mode requests and gimbal commands, and
//! publishes `vehicle_state` and the actor's `actor_fix` from what the link received. The
//! link's protocol and gate counters are the stage's counters (on `stats`, in `cinepilot top`
//! and in the harness's `counters` line).

use autopilot::{AutopilotLink, AutopilotParams, LinkCounters, TransportCounters};
use harness::counters::{Field, Mirror};
use harness::{
    Control, Cycle, Event, Input, Publisher, Schedule, Setup, Stage, StartError, Throttle,
};
use shared_types::{ActorFix, GimbalCmd, Trajectory, VehicleState};
use std::time::Duration;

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
    counters: Mirror<(LinkCounters, TransportCounters)>,
    send_errors_log: Throttle,
}

/// The link's counters the stage publishes, by name: the protocol's, then the gate's
/// refusals by reason.
static LINK_COUNTERS: [Field<(LinkCounters, TransportCounters)>; 33] = [
    ("setpoints", |(c, _)| c.tx_setpoints),
    ("holds", |(c, _)| c.tx_hold_setpoints),
    ("without_position", |(c, _)| c.setpoints_without_position),
    ("feedforward_clamped", |(c, _)| c.feedforward_clamped),
    ("malformed", |(c, _)| c.rx_malformed),
    ("offboard_entered", |(c, _)| c.offboard_entered),
    ("offboard_lost", |(c, _)| c.offboard_lost),
    ("send_errors", |(c, _)| c.tx_errors),
    ("states", |(c, _)| c.rx.vehicle_states),
    ("no_attitude", |(c, _)| c.rx.no_attitude_yet),
    ("reordered", |(c, _)| c.rx.reordered),
    ("ahead_of_stream", |(c, _)| c.rx.ahead_of_stream),
    ("behind_stream", |(c, _)| c.rx.behind_stream),
    ("clock_resyncs", |(c, _)| c.rx.clock_resyncs),
    ("actor_fixes", |(c, _)| c.rx.actor_fixes),
    ("actor_implausible", |(c, _)| c.rx.actor_implausible),
    ("actor_reanchors", |(c, _)| c.rx.actor_reanchors),
    ("foreign", |(c, _)| {
        c.rx.foreign + c.rx.foreign_global_position
    }),
    ("gate.datagrams", |(_, t)| t.gate.datagrams),
    ("gate.accepted", |(_, t)| t.gate.accepted),
    ("gate.garbage", |(_, t)| t.gate.garbage),
    ("gate.foreign_system", |(_, t)| t.gate.foreign_system),
    ("gate.foreign_address", |(_, t)| t.gate.foreign_address),
    ("gate.before_lock", |(_, t)| t.gate.before_lock),
    ("gate.unsigned", |(_, t)| t.gate.unsigned),
    ("gate.mavlink1", |(_, t)| t.gate.mavlink1),
    ("gate.bad_signature", |(_, t)| t.gate.bad_signature),
    ("gate.replayed", |(_, t)| t.gate.replayed),
    ("gate.stale", |(_, t)| t.gate.stale),
    ("gate.undecodable", |(_, t)| t.gate.undecodable),
    ("gate.peer_changes", |(_, t)| t.gate.peer_changes),
    ("rx_queue_full", |(_, t)| t.rx_queue_full),
    ("tx_no_peer", |(_, t)| t.tx_no_peer),
];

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
            counters: ctx.mirror(&LINK_COUNTERS),
            send_errors_log: Throttle::default(),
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
        self.update_counters();
    }

    /// Mirrors the link's counters into the stage's, and logs failed sends, rate-limited.
    fn update_counters(&mut self) {
        let c = self.link.counters();
        self.counters.update(&(c, self.link.transport_counters()));
        if let Some(since_last) = self.send_errors_log.reached(c.tx_errors) {
            tracing::warn!(
                reason = ?self.link.last_send_error(),
                errors = c.tx_errors,
                since_last,
                "MAVLink send failed"
            );
        }
    }
}

//! The protocol of the link, free of I/O: [`Session`] takes received messages and ticks on an
//! explicit clock and returns the messages to send; [`crate::link::AutopilotLink`] runs it over
//! a real MAVLink connection.
//!
//! Per [`Session::tick`]: HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER), a setpoint at the
//! configured rate (the trajectory sampled now, or a hold), the mode request when due, the
//! take-off sequence if configured, and the gimbal's claim and rates; and every reason it is
//! waiting instead, logged once ([`Session::waiting`] has the current ones). Received messages
//! become bus messages through [`Session::receive`].

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    PositionTargetTypemask, COMMAND_LONG_DATA, GIMBAL_MANAGER_SET_PITCHYAW_DATA, HEARTBEAT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MavHeader;
use mavlink_conventions::fields::time_boot_ms;
use mavlink_conventions::frames::{enu_to_ned, yaw_enu_to_ned};
use mavlink_conventions::masks;
use shared_types::{ActorFix, GimbalCmd, Message, Trajectory, VehicleState};
use tracing::{info, warn};

use crate::gimbal::{pitchyaw_flags, GimbalControl};
use crate::offboard::{
    offboard_mode_params, ModeEvent, ModePhase, OffboardControl, TakeoffSequence, TakeoffStep,
};
use crate::params::{AutopilotKind, AutopilotParams};
use crate::setpoint::{FeedForwardLimits, SetpointEnu, SetpointSource};
use crate::telemetry::{Parsed, RxCounters, Telemetry};
use crate::waits::{Wait, Waits};

const HEARTBEAT_PERIOD_NS: u64 = 1_000_000_000;

/// Everything the link counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub rx: RxCounters,
    /// Frames that passed the CRC but did not decode (unknown id, bad enum value).
    pub rx_malformed: u64,
    pub rx_io_errors: u64,
    pub tx_heartbeats: u64,
    pub tx_setpoints: u64,
    /// Of `tx_setpoints`, how many were holds.
    pub tx_hold_setpoints: u64,
    /// Setpoint slots skipped because no vehicle position is known yet (nothing to hold).
    pub setpoints_without_position: u64,
    pub tx_mode_requests: u64,
    pub tx_takeoff_commands: u64,
    pub tx_gimbal_configure: u64,
    pub tx_gimbal_rates: u64,
    pub tx_errors: u64,
    pub trajectories_accepted: u64,
    pub trajectories_invalid: u64,
    pub gimbal_cmds_invalid: u64,
    pub mode_requests_failed: u64,
    pub offboard_entered: u64,
    pub offboard_lost: u64,
    pub vehicle_heartbeat_timeouts: u64,
    /// Setpoints whose velocity or acceleration feed-forward from the trajectory was beyond the
    /// configured limits and was clamped: a defect of the planner (warned about once).
    pub feedforward_clamped: u64,
}

/// Bus messages produced by one tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkOutput {
    pub vehicle_states: Vec<VehicleState>,
    pub actor_fixes: Vec<ActorFix>,
    pub gimbal_states: Vec<shared_types::GimbalState>,
}

/// The protocol, free of I/O: feed it received messages and ticks, send what it returns.
pub struct Session {
    params: AutopilotParams,
    boot_ns: u64,
    telemetry: Telemetry,
    setpoints: SetpointSource,
    offboard: OffboardControl,
    takeoff: Option<TakeoffSequence>,
    gimbal: Option<GimbalControl>,
    next_heartbeat_ns: u64,
    next_setpoint_ns: u64,
    last_fc_heartbeat_ns: Option<u64>,
    /// [ns] the last vehicle state from the flight controller's telemetry.
    last_fc_state_ns: Option<u64>,
    last_setpoint: Option<SetpointEnu>,
    waits: Waits,
    counters: LinkCounters,
}

impl Session {
    /// A session starting at `now_ns` (the origin of our `time_boot_ms`).
    pub fn new(params: &AutopilotParams, now_ns: u64) -> Self {
        Self {
            params: params.clone(),
            boot_ns: now_ns,
            telemetry: Telemetry::new(params),
            setpoints: SetpointSource::new(
                params.max_trajectory_age_s,
                FeedForwardLimits {
                    max_speed_m_s: params.max_speed_m_s,
                    max_acceleration_m_s2: params.max_acceleration_m_s2,
                },
            ),
            offboard: OffboardControl::new(
                params.autopilot,
                params.offboard_request_delay_s,
                params.mode_retry_s,
                params.reengage_offboard,
            ),
            takeoff: params
                .arm_and_takeoff
                .then(|| TakeoffSequence::new(params.autopilot, params.takeoff_altitude_m)),
            gimbal: params
                .gimbal_manager
                .then(|| GimbalControl::new(params.max_gimbal_cmd_age_s)),
            next_heartbeat_ns: now_ns,
            next_setpoint_ns: now_ns,
            last_fc_heartbeat_ns: None,
            last_fc_state_ns: None,
            last_setpoint: None,
            waits: Waits::new(),
            counters: LinkCounters::default(),
        }
    }

    /// [ns] the origin of our `time_boot_ms`.
    pub fn boot_ns(&self) -> u64 {
        self.boot_ns
    }

    pub fn counters(&self) -> LinkCounters {
        LinkCounters {
            rx: self.telemetry.counters,
            feedforward_clamped: self.setpoints.clamped(),
            ..self.counters
        }
    }

    pub fn offboard(&self) -> &OffboardControl {
        &self.offboard
    }

    /// The last setpoint sent, in ENU.
    pub fn last_setpoint(&self) -> Option<&SetpointEnu> {
        self.last_setpoint.as_ref()
    }

    /// What the link waits for (each reason as logged, `; `-separated), as of the last tick;
    /// `None` when it waits for nothing. Short enough for the `stats` topic.
    pub fn waiting(&self) -> Option<String> {
        self.waits.summary()
    }

    /// The header of everything we send.
    pub fn header(&self) -> MavHeader {
        MavHeader {
            system_id: self.params.system_id as u32,
            component_id: self.params.component_id,
            sequence: 0,
        }
    }

    /// A frame that passed its CRC but did not decode.
    pub fn malformed(&mut self) {
        self.counters.rx_malformed += 1;
    }

    /// The connection failed to read.
    pub fn io_error(&mut self) {
        self.counters.rx_io_errors += 1;
    }

    /// The connection failed to send; returns how many sends have failed so far.
    pub fn send_failed(&mut self) -> u64 {
        self.counters.tx_errors += 1;
        self.counters.tx_errors
    }

    /// One message received at `now_ns`; bus messages it produced are appended to `out`.
    pub fn receive(
        &mut self,
        now_ns: u64,
        header: &MavHeader,
        msg: &MavMessage,
        out: &mut LinkOutput,
    ) {
        match self.telemetry.handle(now_ns, header, msg) {
            Parsed::Vehicle(s) => {
                self.last_fc_state_ns = Some(now_ns);
                out.vehicle_states.push(s)
            }
            Parsed::Actor(f) => out.actor_fixes.push(f),
            Parsed::Gimbal(g) => out.gimbal_states.push(g),
            Parsed::Heartbeat { custom_mode, .. } => {
                self.last_fc_heartbeat_ns = Some(now_ns);
                match self.offboard.heartbeat(now_ns, custom_mode) {
                    Some(ModeEvent::Entered) => {
                        self.counters.offboard_entered += 1;
                        info!(custom_mode, "flight controller in offboard");
                    }
                    Some(ModeEvent::Lost) => {
                        self.counters.offboard_lost += 1;
                        warn!(custom_mode, "flight controller left offboard");
                    }
                    _ => {}
                }
            }
            Parsed::Ack { command, result } => self.ack(now_ns, command, result),
            Parsed::Nothing => {}
        }
    }

    fn ack(&mut self, now_ns: u64, command: MavCmd, result: MavResult) {
        match command {
            MavCmd::MAV_CMD_DO_SET_MODE => {
                if let Some(ModeEvent::RequestFailed { result }) = self.offboard.ack(now_ns, result)
                {
                    self.counters.mode_requests_failed += 1;
                    warn!(
                        ?result,
                        "offboard mode request refused; retrying after backoff"
                    );
                }
            }
            MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE => {
                if let Some(g) = &mut self.gimbal {
                    g.configure_ack(result);
                    if result != MavResult::MAV_RESULT_ACCEPTED {
                        warn!(?result, "gimbal manager refused primary control");
                    }
                }
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM | MavCmd::MAV_CMD_NAV_TAKEOFF => {
                info!(?command, ?result, "take-off sequence");
            }
            _ => {}
        }
    }

    /// Offers the latest trajectory from the bus (invalid ones are counted and dropped).
    pub fn set_trajectory(&mut self, traj: &Trajectory) {
        match self.setpoints.offer(traj) {
            Ok(true) => self.counters.trajectories_accepted += 1,
            Ok(false) => {}
            Err(e) => {
                self.counters.trajectories_invalid += 1;
                warn!(%e, "trajectory dropped");
            }
        }
    }

    /// Offers the latest gimbal command from the bus.
    pub fn set_gimbal_cmd(&mut self, cmd: &GimbalCmd) {
        if cmd.validate().is_err() {
            self.counters.gimbal_cmds_invalid += 1;
            return;
        }
        if let Some(g) = &mut self.gimbal {
            g.command(cmd);
        }
    }

    /// Everything due at `now_ns`, as messages to send.
    pub fn tick(&mut self, now_ns: u64) -> Vec<MavMessage> {
        let mut out = Vec::new();
        self.check_vehicle_heartbeat(now_ns);
        self.update_waits(now_ns);
        if now_ns >= self.next_heartbeat_ns {
            self.next_heartbeat_ns = now_ns + HEARTBEAT_PERIOD_NS;
            self.counters.tx_heartbeats += 1;
            out.push(heartbeat());
        }
        // Stream only to a flight controller that has been heard: setpoints sent before it is
        // reachable would count toward the offboard delay without ever arriving (PX4 needs more
        // than 1 s of setpoints it actually received). Its HEARTBEAT comes once a second, so
        // a link that has just started also takes its telemetry as proof (the gate admitted
        // it): a restarted link streams again within milliseconds, before the vehicle's
        // offboard-loss failsafe (PX4's COM_OF_LOSS_T, 1 s) gives up on it. After a lost
        // link, only a HEARTBEAT brings the stream back.
        let timeout_ns = (self.params.heartbeat_timeout_s * 1e9) as u64;
        let starting = self.counters.vehicle_heartbeat_timeouts == 0
            && self
                .last_fc_state_ns
                .is_some_and(|t| now_ns.saturating_sub(t) <= timeout_ns);
        let heard = self.last_fc_heartbeat_ns.is_some() || starting;
        if !heard || now_ns < self.next_setpoint_ns {
            return out;
        }
        let period = self.params.setpoint_period_ns();
        self.next_setpoint_ns += period;
        if self.next_setpoint_ns <= now_ns {
            // Fell behind (a stalled loop): resume the cadence from now instead of bursting.
            self.next_setpoint_ns = now_ns + period;
        }
        let clamped_before = self.setpoints.clamped();
        match self.setpoints.sample(now_ns, self.telemetry.pose()) {
            Some(sp) => {
                if clamped_before == 0 && self.setpoints.clamped() > 0 {
                    warn!(
                        vel_enu_m_s = ?sp.vel_enu_m_s,
                        acc_enu_m_s2 = ?sp.acc_enu_m_s2,
                        "trajectory feed-forward beyond the vehicle limits: clamped (planner \
                         defect, counted in feedforward_clamped)"
                    );
                }
                out.push(self.setpoint_message(now_ns, &sp));
                self.counters.tx_setpoints += 1;
                self.counters.tx_hold_setpoints += sp.is_hold() as u64;
                self.offboard.setpoint_sent(now_ns);
                self.last_setpoint = Some(sp);
            }
            None => self.counters.setpoints_without_position += 1,
        }
        self.takeoff_step(now_ns, &mut out);
        self.mode_step(now_ns, &mut out);
        self.gimbal_step(now_ns, &mut out);
        out
    }

    /// States every reason the link may be waiting for; [`Waits`] logs the changes.
    fn update_waits(&mut self, now_ns: u64) {
        let ready = self.mode_ready();
        let (p, t, w) = (&self.params, &self.telemetry, &mut self.waits);
        let rx = t.counters;
        let heard = self.last_fc_heartbeat_ns.is_some();
        w.update(now_ns, Wait::FcHeartbeat, !heard, || {
            let when = if rx.heartbeats == 0 {
                "yet"
            } else {
                "since the link was lost"
            };
            format!(
                "no HEARTBEAT from the flight controller (system {} component {}) {when}: \
                 no setpoints ({} messages handled, {} from other systems or components)",
                p.target_system, p.target_component, rx.messages, rx.foreign
            )
        });
        let has_position = t.pose().is_some();
        w.update(
            now_ns,
            Wait::VehiclePosition,
            heard && !has_position,
            || {
                format!(
                    "no setpoints: no vehicle position yet ({} heartbeats received, no \
                 LOCAL_POSITION_NED or ODOMETRY accepted; {} ahead of the stream, {} invalid)",
                    rx.heartbeats, rx.ahead_of_stream, rx.invalid
                )
            },
        );
        w.update(
            now_ns,
            Wait::Attitude,
            has_position && !t.attitude_known(),
            || {
                format!(
                    "waiting for ATTITUDE: {} LOCAL_POSITION_NED received, none yet; vehicle \
                     state published without attitude (yaw from the velocity)",
                    rx.vehicle_states
                )
            },
        );
        let mode = mode_name(p.autopilot);
        let streaming = heard && self.offboard.phase() == ModePhase::Streaming;
        let delay_s = p.offboard_request_delay_s;
        let stream_s = self
            .offboard
            .stream_since()
            .map(|t0| now_ns.saturating_sub(t0) as f64 * 1e-9);
        let short = stream_s.is_none_or(|s| s < delay_s);
        w.update(now_ns, Wait::SetpointStream, streaming && short, || {
            format!(
                "{mode} request waiting for the setpoint stream ({:.1} s of {delay_s} s)",
                stream_s.unwrap_or(0.0)
            )
        });
        w.update(now_ns, Wait::Arming, streaming && !short && !ready, || {
            format!("{mode} request waiting for the vehicle to be armed (by the pilot)")
        });
    }

    fn check_vehicle_heartbeat(&mut self, now_ns: u64) {
        let timeout = (self.params.heartbeat_timeout_s * 1e9) as u64;
        if let Some(last) = self.last_fc_heartbeat_ns {
            if now_ns.saturating_sub(last) > timeout {
                self.last_fc_heartbeat_ns = None;
                self.counters.vehicle_heartbeat_timeouts += 1;
                self.offboard.vehicle_lost();
                if let Some(g) = &mut self.gimbal {
                    g.vehicle_lost();
                }
                warn!("no HEARTBEAT from the flight controller: link lost");
            }
        }
    }

    fn takeoff_step(&mut self, now_ns: u64, out: &mut Vec<MavMessage>) {
        let Some(seq) = &mut self.takeoff else { return };
        let t = &self.telemetry;
        let in_offboard = self.offboard.phase() == ModePhase::Active;
        let step = seq.poll(now_ns, t.armed(), t.landed(), t.custom_mode(), in_offboard);
        let cmd = match step {
            Some(TakeoffStep::Arm) => self.command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                0,
            ),
            Some(TakeoffStep::Takeoff { altitude_m }) => {
                let nan = f32::NAN;
                self.command(
                    MavCmd::MAV_CMD_NAV_TAKEOFF,
                    [0.0, 0.0, 0.0, nan, nan, nan, altitude_m],
                    0,
                )
            }
            None => return,
        };
        self.counters.tx_takeoff_commands += 1;
        out.push(cmd);
    }

    /// Whether the vehicle may be put in the link's mode: PX4 armed (and airborne if the link
    /// took off itself); ArduPilot takes GUIDED before arming.
    fn mode_ready(&self) -> bool {
        match self.params.autopilot {
            AutopilotKind::Px4 => {
                self.telemetry.armed() && self.takeoff.as_ref().is_none_or(|s| s.done())
            }
            AutopilotKind::Ardupilot => true,
        }
    }

    fn mode_step(&mut self, now_ns: u64, out: &mut Vec<MavMessage>) {
        let ready = self.mode_ready();
        let (request, event) = self.offboard.poll(now_ns, ready);
        if let Some(ModeEvent::RequestFailed { result }) = event {
            self.counters.mode_requests_failed += 1;
            warn!(
                ?result,
                "offboard mode request unanswered; retrying after backoff"
            );
        }
        if let Some(req) = request {
            let [flag, mode, sub] = offboard_mode_params(self.params.autopilot);
            out.push(self.command(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [flag, mode, sub, 0.0, 0.0, 0.0, 0.0],
                req.attempt,
            ));
            self.counters.tx_mode_requests += 1;
            info!(attempt = req.attempt, "requesting offboard mode");
        }
    }

    fn gimbal_step(&mut self, now_ns: u64, out: &mut Vec<MavMessage>) {
        let Some(g) = &mut self.gimbal else { return };
        let o = g.poll(now_ns);
        let p = &self.params;
        if let Some(claims) = o.unanswered {
            warn!(
                claims,
                "the vehicle does not answer the gimbal-manager claim \
                 (MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE): retrying ever more rarely, up to once a \
                 minute; if it has no gimbal manager, set `gimbal_manager = false` under \
                 [autopilot]"
            );
        }
        if o.configure {
            let (sys, comp, dev) = (
                p.system_id as f32,
                p.component_id as f32,
                p.gimbal_device_id as f32,
            );
            out.push(self.command(
                MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
                [sys, comp, -1.0, -1.0, 0.0, 0.0, dev],
                0,
            ));
            self.counters.tx_gimbal_configure += 1;
        }
        if let Some(r) = o.rates {
            out.push(MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(
                GIMBAL_MANAGER_SET_PITCHYAW_DATA {
                    flags: pitchyaw_flags(),
                    pitch: f32::NAN,
                    yaw: f32::NAN,
                    pitch_rate: r.pitch_rate_rad_s,
                    yaw_rate: r.yaw_rate_rad_s,
                    target_system: p.target_system,
                    target_component: p.target_component,
                    gimbal_device_id: p.gimbal_device_id,
                },
            ));
            self.counters.tx_gimbal_rates += 1;
        }
    }

    fn command(&self, command: MavCmd, p: [f32; 7], confirmation: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: self.params.target_system,
            target_component: self.params.target_component,
            confirmation,
        })
    }

    fn setpoint_message(&self, now_ns: u64, sp: &SetpointEnu) -> MavMessage {
        let [x, y, z] = enu_to_ned(sp.pos_enu_m);
        let [vx, vy, vz] = enu_to_ned(sp.vel_enu_m_s);
        let (mask, [afx, afy, afz]) = match sp.acc_enu_m_s2 {
            Some(a) => (masks::TRAJECTORY, enu_to_ned(a)),
            None => (masks::HOLD, [0.0; 3]),
        };
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: time_boot_ms(now_ns, self.boot_ns),
            x,
            y,
            z,
            vx,
            vy,
            vz,
            afx,
            afy,
            afz,
            yaw: yaw_enu_to_ned(sp.yaw_enu_rad) as f32,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_retain(mask),
            target_system: self.params.target_system,
            target_component: self.params.target_component,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        })
    }
}

/// The mode the link flies in, as its flight stack names it.
fn mode_name(kind: AutopilotKind) -> &'static str {
    match kind {
        AutopilotKind::Px4 => "OFFBOARD",
        AutopilotKind::Ardupilot => "GUIDED",
    }
}

/// Our HEARTBEAT: an onboard controller, not an autopilot.
fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

#[cfg(test)]
mod tests;

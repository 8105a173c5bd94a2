//! The protocol of the link, free of I/O: [`Session`] takes received messages and ticks on an
//! explicit clock and returns the messages to send; [`crate::link::AutopilotLink`] runs it over
//! a real MAVLink connection.
//!
//! Per [`Session::tick`]: HEARTBEAT at 1 Hz (MAV_TYPE_ONBOARD_CONTROLLER), a setpoint at the
//! configured rate (the trajectory sampled now, or a hold), the mode request when due, the
//! take-off sequence if configured, and the gimbal's claim and rates. Received messages become
//! bus messages through [`Session::receive`].

use mav_conventions::fields::time_boot_ms;
use mav_conventions::frames::{enu_to_ned, yaw_enu_to_ned};
use mav_conventions::masks;
use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    PositionTargetTypemask, COMMAND_LONG_DATA, GIMBAL_MANAGER_SET_PITCHYAW_DATA, HEARTBEAT_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::MavHeader;
use shared_types::{ActorFix, GimbalCmd, Message, Trajectory, VehicleState};
use tracing::{info, warn};

use crate::gimbal::{pitchyaw_flags, GimbalControl};
use crate::offboard::{
    offboard_mode_params, ModeEvent, ModePhase, OffboardControl, TakeoffSequence, TakeoffStep,
};
use crate::params::{AutopilotKind, AutopilotParams};
use crate::setpoint::{SetpointEnu, SetpointSource};
use crate::telemetry::{Parsed, RxCounters, Telemetry};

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
}

/// Bus messages produced by one tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkOutput {
    pub vehicle_states: Vec<VehicleState>,
    pub actor_fixes: Vec<ActorFix>,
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
    last_setpoint: Option<SetpointEnu>,
    counters: LinkCounters,
}

impl Session {
    /// A session starting at `now_ns` (the origin of our `time_boot_ms`).
    pub fn new(params: &AutopilotParams, now_ns: u64) -> Self {
        Self {
            params: params.clone(),
            boot_ns: now_ns,
            telemetry: Telemetry::new(params),
            setpoints: SetpointSource::new(params.max_trajectory_age_s),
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
            last_setpoint: None,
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
            Parsed::Vehicle(s) => out.vehicle_states.push(s),
            Parsed::Actor(f) => out.actor_fixes.push(f),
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
        if now_ns >= self.next_heartbeat_ns {
            self.next_heartbeat_ns = now_ns + HEARTBEAT_PERIOD_NS;
            self.counters.tx_heartbeats += 1;
            out.push(heartbeat());
        }
        // Stream only to a flight controller that has been heard: setpoints sent before it is
        // reachable would count toward the offboard delay without ever arriving (PX4 needs more
        // than 1 s of setpoints it actually received).
        if self.last_fc_heartbeat_ns.is_none() || now_ns < self.next_setpoint_ns {
            return out;
        }
        let period = self.params.setpoint_period_ns();
        self.next_setpoint_ns += period;
        if self.next_setpoint_ns <= now_ns {
            // Fell behind (a stalled loop): resume the cadence from now instead of bursting.
            self.next_setpoint_ns = now_ns + period;
        }
        match self.setpoints.sample(now_ns, self.telemetry.pose()) {
            Some(sp) => {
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

    fn mode_step(&mut self, now_ns: u64, out: &mut Vec<MavMessage>) {
        let ready = match self.params.autopilot {
            AutopilotKind::Px4 => {
                self.telemetry.armed() && self.takeoff.as_ref().is_none_or(|s| s.done())
            }
            AutopilotKind::Ardupilot => true,
        };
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
mod tests {
    use super::*;
    use crate::setpoint::tests::eastward;
    use mavlink::dialects::ardupilotmega::*;

    const MS: u64 = 1_000_000;

    fn fc() -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        }
    }

    fn feed_vehicle(s: &mut Session, now: u64, custom_mode: u32) {
        let mut out = LinkOutput::default();
        let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        });
        s.receive(now, &fc(), &hb, &mut out);
        s.receive(
            now,
            &fc(),
            &MavMessage::ATTITUDE(ATTITUDE_DATA::default()),
            &mut out,
        );
        let pos = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: (now / MS) as u32,
            x: 3.0,
            y: 4.0,
            z: -10.0,
            ..Default::default()
        });
        s.receive(now, &fc(), &pos, &mut out);
    }

    fn setpoints(msgs: &[MavMessage]) -> Vec<SET_POSITION_TARGET_LOCAL_NED_DATA> {
        msgs.iter()
            .filter_map(|m| match m {
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => Some(sp.clone()),
                _ => None,
            })
            .collect()
    }

    /// Ticks every 10 ms over [from, to) ms, feeding the vehicle every 100 ms.
    fn run(s: &mut Session, from_ms: u64, to_ms: u64, mode: u32) -> Vec<(u64, MavMessage)> {
        let mut sent = Vec::new();
        for t in (from_ms..to_ms).step_by(10) {
            if t % 100 == 0 {
                feed_vehicle(s, t * MS, mode);
            }
            sent.extend(s.tick(t * MS).into_iter().map(|m| (t, m)));
        }
        sent
    }

    #[test]
    fn session_streams_setpoints_at_the_configured_rate_with_heartbeats_at_1_hz() {
        let params = AutopilotParams {
            gimbal_manager: false,
            ..Default::default()
        };
        let mut s = Session::new(&params, 0);
        let sent = run(&mut s, 0, 3000, 3 << 16);
        let msgs: Vec<_> = sent.iter().map(|(_, m)| m.clone()).collect();
        let n_sp = setpoints(&msgs).len();
        assert!((88..=91).contains(&n_sp), "30 Hz for 3 s: {n_sp}");
        let hbs = msgs.iter().filter(|m| matches!(m, MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_ONBOARD_CONTROLLER)).count();
        assert_eq!(hbs, 3);
    }

    #[test]
    fn session_requests_offboard_after_streaming_and_holds_when_the_plan_stops() {
        let mut s = Session::new(&AutopilotParams::default(), 0);
        s.set_trajectory(&eastward(0, 101, 1));
        let sent = run(&mut s, 0, 2000, 3 << 16);
        let first_sp = sent
            .iter()
            .find(|(_, m)| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)))
            .unwrap()
            .0;
        let (t_req, req) = sent
            .iter()
            .find_map(|(t, m)| match m {
                MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                    Some((*t, c.clone()))
                }
                _ => None,
            })
            .expect("offboard requested");
        assert!(t_req - first_sp > 1500, "{t_req} vs {first_sp}");
        assert_eq!((req.param1, req.param2, req.param3), (1.0, 6.0, 0.0));
        let sps = setpoints(&sent.iter().map(|(_, m)| m.clone()).collect::<Vec<_>>());
        let sp = &sps[0];
        assert_eq!(sp.type_mask.bits(), masks::TRAJECTORY);
        assert_eq!(
            (sp.x, sp.y, sp.z),
            (20.0, 10.0, -5.0),
            "trajectory point 0 in NED"
        );
        assert_eq!((sp.vx, sp.vy), (0.0, 2.0));

        // The plan is 1 s old at 1 s: from then on, holds at the vehicle's position.
        let later = run(&mut s, 2000, 2500, 6 << 16);
        let sps = setpoints(&later.into_iter().map(|(_, m)| m).collect::<Vec<_>>());
        for sp in &sps {
            assert_eq!(sp.type_mask.bits(), masks::HOLD);
            assert_eq!((sp.x, sp.y, sp.z), (3.0, 4.0, -10.0));
            assert_eq!((sp.vx, sp.vy, sp.vz), (0.0, 0.0, 0.0));
        }
        assert_eq!(s.counters().offboard_entered, 1);
    }

    #[test]
    fn setpoints_wait_for_the_flight_controller_and_its_stream_counts_from_then() {
        let mut s = Session::new(&AutopilotParams::default(), 0);
        s.set_trajectory(&eastward(0, 101, 1));
        // 2 s with a plan but no flight controller heard: nothing but our heartbeats.
        let early: Vec<MavMessage> = (0..200).flat_map(|i| s.tick(i * 10 * MS)).collect();
        assert!(setpoints(&early).is_empty(), "no setpoints into the void");
        // The vehicle appears at 2 s: the offboard request still waits a full delay after that.
        let sent = run(&mut s, 2000, 6000, 3 << 16);
        let first_sp = sent
            .iter()
            .find(|(_, m)| matches!(m, MavMessage::SET_POSITION_TARGET_LOCAL_NED(_)))
            .unwrap()
            .0;
        let request = sent
            .iter()
            .find(|(_, m)| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE))
            .expect("offboard requested")
            .0;
        assert!(first_sp >= 2000);
        assert!(
            request - first_sp > 1000,
            "request {request} ms, first setpoint {first_sp} ms"
        );
    }

    #[test]
    fn session_claims_the_gimbal_and_sends_rates_once_accepted() {
        let mut s = Session::new(&AutopilotParams::default(), 0);
        let sent = run(&mut s, 0, 100, 0);
        let configure = sent.iter().find_map(|(_, m)| match m {
            MavMessage::COMMAND_LONG(c)
                if c.command == MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE =>
            {
                Some(c.clone())
            }
            _ => None,
        });
        let c = configure.expect("claims control");
        assert_eq!((c.param1, c.param2, c.param3), (1.0, 191.0, -1.0));
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
            result: MavResult::MAV_RESULT_ACCEPTED,
            ..Default::default()
        });
        s.receive(100 * MS, &fc(), &ack, &mut LinkOutput::default());
        s.set_gimbal_cmd(&shared_types::GimbalCmd {
            stamp: shared_types::Stamp {
                seq: 1,
                t_origin_ns: 100 * MS,
                t_publish_ns: 100 * MS,
            },
            yaw_rate_rad_s: 0.2,
            pitch_rate_rad_s: -0.1,
            hold: 0,
            _pad: [0; 7],
        });
        let sent = run(&mut s, 110, 200, 0);
        let py = sent
            .iter()
            .find_map(|(_, m)| match m {
                MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(p) => Some(p.clone()),
                _ => None,
            })
            .expect("rates sent");
        assert_eq!((py.yaw_rate, py.pitch_rate), (0.2, -0.1));
        assert!(py.pitch.is_nan() && py.yaw.is_nan());
    }
}

//! MAVLink telemetry in, bus messages out: the flight controller's state becomes an ENU
//! [`VehicleState`], the actor's GPS module's GLOBAL_POSITION_INT (or a phone's FOLLOW_TARGET,
//! as QGroundControl's Follow Me sends) becomes an [`ActorFix`].
//!
//! Only the configured systems are listened to: the flight controller (`target_system` /
//! `target_component`) for the vehicle, `actor_gps_system_id` for the actor. Everything else is
//! counted and dropped, as is anything that would not pass the bus message's validation.
//! A state is published on every position update (LOCAL_POSITION_NED or ODOMETRY) whose time
//! stamp [`PeerClock`] accepts, with the attitude marked unknown until one arrives; the other
//! messages update the fields it carries. Actor fixes pass the [`ActorGate`] first.

use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavResult, FOLLOW_TARGET_DATA,
    GIMBAL_DEVICE_ATTITUDE_STATUS_DATA, GLOBAL_POSITION_INT_DATA,
};
use mavlink::MavHeader;
use mavlink_conventions::fields::{cm_s_to_m_s, e7_to_deg, mm_to_m, time_usec_to_boot_ms};
use mavlink_conventions::frames::{
    ned_to_enu, q_from_wire, q_ned_frd_from_euler, q_ned_frd_to_enu_flu,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use shared_types::{ActorFix, Message, Stamp, VehicleState};
use tracing::warn;

use crate::actor_gate::{ActorGate, GateVerdict};
use crate::offboard::is_offboard;
use crate::params::{AutopilotKind, AutopilotParams};
use crate::peer_clock::{PeerClock, Verdict};
use crate::setpoint::Pose;

/// [m/s] without an attitude, the heading of a velocity above this is the state's yaw.
const HEADING_FROM_VELOCITY_M_S: f64 = 1.0;
/// FOLLOW_TARGET `est_capabilities` bits: position, velocity.
const FOLLOW_TARGET_POS: u8 = 1 << 0;
const FOLLOW_TARGET_VEL: u8 = 1 << 1;

/// Receive-side counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxCounters {
    /// Messages handled (parsed and from a known system).
    pub messages: u64,
    /// From a system or component we do not listen to.
    pub foreign: u64,
    /// GLOBAL_POSITION_INT or FOLLOW_TARGET from a system other than the actor's GPS (the
    /// drone's own position, another vehicle, another phone).
    pub foreign_global_position: u64,
    /// Known senders, message types the link does not use.
    pub unused: u64,
    /// Values that failed the bus message's validation (NaN, out of range, no fix).
    pub invalid: u64,
    /// Position updates older than the last one (reordered datagrams).
    pub reordered: u64,
    /// Position updates stamped further ahead of the stream than the tolerance: refused.
    pub ahead_of_stream: u64,
    /// Position updates stamped further behind the last one than the tolerance (a clock
    /// restart not yet confirmed, or a stale replay): refused.
    pub behind_stream: u64,
    /// Times the vehicle's clock was re-synchronised (a reboot, or a first sample that lied).
    pub clock_resyncs: u64,
    /// Vehicle states published before any attitude arrived (attitude marked unknown).
    pub no_attitude_yet: u64,
    /// HEARTBEATs from the flight controller.
    pub heartbeats: u64,
    pub vehicle_states: u64,
    pub actor_fixes: u64,
    /// Actor fixes refused by the plausibility gate (a jump or a speed no actor makes).
    pub actor_implausible: u64,
    /// Times the actor gate re-anchored on a consistent run of refused fixes.
    pub actor_reanchors: u64,
}

/// What one received message meant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Parsed {
    Vehicle(VehicleState),
    Actor(ActorFix),
    /// The camera's attitude from the vehicle's gimbal device.
    Gimbal(shared_types::GimbalState),
    /// HEARTBEAT from the flight controller.
    Heartbeat {
        custom_mode: u32,
        armed: bool,
    },
    /// COMMAND_ACK from the flight controller.
    Ack {
        command: MavCmd,
        result: MavResult,
    },
    /// Absorbed (state field updated) or dropped (counted).
    Nothing,
}

/// The flight controller's latest reported state.
#[derive(Debug, Clone, Copy, Default)]
struct Latest {
    pos_enu_m: Option<[f64; 3]>,
    vel_enu_m_s: [f64; 3],
    q_enu_flu: Option<UnitQuaternion<f64>>,
    /// [rad] the yaw of the last state published (see [`VehicleState`] without attitude).
    yaw_enu_rad: f64,
    custom_mode: u32,
    armed: bool,
    landed: bool,
}

/// Telemetry decoder; one per link.
pub struct Telemetry {
    kind: AutopilotKind,
    target_system: u8,
    target_component: u8,
    actor_system: u8,
    latest: Latest,
    clock: PeerClock,
    actor_gate: ActorGate,
    pub counters: RxCounters,
}

impl Telemetry {
    pub fn new(params: &AutopilotParams) -> Self {
        Self {
            kind: params.autopilot,
            target_system: params.target_system,
            target_component: params.target_component,
            actor_system: params.actor_gps_system_id,
            latest: Latest::default(),
            clock: PeerClock::new(params.telemetry_time_tolerance_s),
            actor_gate: ActorGate::new(params.max_actor_speed_m_s, params.actor_reanchor_fixes),
            counters: RxCounters::default(),
        }
    }

    /// The vehicle's latest position and heading, for holds; without an attitude, the yaw of
    /// the last state published (the velocity's heading, or 0 before any movement).
    pub fn pose(&self) -> Option<Pose> {
        let pos = self.latest.pos_enu_m?;
        Some(Pose {
            pos_enu_m: pos,
            vel_enu_m_s: self.latest.vel_enu_m_s,
            yaw_enu_rad: self.yaw_enu_rad(),
        })
    }

    /// Whether an attitude has been received.
    pub fn attitude_known(&self) -> bool {
        self.latest.q_enu_flu.is_some()
    }

    fn yaw_enu_rad(&self) -> f64 {
        match self.latest.q_enu_flu {
            Some(q) => q.euler_angles().2,
            None => self.latest.yaw_enu_rad,
        }
    }

    pub fn armed(&self) -> bool {
        self.latest.armed
    }

    pub fn landed(&self) -> bool {
        self.latest.landed
    }

    pub fn custom_mode(&self) -> u32 {
        self.latest.custom_mode
    }

    /// Decodes one message received at `now_ns`.
    pub fn handle(&mut self, now_ns: u64, header: &MavHeader, msg: &MavMessage) -> Parsed {
        let from_fc = header.system_id == self.target_system as u32
            && header.component_id == self.target_component;
        let from_actor = header.system_id == self.actor_system as u32;
        let fix = match msg {
            MavMessage::GLOBAL_POSITION_INT(g) if from_actor => Some(global_position_fix(g)),
            MavMessage::FOLLOW_TARGET(f) if from_actor => Some(follow_target_fix(f)),
            MavMessage::GLOBAL_POSITION_INT(_) | MavMessage::FOLLOW_TARGET(_) => {
                self.counters.foreign_global_position += 1;
                return Parsed::Nothing;
            }
            _ => None,
        };
        if let Some(fix) = fix {
            self.counters.messages += 1;
            return self.actor_fix(now_ns, header, fix);
        }
        if from_actor {
            // The module's HEARTBEAT, GPS_RAW_INT...: known, not needed.
            self.counters.messages += 1;
            self.counters.unused += 1;
            return Parsed::Nothing;
        }
        let from_gimbal = header.system_id == self.target_system as u32
            && header.component_id == mavlink_conventions::ids::COMP_GIMBAL;
        if from_gimbal {
            self.counters.messages += 1;
            if let MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(g) = msg {
                return self.gimbal(now_ns, g);
            }
            self.counters.unused += 1;
            return Parsed::Nothing;
        }
        if !from_fc {
            self.counters.foreign += 1;
            return Parsed::Nothing;
        }
        self.counters.messages += 1;
        let l = &mut self.latest;
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                self.counters.heartbeats += 1;
                l.custom_mode = hb.custom_mode;
                l.armed = hb
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                return Parsed::Heartbeat {
                    custom_mode: hb.custom_mode,
                    armed: l.armed,
                };
            }
            MavMessage::COMMAND_ACK(ack) => {
                return Parsed::Ack {
                    command: ack.command,
                    result: ack.result,
                };
            }
            MavMessage::EXTENDED_SYS_STATE(s) => {
                l.landed = s.landed_state == MavLandedState::MAV_LANDED_STATE_ON_GROUND;
            }
            MavMessage::ATTITUDE(a) => {
                let q = q_ned_frd_from_euler(a.roll as f64, a.pitch as f64, a.yaw as f64);
                self.set_attitude(q);
            }
            MavMessage::ATTITUDE_QUATERNION(a) => {
                self.set_attitude_raw(q_from_wire([a.q1, a.q2, a.q3, a.q4]));
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                let pos = ned_to_enu([p.x, p.y, p.z]);
                let vel = ned_to_enu([p.vx, p.vy, p.vz]);
                return self.position(now_ns, p.time_boot_ms, pos, vel);
            }
            MavMessage::ODOMETRY(o) => {
                if o.frame_id != MavFrame::MAV_FRAME_LOCAL_NED {
                    self.counters.unused += 1;
                    return Parsed::Nothing;
                }
                let q_ned = q_from_wire(o.q);
                self.set_attitude_raw(q_ned);
                let v = Vector3::new(o.vx as f64, o.vy as f64, o.vz as f64);
                let v_ned = match (o.child_frame_id, self.latest.q_enu_flu) {
                    (MavFrame::MAV_FRAME_BODY_FRD, Some(_)) => {
                        UnitQuaternion::from_quaternion(q_ned) * v
                    }
                    _ => v,
                };
                let pos = ned_to_enu([o.x, o.y, o.z]);
                let vel = ned_to_enu([v_ned.x as f32, v_ned.y as f32, v_ned.z as f32]);
                let boot_ms = time_usec_to_boot_ms(o.time_usec);
                return self.position(now_ns, boot_ms, pos, vel);
            }
            _ => self.counters.unused += 1,
        }
        Parsed::Nothing
    }

    fn set_attitude_raw(&mut self, q_ned_frd: Quaternion<f64>) {
        match unit(q_ned_frd) {
            Some(q) => self.set_attitude(q),
            None => self.counters.invalid += 1,
        }
    }

    fn set_attitude(&mut self, q_ned_frd: UnitQuaternion<f64>) {
        if q_ned_frd.coords.iter().all(|c| c.is_finite()) {
            self.latest.q_enu_flu = Some(q_ned_frd_to_enu_flu(q_ned_frd));
        } else {
            self.counters.invalid += 1;
        }
    }

    fn position(&mut self, now_ns: u64, boot_ms: u32, pos: [f64; 3], vel: [f64; 3]) -> Parsed {
        let l = &self.latest;
        let q = l.q_enu_flu.unwrap_or_else(|| {
            let yaw = if vel[0].hypot(vel[1]) > HEADING_FROM_VELOCITY_M_S {
                vel[1].atan2(vel[0])
            } else {
                l.yaw_enu_rad
            };
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
        });
        let state = VehicleState {
            stamp: Stamp {
                seq: 0,
                t_origin_ns: now_ns,
                t_publish_ns: 0,
            },
            pos_enu_m: pos,
            vel_enu_m_s: vel,
            q_enu_flu: [q.w, q.i, q.j, q.k],
            yaw_enu_rad: q.euler_angles().2,
            armed: l.armed as u8,
            offboard: is_offboard(self.kind, l.custom_mode) as u8,
            landed: l.landed as u8,
            attitude_known: l.q_enu_flu.is_some() as u8,
            _pad: [0; 4],
        };
        if state.validate().is_err() {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        }
        let c = &mut self.counters;
        match self.clock.check(now_ns, boot_ms) {
            Verdict::Accept => {}
            Verdict::Resync => {
                c.clock_resyncs += 1;
                warn!(
                    boot_ms,
                    "the flight controller's clock restarted or jumped: following it"
                );
            }
            Verdict::Reordered => {
                c.reordered += 1;
                return Parsed::Nothing;
            }
            Verdict::AheadOfStream => {
                c.ahead_of_stream += 1;
                return Parsed::Nothing;
            }
            Verdict::Behind => {
                c.behind_stream += 1;
                return Parsed::Nothing;
            }
        }
        c.no_attitude_yet += (state.attitude_known == 0) as u64;
        c.vehicle_states += 1;
        let l = &mut self.latest;
        l.pos_enu_m = Some(pos);
        l.vel_enu_m_s = vel;
        l.yaw_enu_rad = state.yaw_enu_rad;
        Parsed::Vehicle(state)
    }

    /// The camera's attitude in the earth frame from GIMBAL_DEVICE_ATTITUDE_STATUS: its `q`
    /// is earth-referenced in yaw when the device says so (YAW_IN_EARTH_FRAME, or the older
    /// YAW_LOCK without YAW_IN_VEHICLE_FRAME), else relative to the vehicle's heading, which
    /// is then added.
    fn gimbal(&mut self, now_ns: u64, g: &GIMBAL_DEVICE_ATTITUDE_STATUS_DATA) -> Parsed {
        use mavlink::dialects::ardupilotmega::GimbalDeviceFlags as F;
        let Some(mut q_ned_frd) = unit(q_from_wire(g.q)) else {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        };
        let earth = g.flags.contains(F::GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME)
            || (g.flags.contains(F::GIMBAL_DEVICE_FLAGS_YAW_LOCK)
                && !g
                    .flags
                    .contains(F::GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME));
        if !earth {
            let Some(vehicle) = self.latest.q_enu_flu else {
                // Relative to a heading not known yet.
                self.counters.unused += 1;
                return Parsed::Nothing;
            };
            let yaw_ned = mavlink_conventions::frames::yaw_enu_to_ned(vehicle.euler_angles().2);
            q_ned_frd = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_ned) * q_ned_frd;
        }
        let c = q_ned_frd_to_enu_flu(q_ned_frd);
        let state = shared_types::GimbalState {
            stamp: Stamp {
                seq: 0,
                t_origin_ns: now_ns,
                t_publish_ns: 0,
            },
            q_enu_flu: [c.w, c.i, c.j, c.k],
        };
        if state.validate().is_err() {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        }
        Parsed::Gimbal(state)
    }

    /// A decoded fix from the actor's system: validated, gated, stamped.
    fn actor_fix(&mut self, now_ns: u64, header: &MavHeader, mut fix: ActorFix) -> Parsed {
        fix.stamp.t_origin_ns = now_ns;
        fix.source_system = header.system_id as u8;
        if fix.validate().is_err() {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        }
        match self.actor_gate.check(&fix) {
            GateVerdict::Accept => {}
            GateVerdict::Implausible => {
                self.counters.actor_implausible += 1;
                return Parsed::Nothing;
            }
            GateVerdict::Reanchored => {
                self.counters.actor_reanchors += 1;
                warn!(
                    lat_deg = fix.lat_deg,
                    lon_deg = fix.lon_deg,
                    "actor fixes consistently elsewhere than the last accepted one: following them"
                );
            }
        }
        self.counters.actor_fixes += 1;
        Parsed::Actor(fix)
    }
}

/// `q` as a rotation when it is one to within 5 % of unit norm (a wire quaternion of f32s);
/// None for anything else.
fn unit(q: Quaternion<f64>) -> Option<UnitQuaternion<f64>> {
    let n = q.norm();
    (n.is_finite() && (n - 1.0).abs() < 0.05).then(|| UnitQuaternion::from_quaternion(q))
}

/// An unstamped fix (reception time and sender filled in by the caller).
fn unstamped_fix(lat_e7: i32, lon_e7: i32, alt_m: f64, vel_enu_m_s: [f64; 3]) -> ActorFix {
    ActorFix {
        stamp: Stamp {
            seq: 0,
            t_origin_ns: 0,
            t_publish_ns: 0,
        },
        lat_deg: e7_to_deg(lat_e7),
        lon_deg: e7_to_deg(lon_e7),
        alt_m,
        vel_enu_m_s,
        h_acc_m: f64::NAN,
        v_acc_m: f64::NAN,
        t_module_ms: 0,
        source_system: 0,
        _pad: [0; 3],
    }
}

/// A fix that fails validation (NaN latitude), for messages that carry no position.
fn no_fix() -> ActorFix {
    ActorFix {
        lat_deg: f64::NAN,
        ..unstamped_fix(0, 0, 0.0, [0.0; 3])
    }
}

/// GLOBAL_POSITION_INT as a fix; (0, 0), which modules send without a fix, is invalid.
fn global_position_fix(g: &GLOBAL_POSITION_INT_DATA) -> ActorFix {
    if g.lat == 0 && g.lon == 0 {
        return no_fix();
    }
    let vel = ned_to_enu([g.vx, g.vy, g.vz].map(cm_s_to_m_s));
    ActorFix {
        t_module_ms: g.time_boot_ms,
        ..unstamped_fix(g.lat, g.lon, mm_to_m(g.alt), vel)
    }
}

/// FOLLOW_TARGET (a phone's position: altitude in m, velocity in m/s NED, time in ms) as a
/// fix; without the position capability bit, or at (0, 0), invalid.
fn follow_target_fix(f: &FOLLOW_TARGET_DATA) -> ActorFix {
    if f.est_capabilities & FOLLOW_TARGET_POS == 0 || (f.lat == 0 && f.lon == 0) {
        return no_fix();
    }
    let vel = if f.est_capabilities & FOLLOW_TARGET_VEL != 0 {
        ned_to_enu(f.vel)
    } else {
        [f64::NAN; 3]
    };
    let acc = |v: f32| if v > 0.0 { v as f64 } else { f64::NAN };
    ActorFix {
        h_acc_m: acc(f.position_cov[0]),
        v_acc_m: acc(f.position_cov[1]),
        t_module_ms: f.timestamp as u32,
        ..unstamped_fix(f.lat, f.lon, f.alt as f64, vel)
    }
}

#[cfg(test)]
mod tests;

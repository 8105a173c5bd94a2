//! MAVLink telemetry in, bus messages out: the flight controller's state becomes an ENU
//! [`VehicleState`], the actor's GPS module's GLOBAL_POSITION_INT becomes an [`ActorFix`].
//!
//! Only the configured systems are listened to: the flight controller (`target_system` /
//! `target_component`) for the vehicle, `actor_gps_system_id` for the actor. Everything else is
//! counted and dropped, as is anything that would not pass the bus message's validation.
//! A state is published on every position update (LOCAL_POSITION_NED or ODOMETRY) once an
//! attitude is known; the other messages update the fields it carries.

use mav_conventions::fields::{
    boot_ms_after, cm_s_to_m_s, e7_to_deg, mm_to_m, time_usec_to_boot_ms,
};
use mav_conventions::frames::{
    ned_to_enu, q_from_wire, q_ned_frd_from_euler, q_ned_frd_to_enu_flu,
};
use mavlink::dialects::ardupilotmega::{
    MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavResult, GLOBAL_POSITION_INT_DATA,
};
use mavlink::MavHeader;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use shared_types::{ActorFix, Message, Stamp, VehicleState};

use crate::offboard::is_offboard;
use crate::params::{AutopilotKind, AutopilotParams};
use crate::setpoint::Pose;

/// A `time_boot_ms` this far behind the last one is a reboot, not a reordered packet.
const REBOOT_JUMP_MS: u32 = 10_000;

/// Receive-side counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RxCounters {
    /// Messages handled (parsed and from a known system).
    pub messages: u64,
    /// From a system or component we do not listen to.
    pub foreign: u64,
    /// GLOBAL_POSITION_INT from a system other than the actor's GPS (the drone's own
    /// position, another vehicle).
    pub foreign_global_position: u64,
    /// Known senders, message types the link does not use.
    pub unused: u64,
    /// Values that failed the bus message's validation (NaN, out of range, no fix).
    pub invalid: u64,
    /// Position updates older than the last one (reordered datagrams).
    pub reordered: u64,
    /// Position updates before any attitude: no state published yet.
    pub no_attitude_yet: u64,
    pub vehicle_states: u64,
    pub actor_fixes: u64,
}

/// What one received message meant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Parsed {
    Vehicle(VehicleState),
    Actor(ActorFix),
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
    custom_mode: u32,
    armed: bool,
    landed: bool,
    pos_boot_ms: Option<u32>,
}

/// Telemetry decoder; one per link.
pub struct Telemetry {
    kind: AutopilotKind,
    target_system: u8,
    target_component: u8,
    actor_system: u8,
    latest: Latest,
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
            counters: RxCounters::default(),
        }
    }

    /// The vehicle's latest position and heading, for holds.
    pub fn pose(&self) -> Option<Pose> {
        let pos = self.latest.pos_enu_m?;
        let q = self.latest.q_enu_flu?;
        Some(Pose {
            pos_enu_m: pos,
            vel_enu_m_s: self.latest.vel_enu_m_s,
            yaw_enu_rad: q.euler_angles().2,
        })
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
        if let MavMessage::GLOBAL_POSITION_INT(g) = msg {
            if header.system_id == self.actor_system as u32 {
                self.counters.messages += 1;
                return self.actor_fix(now_ns, header, g);
            }
            self.counters.foreign_global_position += 1;
            return Parsed::Nothing;
        }
        if header.system_id == self.actor_system as u32 {
            // The module's HEARTBEAT, GPS_RAW_INT...: known, not needed.
            self.counters.messages += 1;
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
        let n = q_ned_frd.norm();
        if !(n.is_finite() && (n - 1.0).abs() < 0.05) {
            self.counters.invalid += 1;
            return;
        }
        self.set_attitude(UnitQuaternion::from_quaternion(q_ned_frd));
    }

    fn set_attitude(&mut self, q_ned_frd: UnitQuaternion<f64>) {
        if q_ned_frd.coords.iter().all(|c| c.is_finite()) {
            self.latest.q_enu_flu = Some(q_ned_frd_to_enu_flu(q_ned_frd));
        } else {
            self.counters.invalid += 1;
        }
    }

    fn position(&mut self, now_ns: u64, boot_ms: u32, pos: [f64; 3], vel: [f64; 3]) -> Parsed {
        if let Some(last) = self.latest.pos_boot_ms {
            let reboot =
                last.wrapping_sub(boot_ms) > REBOOT_JUMP_MS && !boot_ms_after(boot_ms, last);
            if !boot_ms_after(boot_ms, last) && !reboot {
                self.counters.reordered += 1;
                return Parsed::Nothing;
            }
        }
        let Some(q) = self.latest.q_enu_flu else {
            self.counters.no_attitude_yet += 1;
            return Parsed::Nothing;
        };
        let l = &self.latest;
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
            _pad: [0; 5],
        };
        if state.validate().is_err() {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        }
        self.latest.pos_enu_m = Some(pos);
        self.latest.vel_enu_m_s = vel;
        self.latest.pos_boot_ms = Some(boot_ms);
        self.counters.vehicle_states += 1;
        Parsed::Vehicle(state)
    }

    fn actor_fix(
        &mut self,
        now_ns: u64,
        header: &MavHeader,
        g: &GLOBAL_POSITION_INT_DATA,
    ) -> Parsed {
        if g.lat == 0 && g.lon == 0 {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        }
        let vel = ned_to_enu([g.vx, g.vy, g.vz].map(cm_s_to_m_s));
        let fix = ActorFix {
            stamp: Stamp {
                seq: 0,
                t_origin_ns: now_ns,
                t_publish_ns: 0,
            },
            lat_deg: e7_to_deg(g.lat),
            lon_deg: e7_to_deg(g.lon),
            alt_m: mm_to_m(g.alt),
            vel_enu_m_s: vel,
            h_acc_m: f64::NAN,
            v_acc_m: f64::NAN,
            t_module_ms: g.time_boot_ms,
            source_system: header.system_id as u8,
            _pad: [0; 3],
        };
        if fix.validate().is_err() {
            self.counters.invalid += 1;
            return Parsed::Nothing;
        }
        self.counters.actor_fixes += 1;
        Parsed::Actor(fix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mav_conventions::frames::yaw_ned_to_enu as enu_yaw;
    use mavlink::dialects::ardupilotmega::*;

    fn hdr(sys: u8, comp: u8) -> MavHeader {
        MavHeader {
            system_id: sys as u32,
            component_id: comp,
            sequence: 0,
        }
    }

    fn telemetry() -> Telemetry {
        Telemetry::new(&AutopilotParams::default())
    }

    fn attitude(yaw_ned: f32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            yaw: yaw_ned,
            ..Default::default()
        })
    }

    fn local(t_ms: u32, x: f32, y: f32, z: f32, vx: f32) -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t_ms,
            x,
            y,
            z,
            vx,
            vy: 0.0,
            vz: 0.0,
        })
    }

    fn heartbeat(custom_mode: u32, armed: bool) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode,
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    #[test]
    fn vehicle_state_is_published_in_enu_once_attitude_is_known() {
        let mut t = telemetry();
        let fc = hdr(1, 1);
        assert_eq!(
            t.handle(1, &fc, &local(10, 1.0, 2.0, -3.0, 0.5)),
            Parsed::Nothing
        );
        assert_eq!(t.counters.no_attitude_yet, 1);
        t.handle(2, &fc, &heartbeat(6 << 16, true));
        t.handle(
            3,
            &fc,
            &MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                landed_state: MavLandedState::MAV_LANDED_STATE_IN_AIR,
                ..Default::default()
            }),
        );
        t.handle(4, &fc, &attitude(0.0)); // facing north
        let Parsed::Vehicle(s) = t.handle(5, &fc, &local(20, 1.0, 2.0, -3.0, 0.5)) else {
            panic!("no state");
        };
        assert_eq!(s.pos_enu_m, [2.0, 1.0, 3.0]);
        assert_eq!(s.vel_enu_m_s, [0.0, 0.5, 0.0]);
        assert!((s.yaw_enu_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
        assert!((s.yaw_enu_rad - enu_yaw(0.0)).abs() < 1e-6);
        assert_eq!((s.armed, s.offboard, s.landed), (1, 1, 0));
        assert_eq!(s.stamp.t_origin_ns, 5, "stamped with the reception time");
    }

    #[test]
    fn attitude_quaternion_and_euler_attitude_agree() {
        let mut a = telemetry();
        let mut b = telemetry();
        let fc = hdr(1, 1);
        let q = q_ned_frd_from_euler(0.1, -0.2, 2.0);
        a.handle(
            0,
            &fc,
            &MavMessage::ATTITUDE(ATTITUDE_DATA {
                roll: 0.1,
                pitch: -0.2,
                yaw: 2.0,
                ..Default::default()
            }),
        );
        b.handle(
            0,
            &fc,
            &MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                q1: q.w as f32,
                q2: q.i as f32,
                q3: q.j as f32,
                q4: q.k as f32,
                ..Default::default()
            }),
        );
        let (Parsed::Vehicle(sa), Parsed::Vehicle(sb)) = (
            a.handle(1, &fc, &local(1, 0.0, 0.0, 0.0, 0.0)),
            b.handle(1, &fc, &local(1, 0.0, 0.0, 0.0, 0.0)),
        ) else {
            panic!()
        };
        for k in 0..4 {
            assert!(
                (sa.q_enu_flu[k] - sb.q_enu_flu[k]).abs() < 1e-6,
                "{sa:?} {sb:?}"
            );
        }
        assert!((sa.yaw_enu_rad - enu_yaw(2.0)).abs() < 1e-6);
    }

    #[test]
    fn odometry_body_velocity_is_rotated_into_enu() {
        let mut t = telemetry();
        // Facing east in NED (yaw = +90°), flying forward at 3 m/s in the body frame.
        let q = q_ned_frd_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let odo = MavMessage::ODOMETRY(ODOMETRY_DATA {
            time_usec: 1_000_000,
            x: 5.0,
            y: 6.0,
            z: -7.0,
            q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            vx: 3.0,
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            ..Default::default()
        });
        let Parsed::Vehicle(s) = t.handle(0, &hdr(1, 1), &odo) else {
            panic!()
        };
        assert_eq!(s.pos_enu_m, [6.0, 5.0, 7.0]);
        assert!(
            (s.vel_enu_m_s[0] - 3.0).abs() < 1e-5,
            "east: {:?}",
            s.vel_enu_m_s
        );
        assert!(s.vel_enu_m_s[1].abs() < 1e-5);
        assert!(s.yaw_enu_rad.abs() < 1e-6);
    }

    #[test]
    fn reordered_positions_are_dropped_but_a_reboot_is_followed() {
        let mut t = telemetry();
        let fc = hdr(1, 1);
        t.handle(0, &fc, &attitude(0.0));
        assert!(matches!(
            t.handle(0, &fc, &local(50_000, 0.0, 0.0, 0.0, 0.0)),
            Parsed::Vehicle(_)
        ));
        assert_eq!(
            t.handle(0, &fc, &local(49_990, 0.0, 0.0, 0.0, 0.0)),
            Parsed::Nothing
        );
        assert_eq!(t.counters.reordered, 1);
        assert!(matches!(
            t.handle(0, &fc, &local(100, 0.0, 0.0, 0.0, 0.0)),
            Parsed::Vehicle(_)
        ));
    }

    #[test]
    fn nan_positions_are_counted_and_dropped() {
        let mut t = telemetry();
        let fc = hdr(1, 1);
        t.handle(0, &fc, &attitude(0.0));
        assert_eq!(
            t.handle(0, &fc, &local(1, f32::NAN, 0.0, 0.0, 0.0)),
            Parsed::Nothing
        );
        assert_eq!(t.counters.invalid, 1);
        assert_eq!(t.pose(), None, "an invalid position is not a pose");
    }

    fn gpi(lat: i32, lon: i32) -> MavMessage {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 1234,
            lat,
            lon,
            alt: 488_500,
            relative_alt: 0,
            vx: 100,  // 1 m/s north
            vy: -250, // 2.5 m/s west
            vz: 50,   // 0.5 m/s down
            hdg: 0,
        })
    }

    #[test]
    fn actor_fix_comes_only_from_the_actor_gps_system() {
        let mut t = telemetry();
        let Parsed::Actor(f) = t.handle(7, &hdr(42, 220), &gpi(473_977_420, 85_455_940)) else {
            panic!()
        };
        assert!((f.lat_deg - 47.397742).abs() < 1e-9);
        assert!((f.lon_deg - 8.545594).abs() < 1e-9);
        assert!((f.alt_m - 488.5).abs() < 1e-9);
        assert_eq!(f.vel_enu_m_s, [-2.5, 1.0, -0.5]);
        assert_eq!((f.t_module_ms, f.source_system), (1234, 42));
        assert_eq!(f.stamp.t_origin_ns, 7);
        // The drone's own GLOBAL_POSITION_INT, and a stranger's: counted and dropped.
        assert_eq!(
            t.handle(8, &hdr(1, 1), &gpi(473_977_420, 85_455_940)),
            Parsed::Nothing
        );
        assert_eq!(
            t.handle(8, &hdr(9, 1), &gpi(473_977_420, 85_455_940)),
            Parsed::Nothing
        );
        assert_eq!(t.counters.foreign_global_position, 2);
        // No fix, and an absurd latitude: invalid.
        assert_eq!(t.handle(9, &hdr(42, 220), &gpi(0, 0)), Parsed::Nothing);
        assert_eq!(
            t.handle(9, &hdr(42, 220), &gpi(1_000_000_000, 85_455_940)),
            Parsed::Nothing
        );
        assert_eq!(t.counters.invalid, 1 + 1);
        assert_eq!(t.counters.actor_fixes, 1);
    }

    #[test]
    fn foreign_systems_and_components_are_counted_and_dropped() {
        let mut t = telemetry();
        assert_eq!(
            t.handle(0, &hdr(7, 1), &heartbeat(0, true)),
            Parsed::Nothing
        );
        assert_eq!(
            t.handle(0, &hdr(1, 154), &heartbeat(0, true)),
            Parsed::Nothing
        );
        assert_eq!(t.counters.foreign, 2);
        assert!(!t.armed());
        assert_eq!(
            t.handle(0, &hdr(1, 1), &heartbeat(3 << 16, true)),
            Parsed::Heartbeat {
                custom_mode: 3 << 16,
                armed: true
            }
        );
        assert!(t.armed());
    }
}

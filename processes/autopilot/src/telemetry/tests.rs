//! Tests of the telemetry decoder: frames, attitude sources, time stamps, actor fixes.

use super::*;
use mavlink::dialects::ardupilotmega::*;
use mavlink_conventions::frames::yaw_ned_to_enu as enu_yaw;

const MS: u64 = 1_000_000;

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
fn vehicle_state_is_published_in_enu_with_the_attitude_once_known() {
    let mut t = telemetry();
    let fc = hdr(1, 1);
    let Parsed::Vehicle(s) = t.handle(1, &fc, &local(10, 1.0, 2.0, -3.0, 0.5)) else {
        panic!("a state without attitude");
    };
    assert_eq!(s.attitude_known, 0);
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
    assert_eq!(s.attitude_known, 1);
    assert_eq!(s.stamp.t_origin_ns, 5, "stamped with the reception time");
}

#[test]
fn without_attitude_the_state_and_holds_take_the_heading_of_the_velocity() {
    let mut t = telemetry();
    let fc = hdr(1, 1);
    // Standing still: yaw 0, the level identity attitude.
    let Parsed::Vehicle(s) = t.handle(0, &fc, &local(0, 1.0, 2.0, -3.0, 0.0)) else {
        panic!()
    };
    assert_eq!((s.attitude_known, s.yaw_enu_rad), (0, 0.0));
    assert_eq!(s.q_enu_flu, [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(
        t.pose().unwrap().yaw_enu_rad,
        0.0,
        "a hold without attitude"
    );
    // Flying north at 3 m/s (NED vx): yaw pi/2 in ENU, kept once it stops.
    let Parsed::Vehicle(s) = t.handle(100 * MS, &fc, &local(100, 1.0, 2.0, -3.0, 3.0)) else {
        panic!()
    };
    assert!((s.yaw_enu_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    let Parsed::Vehicle(s) = t.handle(200 * MS, &fc, &local(200, 1.0, 2.0, -3.0, 0.0)) else {
        panic!()
    };
    assert!((s.yaw_enu_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert!((t.pose().unwrap().yaw_enu_rad - s.yaw_enu_rad).abs() < 1e-12);
    assert_eq!(t.counters.no_attitude_yet, 3);
    assert_eq!(t.counters.vehicle_states, 3);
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
        t.handle(10 * MS, &fc, &local(49_990, 0.0, 0.0, 0.0, 0.0)),
        Parsed::Nothing
    );
    assert_eq!(t.counters.reordered, 1);
    // Rebooted 5 s later: its clock restarts near 0; followed from the third sample.
    let published: Vec<bool> = (0..4u64)
        .map(|i| {
            let now = (5000 + 33 * i) * MS;
            let p = local(100 + 33 * i as u32, 0.0, 0.0, 0.0, 0.0);
            matches!(t.handle(now, &fc, &p), Parsed::Vehicle(_))
        })
        .collect();
    assert_eq!(published, [false, false, true, true]);
    assert_eq!((t.counters.behind_stream, t.counters.clock_resyncs), (2, 1));
}

#[test]
fn a_position_spoofed_5_s_ahead_is_refused_and_the_real_stream_goes_on_without_a_gap() {
    let mut t = telemetry();
    let fc = hdr(1, 1);
    t.handle(0, &fc, &attitude(0.0));
    let real = |i: u64| local(20_000 + 33 * i as u32, 1.0, 0.0, -5.0, 0.0);
    let mut published = 0;
    for i in 0..60u64 {
        let now = 1000 * MS + 33 * i * MS;
        if i == 30 {
            let spoof = local(20_000 + 33 * 30 + 5000, 0.0, 0.0, -15.0, 0.0);
            assert_eq!(t.handle(now, &fc, &spoof), Parsed::Nothing);
        }
        match t.handle(now + MS, &fc, &real(i)) {
            Parsed::Vehicle(s) => {
                assert_eq!(s.pos_enu_m, [0.0, 1.0, 5.0], "sample {i}");
                published += 1;
            }
            other => panic!("sample {i} dropped: {other:?}"),
        }
    }
    assert_eq!(published, 60);
    assert_eq!(t.counters.ahead_of_stream, 1);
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

fn follow_target(lat: i32, lon: i32, timestamp: u64, caps: u8) -> MavMessage {
    MavMessage::FOLLOW_TARGET(FOLLOW_TARGET_DATA {
        timestamp,
        lat,
        lon,
        alt: 488.5,
        vel: [1.0, -2.5, 0.5],
        position_cov: [3.0, 6.0, 0.0],
        est_capabilities: caps,
        ..Default::default()
    })
}

#[test]
fn follow_target_from_the_actor_becomes_a_fix_from_another_system_is_dropped() {
    let mut t = telemetry();
    let pos_vel = FOLLOW_TARGET_POS | FOLLOW_TARGET_VEL;
    let ft = follow_target(473_977_420, 85_455_940, 77_000, pos_vel);
    let Parsed::Actor(f) = t.handle(7, &hdr(42, 1), &ft) else {
        panic!()
    };
    assert!((f.lat_deg - 47.397742).abs() < 1e-9);
    assert!((f.lon_deg - 8.545594).abs() < 1e-9);
    assert!((f.alt_m - 488.5).abs() < 1e-6);
    assert_eq!(f.vel_enu_m_s, [-2.5, 1.0, -0.5]);
    assert_eq!((f.h_acc_m, f.v_acc_m), (3.0, 6.0));
    assert_eq!((f.t_module_ms, f.source_system), (77_000, 42));
    assert_eq!(t.handle(8, &hdr(9, 1), &ft), Parsed::Nothing);
    assert_eq!(t.counters.foreign_global_position, 1);
    // Position only: no velocity. No position capability: invalid.
    let only_pos = follow_target(473_977_420, 85_455_940, 77_100, FOLLOW_TARGET_POS);
    let Parsed::Actor(f) = t.handle(100 * MS, &hdr(42, 1), &only_pos) else {
        panic!()
    };
    assert!(f.vel_enu_m_s.iter().all(|v| v.is_nan()));
    let no_pos = follow_target(473_977_420, 85_455_940, 77_200, FOLLOW_TARGET_VEL);
    assert_eq!(t.handle(200 * MS, &hdr(42, 1), &no_pos), Parsed::Nothing);
    assert_eq!((t.counters.invalid, t.counters.actor_fixes), (1, 2));
}

#[test]
fn a_phantom_actor_fix_is_refused_by_the_gate_and_counted() {
    let mut t = telemetry();
    let a = hdr(42, 220);
    let at = |lat: i32, t_ms: u32| {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: t_ms,
            lat,
            lon: 85_455_940,
            alt: 488_500,
            ..Default::default()
        })
    };
    assert!(matches!(
        t.handle(1000 * MS, &a, &at(473_977_420, 5000)),
        Parsed::Actor(_)
    ));
    // 35 m north (1e-7 deg is 1.11 cm) 0.2 s later.
    let phantom = at(473_977_420 + 3_148, 5200);
    assert_eq!(t.handle(1200 * MS, &a, &phantom), Parsed::Nothing);
    assert_eq!(t.counters.actor_implausible, 1);
    assert!(matches!(
        t.handle(1400 * MS, &a, &at(473_977_420 + 10, 5400)),
        Parsed::Actor(_)
    ));
}

#[test]
fn foreign_systems_and_components_are_counted_and_dropped() {
    let mut t = telemetry();
    assert_eq!(
        t.handle(0, &hdr(7, 1), &heartbeat(0, true)),
        Parsed::Nothing
    );
    assert_eq!(
        t.handle(0, &hdr(1, 99), &heartbeat(0, true)),
        Parsed::Nothing
    );
    assert_eq!(t.counters.foreign, 2);
    // The vehicle's gimbal device is no foreigner: its HEARTBEAT is known, not needed.
    let unused = t.counters.unused;
    assert_eq!(
        t.handle(0, &hdr(1, 154), &heartbeat(0, true)),
        Parsed::Nothing
    );
    assert_eq!((t.counters.foreign, t.counters.unused), (2, unused + 1));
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

fn gimbal_status(q_enu_flu: UnitQuaternion<f64>, flags: GimbalDeviceFlags) -> MavMessage {
    let q = mavlink_conventions::frames::q_enu_flu_to_ned_frd(q_enu_flu);
    MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(GIMBAL_DEVICE_ATTITUDE_STATUS_DATA {
        q: mavlink_conventions::frames::q_to_wire(&q),
        flags,
        ..Default::default()
    })
}

#[test]
fn the_gimbal_s_attitude_is_the_camera_s_in_the_earth_frame() {
    let mut t = telemetry();
    let gimbal = hdr(1, mavlink_conventions::ids::COMP_GIMBAL);
    // Pitched 30 degrees down, looking north-east.
    let cam = UnitQuaternion::from_euler_angles(0.0, 30f64.to_radians(), 45f64.to_radians());
    let earth = GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME;
    let Parsed::Gimbal(g) = t.handle(5, &gimbal, &gimbal_status(cam, earth)) else {
        panic!("a gimbal state");
    };
    let [w, x, y, z] = g.q_enu_flu;
    let got = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    assert!(got.angle_to(&cam) < 1e-6, "{got:?}");
    assert_eq!(g.stamp.t_origin_ns, 5);
    // Relative to the vehicle's heading (yaw 0: straight ahead), pitched 30 degrees down, as
    // an FRD -> NED quaternion: unknown until the vehicle's attitude arrives, then looking
    // where the vehicle heads (north, NED yaw 0).
    let relative = GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME;
    let rel_ned = UnitQuaternion::from_euler_angles(0.0, -30f64.to_radians(), 0.0);
    let status = MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(GIMBAL_DEVICE_ATTITUDE_STATUS_DATA {
        q: mavlink_conventions::frames::q_to_wire(&rel_ned),
        flags: relative,
        ..Default::default()
    });
    assert_eq!(t.handle(6, &gimbal, &status), Parsed::Nothing);
    t.handle(7, &hdr(1, 1), &attitude(0.0));
    let Parsed::Gimbal(g) = t.handle(8, &gimbal, &status) else {
        panic!("a gimbal state");
    };
    let [w, x, y, z] = g.q_enu_flu;
    let axis = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)) * Vector3::x();
    let (s30, c30) = 30f64.to_radians().sin_cos();
    assert!(
        (axis - Vector3::new(0.0, c30, -s30)).norm() < 1e-6,
        "optical axis {axis:?}"
    );
}

//! Tests of the session on an explicit clock: cadence, mode requests, gimbal, waits.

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
    feed(s, now, custom_mode, true, (now / MS) as u32);
}

/// The armed vehicle's HEARTBEAT, ATTITUDE if `attitude`, and LOCAL_POSITION_NED at
/// (3, 4, -10) NED stamped `boot_ms`, received at `now`.
fn feed(s: &mut Session, now: u64, custom_mode: u32, attitude: bool, boot_ms: u32) -> LinkOutput {
    let mut out = LinkOutput::default();
    s.receive(now, &fc(), &px4_heartbeat(custom_mode), &mut out);
    if attitude {
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        s.receive(now, &fc(), &att, &mut out);
    }
    let pos = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: boot_ms,
        x: 3.0,
        y: 4.0,
        z: -10.0,
        ..Default::default()
    });
    s.receive(now, &fc(), &pos, &mut out);
    out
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
    // Not before `offboard_request_delay_s` of streaming (1.2 s), nor much after.
    let waited = AutopilotParams::default().offboard_request_delay_s * 1000.0;
    assert!(
        (t_req - first_sp) as f64 >= waited && ((t_req - first_sp) as f64) < waited + 100.0,
        "{t_req} vs {first_sp}"
    );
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
        MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE => {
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

fn px4_heartbeat(custom_mode: u32) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

#[test]
fn a_vehicle_without_attitude_is_flown_and_the_missing_attitude_is_said() {
    let params = AutopilotParams {
        gimbal_manager: false,
        ..Default::default()
    };
    let mut s = Session::new(&params, 0);
    let mut states = Vec::new();
    let mut sent = Vec::new();
    for t in (0..4000u64).step_by(10) {
        if t % 100 == 0 {
            let out = feed(&mut s, t * MS, 3 << 16, false, (t + 7000) as u32);
            states.extend(out.vehicle_states);
        }
        sent.extend(s.tick(t * MS));
    }
    assert_eq!(states.len(), 40);
    assert!(states.iter().all(|v| v.attitude_known == 0));
    let sps = setpoints(&sent);
    assert!(sps.len() > 100, "{} setpoints", sps.len());
    assert!(sps.iter().all(|sp| (sp.x, sp.y, sp.z) == (3.0, 4.0, -10.0)));
    assert!(sent.iter().any(
        |m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_DO_SET_MODE)
    ));
    let waiting = s.waiting().expect("waits for the attitude");
    assert!(
        waiting.contains("waiting for ATTITUDE: 21 LOCAL_POSITION_NED received, none yet"),
        "{waiting}"
    );
    let mut out = LinkOutput::default();
    let attitude = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
    s.receive(4000 * MS, &fc(), &attitude, &mut out);
    s.tick(4000 * MS);
    assert_eq!(s.waiting(), None);
}

#[test]
fn waits_name_the_missing_heartbeat_then_the_missing_position() {
    let params = AutopilotParams {
        gimbal_manager: false,
        ..Default::default()
    };
    let mut s = Session::new(&params, 0);
    for t in (0..3000u64).step_by(10) {
        s.tick(t * MS);
    }
    let w = s.waiting().unwrap();
    assert!(
        w.contains("no HEARTBEAT from the flight controller (system 1 component 1) yet"),
        "{w}"
    );
    for t in (3000..6000u64).step_by(10) {
        if t % 1000 == 0 {
            s.receive(
                t * MS,
                &fc(),
                &px4_heartbeat(3 << 16),
                &mut LinkOutput::default(),
            );
        }
        s.tick(t * MS);
    }
    let w = s.waiting().unwrap();
    assert!(
        w.starts_with("no setpoints: no vehicle position yet (3 heartbeats received"),
        "{w}"
    );
    assert!(setpoints(&s.tick(6000 * MS)).is_empty());
}

#[test]
fn a_starting_link_streams_on_the_first_telemetry_without_waiting_for_a_heartbeat() {
    let mut s = Session::new(&AutopilotParams::default(), 0);
    s.set_trajectory(&eastward(0, 101, 1));
    let mut out = LinkOutput::default();
    // Nothing heard: nothing sent but our own HEARTBEAT.
    assert!(setpoints(&s.tick(10 * MS)).is_empty());
    for t in (20..200).step_by(20) {
        let now = t * MS;
        let att = MavMessage::ATTITUDE(ATTITUDE_DATA::default());
        s.receive(now, &fc(), &att, &mut out);
        let pos = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: t as u32,
            z: -10.0,
            ..Default::default()
        });
        s.receive(now, &fc(), &pos, &mut out);
    }
    let sent: Vec<_> = (200..400)
        .step_by(10)
        .flat_map(|t| s.tick(t * MS))
        .collect();
    assert!(
        setpoints(&sent).len() >= 5,
        "telemetry from the flight controller is enough to stream (30 Hz over 0.2 s)"
    );
}

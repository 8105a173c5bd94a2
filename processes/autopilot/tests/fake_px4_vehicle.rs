//! The link against a peer nobody here wrote: a pymavlink fake PX4 (`fake_px4.py`) over UDP
//! on loopback. The link is driven in real time, as `main.rs` would drive it.

mod common;
use std::time::{Duration, Instant};

use autopilot::{AutopilotLink, AutopilotParams};
use common::hold_trajectory;
use serde_json::Value;
use shared_types::{monotonic_ns, GimbalCmd, Stamp, Trajectory};
use system_tests::{free_udp_port, require_python_module, PythonPeer};

/// Eastward at 1 m/s from ENU (20, 10, 5), starting now.
fn trajectory(t_start_ns: u64, seq: u64) -> Trajectory {
    let mut t = hold_trajectory([0.0; 3], 0.0, t_start_ns, seq);
    for i in 0..101 {
        t.pos_enu_m[i] = [20.0 + 0.1 * i as f64, 10.0, 5.0];
        t.vel_enu_m_s[i] = [1.0, 0.0, 0.0];
    }
    t
}

/// The link on a fresh `udpin` port with default params, and `fake_px4.py` sending to it.
fn link_and_fake_px4(args: &[&str]) -> (AutopilotParams, AutopilotLink, PythonPeer) {
    require_python_module("pymavlink");
    let port = free_udp_port();
    let params = AutopilotParams {
        connection: format!("udpin:127.0.0.1:{port}"),
        ..Default::default()
    };
    let link = AutopilotLink::open(&params).expect("link opens");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fake_px4.py");
    let port_arg = port.to_string();
    let peer = PythonPeer::spawn(script, &[&["--port", port_arg.as_str()][..], args].concat());
    (params, link, peer)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn link_streams_setpoints_requests_offboard_and_holds_when_the_plan_stops_against_pymavlink_px4() {
    let (params, mut link, mut peer) = link_and_fake_px4(&["--duration", "8"]);

    // Feed a fresh plan every 200 ms for 3 s after the first vehicle state, then stop.
    let deadline = Instant::now() + Duration::from_secs(40);
    let mut first_state_ns = None;
    let mut last_plan_start_ns = 0;
    let mut seq = 0;
    let mut states = 0;
    let status = loop {
        let now = monotonic_ns();
        let feeding = first_state_ns.is_none_or(|t0| now - t0 < 3_000_000_000);
        let plan = (feeding && now - last_plan_start_ns >= 200_000_000).then(|| {
            seq += 1;
            last_plan_start_ns = now;
            trajectory(now, seq)
        });
        let gimbal = GimbalCmd {
            stamp: Stamp {
                seq,
                t_origin_ns: now,
                t_publish_ns: now,
            },
            yaw_rate_rad_s: 0.3,
            pitch_rate_rad_s: -0.05,
            hold: 0,
            _pad: [0; 7],
        };
        let out = link.tick(now, plan.as_ref(), Some(&gimbal));
        states += out.vehicle_states.len();
        if first_state_ns.is_none() && !out.vehicle_states.is_empty() {
            first_state_ns = Some(now);
        }
        if let Some(status) = peer.child.try_wait().unwrap() {
            break status;
        }
        if Instant::now() > deadline {
            panic!("fake vehicle did not finish in time");
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let stdout = peer.output();
    assert!(
        status.success(),
        "fake vehicle failed (its stderr is above)"
    );
    let r: Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    let counters = link.counters();
    eprintln!("link counters: {counters:?}");
    assert!(states > 50, "vehicle states published: {states}");

    // HEARTBEATs from us: an onboard controller, 1 Hz.
    let hbs = r["heartbeats_from_link"].as_array().unwrap();
    assert!(hbs.len() >= 7, "{} heartbeats", hbs.len());
    assert!(
        hbs.iter().all(|h| h["type"] == 18 && h["autopilot"] == 8),
        "{hbs:?}"
    );

    // Setpoint stream: >= 20 Hz (configured 30), no gap PX4 would call a loss.
    let rate = f(&r["setpoint_rate_hz"]);
    eprintln!(
        "measured setpoint rate: {rate:.2} Hz (arrival {:.2} Hz), max gap {} s",
        f(&r["setpoint_arrival_rate_hz"]),
        r["setpoint_max_gap_s"]
    );
    assert!((20.0..33.0).contains(&rate), "{rate} Hz");
    assert!(f(&r["setpoint_max_gap_s"]) < 0.2);
    let sps = r["setpoints"].as_array().unwrap();
    assert!(sps
        .iter()
        .all(|s| s["frame"] == 1 && s["target"] == serde_json::json!([1, 1])));

    // OFFBOARD asked for after more than 1 s of streaming; the refusal retried; accepted.
    let reqs = r["mode_requests"].as_array().unwrap();
    let after = f(&r["first_mode_request_after_first_setpoint_s"]);
    assert!(after > 1.0, "requested {after} s after the first setpoint");
    for q in reqs {
        assert_eq!(
            (f(&q["param1"]), f(&q["param2"]), f(&q["param3"])),
            (1.0, 6.0, 0.0)
        );
    }
    let acks = r["acks_sent"].as_array().unwrap();
    let mode_acks: Vec<_> = acks.iter().filter(|a| a["command"] == 176).collect();
    assert_eq!(mode_acks[0]["result"], 1, "first refused (temporarily)");
    assert_eq!(mode_acks[1]["result"], 0, "then accepted");
    let retry_gap = (f(&reqs[1]["link_ms"]) - f(&reqs[0]["link_ms"])) / 1000.0;
    assert!(
        (0.45..1.0).contains(&retry_gap),
        "retried after {retry_gap} s"
    );
    assert_eq!(reqs[1]["confirmation"], 1, "a retransmission");

    // The failsafe is noticed and OFFBOARD asked for again after streaming for the delay.
    let failsafe_t = f(&r["failsafe_t"]);
    let again = reqs.iter().map(|q| f(&q["t"])).find(|t| *t > failsafe_t);
    let again = again.expect("offboard requested again after the failsafe") - failsafe_t;
    assert!(
        again > 1.0 && again < 2.5,
        "re-requested {again} s after the failsafe"
    );
    assert_eq!(counters.offboard_lost, 1);
    assert!(counters.offboard_entered >= 2);

    // Trajectory setpoints while the plan is fresh, holds at the vehicle's position after
    // (dated by their time_boot_ms, on the link's clock).
    let last_plan_s = (last_plan_start_ns - link.session().boot_ns()) as f64 * 1e-9;
    let max_age = params.max_trajectory_age_s;
    let (mut tracked, mut held) = (0, 0);
    for s in sps {
        let t = f(&s["ms"]) / 1000.0;
        if t < last_plan_s + max_age - 0.05 {
            assert_eq!(
                s["mask"], 0x0800,
                "pos+vel+acc+yaw while flying the plan: {s}"
            );
            assert!(
                (f(&s["x"]) - 10.0).abs() < 1e-3,
                "north = ENU y of the plan: {s}"
            );
            assert!(f(&s["y"]) >= 20.0 && f(&s["y"]) < 21.0, "east, moving: {s}");
            assert!((f(&s["z"]) + 5.0).abs() < 1e-3);
            assert!((f(&s["vy"]) - 1.0).abs() < 1e-6, "1 m/s east: {s}");
            tracked += 1;
        } else if t > last_plan_s + max_age + 0.05 {
            assert_eq!(s["mask"], 2496, "hold: position + zero velocity: {s}");
            let pos = &r["vehicle_position_ned"];
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                assert!(
                    (f(&s[axis]) - f(&pos[k])).abs() < 1e-3,
                    "held where the vehicle is: {s}"
                );
            }
            assert_eq!((f(&s["vx"]), f(&s["vy"]), f(&s["vz"])), (0.0, 0.0, 0.0));
            held += 1;
        }
    }
    assert!(tracked > 30 && held > 30, "{tracked} tracked, {held} held");

    // Gimbal: control claimed for us, then our rates (yaw positive right), angles unused.
    let cfg = &r["gimbal_configure"][0];
    assert_eq!((f(&cfg["sysid"]), f(&cfg["compid"])), (1.0, 191.0));
    let rates = r["gimbal_rates"].as_array().unwrap();
    assert!(rates.len() > 50, "{} gimbal messages", rates.len());
    let last = rates.last().unwrap();
    assert!((f(&last["yaw_rate"]) - 0.3).abs() < 1e-6);
    assert!((f(&last["pitch_rate"]) + 0.05).abs() < 1e-6);
    assert!(
        last["pitch"].is_null() && last["yaw"].is_null(),
        "NaN angles: {last}"
    );
}

#[test]
fn without_attitude_the_link_still_publishes_states_streams_setpoints_and_says_what_is_missing() {
    let (_, mut link, mut peer) = link_and_fake_px4(&["--duration", "4", "--no-attitude"]);
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut states = Vec::new();
    let mut waits = Vec::new();
    let status = loop {
        let out = link.tick(monotonic_ns(), None, None);
        states.extend(out.vehicle_states);
        if let Some(w) = link.session().waiting() {
            if waits.last() != Some(&w) {
                waits.push(w);
            }
        }
        if let Some(status) = peer.child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "fake_px4.py did not finish");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(status.success());
    let r: Value = serde_json::from_str(peer.output().trim()).unwrap();
    let setpoints = r["setpoints"].as_array().unwrap().len();
    eprintln!(
        "{} states, {setpoints} setpoints, waits said: {waits:?}",
        states.len()
    );
    assert!(states.len() > 40, "{} vehicle states", states.len());
    assert!(states.iter().all(|s| s.attitude_known == 0));
    // The position is right even without an attitude (NED (3, 4, -10) -> ENU (4, 3, 10)).
    assert_eq!(states[0].pos_enu_m, [4.0, 3.0, 10.0]);
    assert!(setpoints > 60, "{setpoints} setpoints reached the vehicle");
    assert!(
        waits.iter().any(|w| w.contains("ATTITUDE")),
        "the link never said that ATTITUDE is missing: {waits:?}"
    );
    assert!(link.counters().rx.no_attitude_yet > 40);
}

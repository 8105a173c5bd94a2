//! The autopilot process against a flight controller no one here wrote the protocol of: a
//! pymavlink fake PX4 vehicle. Trajectories come over the bus from this test, as the planner's
//! would; vehicle states go back over the bus.

use harness::Bus;
use serde_json::Value;
use shared_types::{monotonic_ns, ActorFix, Message, Trajectory, VehicleState};
use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::*;

/// A plan from the vehicle's position eastward at 1 m/s, starting now.
fn plan(now: u64) -> Trajectory {
    let mut t = Trajectory::zeroed();
    t.t_start_ns = now;
    t.dt_s = 0.1;
    t.n = 101;
    for i in 0..101 {
        // The fake sits at NED (3, 4, -10) = ENU (4, 3, 10).
        t.pos_enu_m[i] = [4.0 + 0.1 * i as f64, 3.0, 10.0];
        t.vel_enu_m_s[i] = [1.0, 0.0, 0.0];
        t.yaw_enu_rad[i] = 0.0;
    }
    t
}

#[test]
fn autopilot_process_streams_px4_setpoints_requests_offboard_holds_when_plans_stop_and_forwards_the_vehicle_to_a_gcs(
) {
    let pymavlink = Command::new("python3")
        .args(["-c", "import pymavlink"])
        .status();
    assert!(
        pymavlink.is_ok_and(|s| s.success()),
        "python3 with pymavlink is required (bash .ci/setup installs it)"
    );
    let port = free_udp_port();
    let gcs_port = free_udp_port();
    let cfg = TestConfig::new(
        "autopilot",
        &format!("[external]\noutputs = [\"trajectory\"]\n\n[autopilot]\noutputs = [\"vehicle_state\", \"actor_fix\"]\ninputs.trajectory = {{}}\nrate_hz = 100.0\n[autopilot.params]\nconnection = \"udpin:127.0.0.1:{port}\"\ngcs = \"udpout:127.0.0.1:{gcs_port}\"\ngcs_follow_me = true\nactor_gps_system_id = 255\n"),
    );
    // QGroundControl's place: a pymavlink GCS on the forwarding endpoint.
    let gcs = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/gcs_listener.py"
        ))
        .args([
            "--port",
            &gcs_port.to_string(),
            "--seconds",
            "4",
            "--timeout",
            "30",
        ])
        // And QGroundControl's Follow Me, answering on the same socket.
        .args(["--follow-me", "47.3977,8.5456"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3 starts");
    let bus = Bus::open(&cfg.domain, "autopilot_test").unwrap();
    let trajectories = bus.publisher::<Trajectory>().unwrap();
    let states = bus.subscriber::<VehicleState>(8).unwrap();
    let fixes = bus.subscriber::<ActorFix>(8).unwrap();
    let _link = Proc::spawn(
        &bin("cinepilot-autopilot"),
        &["--config", cfg.path.to_str().unwrap()],
    );
    std::thread::sleep(Duration::from_millis(300));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../processes/autopilot/tests/fake_px4.py"
    );
    let mut vehicle = Command::new("python3")
        .arg(script)
        .args(["--port", &port.to_string(), "--duration", "7"])
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3 starts");
    let mut out = vehicle.stdout.take().unwrap();
    let report = std::thread::spawn(move || {
        let mut s = String::new();
        out.read_to_string(&mut s).map(|_| s)
    });

    // Publish a fresh plan every 200 ms for 3 s after the first vehicle state, then stop.
    let end = Instant::now() + Duration::from_secs(40);
    let mut first_state: Option<Instant> = None;
    let mut last_state = None;
    let mut last_plan = Instant::now() - Duration::from_secs(1);
    let mut follow_me = Vec::new();
    let status = loop {
        fixes.take_each(|f| follow_me.push(*f));
        if let Some(s) = states.take_latest() {
            first_state.get_or_insert_with(Instant::now);
            last_state = Some(s);
        }
        let feeding = first_state.is_none_or(|t| t.elapsed() < Duration::from_secs(3));
        if feeding && last_plan.elapsed() >= Duration::from_millis(200) {
            last_plan = Instant::now();
            let now = monotonic_ns();
            trajectories.send(plan(now), now).unwrap();
        }
        if let Some(status) = vehicle.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < end, "fake vehicle did not finish in time");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(
        status.success(),
        "fake vehicle failed (its stderr is above)"
    );
    let gcs = gcs.wait_with_output().expect("the GCS listener ends");
    let gcs: Value = serde_json::from_slice(&gcs.stdout).expect("the GCS listener's report");
    eprintln!("GCS saw: {gcs}");
    let rate = |key: &str| gcs["rates_hz"][key].as_f64().unwrap_or(0.0);
    // The fake PX4 sends HEARTBEAT at 1 Hz and LOCAL_POSITION_NED at 20 Hz, as system 1.1.
    assert!(rate("HEARTBEAT@1.1") >= 0.7, "GCS saw: {gcs}");
    assert!(rate("LOCAL_POSITION_NED@1.1") >= 15.0, "GCS saw: {gcs}");
    assert!(
        gcs["counts"]
            .as_object()
            .unwrap()
            .keys()
            .all(|k| k.ends_with("@1.1")),
        "only the flight controller's messages are forwarded: {gcs}"
    );
    // QGroundControl's Follow Me, sent back on the GCS socket, is the actor.
    assert!(
        follow_me.len() >= 5,
        "{} Follow Me fixes on the bus",
        follow_me.len()
    );
    let f = follow_me.last().unwrap();
    assert!(
        (f.lat_deg - 47.3977).abs() < 1e-6 && (f.lon_deg - 8.5456).abs() < 1e-6,
        "{f:?}"
    );
    let text = report.join().unwrap().unwrap();
    let r: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));

    let s = last_state.expect("vehicle states reach the bus");
    assert!(
        (s.pos_enu_m[0] - 4.0).abs() < 1e-3
            && (s.pos_enu_m[1] - 3.0).abs() < 1e-3
            && (s.pos_enu_m[2] - 10.0).abs() < 1e-3,
        "NED (3, 4, -10) is ENU (4, 3, 10): {:?}",
        s.pos_enu_m
    );
    assert!(
        r["heartbeats_from_link"].as_array().unwrap().len() >= 5,
        "our HEARTBEATs"
    );
    let rate = r["setpoint_rate_hz"].as_f64().unwrap();
    assert!(rate >= 20.0, "setpoint stream {rate} Hz");
    let after = r["first_mode_request_after_first_setpoint_s"]
        .as_f64()
        .expect("OFFBOARD requested");
    assert!(
        after > 1.0,
        "OFFBOARD requested {after} s after the first setpoint"
    );
    let sps = r["setpoints"].as_array().unwrap();
    assert!(
        sps.iter().any(|s| s["mask"] == 0x0800),
        "trajectory setpoints with the PX4 mask (yaw rate ignored)"
    );
    let last = sps.last().unwrap();
    assert_eq!(last["mask"], 2496, "after the plans stop, a hold: {last}");
    assert_eq!(
        (last["x"].as_f64().unwrap(), last["y"].as_f64().unwrap()),
        (3.0, 4.0),
        "held where the vehicle is"
    );
}

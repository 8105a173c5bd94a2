//! The simulator's MAVLink server flown by a client nobody here wrote: MAVSDK (the `mavsdk`
//! PyPI package, its native library), over UDP on loopback.

mod support;

use std::process::Command;

use support::{free_udp_port, RunningServer};

fn require_mavsdk() {
    let ok = Command::new("python3")
        .args(["-c", "import mavsdk; from mavsdk import Mavsdk"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    assert!(
        ok,
        "python3 with MAVSDK >= 4 (PyPI `mavsdk`) is required for this test (install with \
         `bash .ci/setup` or `python3 -m pip install mavsdk`)"
    );
}

#[test]
fn mavsdk_arms_takes_off_and_flies_offboard_to_a_point() {
    require_mavsdk();
    // MAVSDK listens on its port; the server sends there from the start (udpout).
    let mavsdk_port = free_udp_port();
    let server = RunningServer::start(mavsdk_port);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mavsdk_flight.py");
    let out = Command::new("timeout")
        .args([
            "55",
            "python3",
            script,
            "--port",
            &mavsdk_port.to_string(),
            "--timeout",
            "45",
        ])
        .output()
        .expect("python3 starts");
    let server = server.stop();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!(
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
            .lines()
            .rev()
            .take(30)
            .collect::<Vec<_>>()
            .join("\n")
    );
    eprintln!("server counters: {:?}", server.counters());
    let report: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap_or(""))
        .unwrap_or_else(|e| panic!("no report ({e}); exit {:?}", out.status));
    assert_eq!(
        report["ok"], true,
        "MAVSDK flight failed: {}",
        report["error"]
    );
    let health = &report["health"];
    for check in [
        "is_global_position_ok",
        "is_home_position_ok",
        "is_local_position_ok",
        "is_armable",
    ] {
        assert_eq!(health[check], true, "MAVSDK health {check}: {health}");
    }
    // The sim agrees: ENU (3, 5, 4) is NED (5, 3, -4).
    let p = server.sim().vehicle().state().pos_enu_m;
    assert!(
        (p.x - 3.0).abs() < 0.5 && (p.y - 5.0).abs() < 0.5 && (p.z - 4.0).abs() < 0.5,
        "{p:?}"
    );
    assert!(server.counters().setpoints_accepted > 20);
}

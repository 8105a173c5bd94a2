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
fn mavsdk_sets_params_starts_offboard_after_half_a_second_repositions_and_returns_home() {
    require_mavsdk();
    // MAVSDK listens on its port; the server sends there from the start (udpout).
    let mavsdk_port = free_udp_port();
    let server = RunningServer::start(mavsdk_port);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/mavsdk_flight.py");
    let out = Command::new("timeout")
        .args([
            "85",
            "python3",
            script,
            "--port",
            &mavsdk_port.to_string(),
            "--timeout",
            "75",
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
    // The offboard target, NED (5, 3, -4).
    let f = &report["final_ned"];
    let near = |v: &serde_json::Value, i: usize, x: f64| (v[i].as_f64().unwrap() - x).abs() < 0.5;
    assert!(
        near(f, 0, 5.0) && near(f, 1, 3.0) && near(f, 2, -4.0),
        "{f}"
    );
    assert!(server.counters().setpoints_accepted > 20);
    // PARAM_SET honoured, and refused (value kept) out of range.
    assert_eq!(report["rtl_return_alt"], 6.0, "{report}");
    assert_eq!(report["rtl_return_alt_after_bad_set"], 6.0, "{report}");
    assert!(
        report["bad_param_set"]
            .as_str()
            .unwrap()
            .starts_with("refused"),
        "{report}"
    );
    assert_eq!(report["mission_items"], 0);
    // DO_REPOSITION flown: 4 m further north of where the drone arrived (the script's goto is
    // relative to its position then, which is within the arrival tolerance of the target, not
    // on it).
    let north = f[0].as_f64().unwrap() + 4.0;
    assert!(near(&report["reposition_ned"], 0, north), "{report}");
    // RTL: climbed to RTL_RETURN_ALT, landed at home, disarmed; the sim agrees.
    assert!(
        report["rtl_max_height_m"].as_f64().unwrap() > 5.5,
        "{report}"
    );
    let p = server.sim().vehicle().state().pos_enu_m;
    assert!(p.xy().norm() < 1.0 && p.z < 0.3, "{p:?}");
    assert!(!server.sim().modes().armed());
}

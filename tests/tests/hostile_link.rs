//! `cinepilot sim` under attack: while the default scenario flies (both links signed, as
//! `cinepilot sim` flies by default), a hostile pymavlink process on the same machine
//! (`hostile_link.py`) floods the autopilot link's port with garbage, HEARTBEATs and
//! positions claiming to be the flight controller, and phantom actor fixes 35 m away
//! (unsigned, wrong key, MAVLink 1, GLOBAL_POSITION_INT and FOLLOW_TARGET). Nothing the flight
//! report measures may change: no collision, the actor in view, the drone on the shot.

use serde_json::Value;
use std::path::Path;
use std::time::{Duration, Instant};
use system_tests::*;

/// The link's UDP port, from the configuration `cinepilot sim` writes before it starts.
fn link_port(out: &Path, deadline: Instant) -> u16 {
    loop {
        if let Ok(text) = std::fs::read_to_string(out.join("config.toml")) {
            if let Some(port) = text
                .lines()
                .find_map(|l| l.trim().strip_prefix("connection = \"udpin:127.0.0.1:"))
                .and_then(|rest| rest.trim_end_matches('"').parse().ok())
            {
                return port;
            }
        }
        assert!(
            Instant::now() < deadline,
            "no config.toml with the link's port"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn f(v: &Value, path: &str) -> f64 {
    report_number(v, path)
}

#[test]
fn a_hostile_process_flooding_the_link_changes_nothing_the_flight_report_measures() {
    require_python_module("pymavlink");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let mut sim = Proc::spawn(
        &bin("cinepilot"),
        &["sim", "--out", &out, "--duration", "45", "--no-video"],
    );
    let start = Instant::now();
    let port = link_port(dir.path(), start + Duration::from_secs(60));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/hostile_link.py");
    let port_arg = port.to_string();
    let mut hostile = PythonPeer::spawn(
        script,
        &["--port", &port_arg, "--duration", "40", "--rate", "2000"],
    );
    let status = loop {
        if let Ok(Some(status)) = sim.child.try_wait() {
            break status;
        }
        assert!(
            start.elapsed() < Duration::from_secs(200),
            "cinepilot sim did not finish"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    hostile.child.wait().expect("hostile process ran");
    let sent: Value = serde_json::from_str(hostile.output().trim()).unwrap_or(Value::Null);
    std::thread::sleep(Duration::from_millis(200));
    let lines = sim.seen.lock().unwrap().clone();
    assert!(status.success(), "cinepilot sim failed: {lines:#?}");
    eprintln!("the hostile process sent {sent}");
    let total: f64 = sent
        .as_object()
        .expect("a report")
        .values()
        .map(|v| v.as_f64().unwrap())
        .sum();
    assert!(total > 40_000.0, "the attack hardly ran: {sent}");

    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("report.json")).unwrap())
            .unwrap();
    let score = &report["score"];
    eprintln!(
        "under attack: collisions {}, clearance {:.2} m, visible {:.1} %, median distance to the shot {:.2} m",
        score["collisions"],
        f(score, "min_clearance_m"),
        100.0 * f(score, "visibility"),
        f(score, "distance_to_shot_m.median")
    );
    assert_eq!(f(score, "collisions"), 0.0, "{score:#}");
    assert_eq!(f(&report, "whole_flight.collisions"), 0.0);
    assert!(f(score, "min_clearance_m") > 0.5, "{score:#}");
    assert!(f(score, "visibility") >= 0.95, "{score:#}");
    // A quiet flight of this scenario keeps a median of about 3.5 m (a phantom actor 35 m away
    // or a spoofed climb would move it by tens of metres).
    assert!(f(score, "distance_to_shot_m.median") < 5.0, "{score:#}");

    // The link saw the attack, refused it, and never moved its lock.
    let log = std::fs::read_to_string(dir.path().join("logs/autopilot.log")).unwrap();
    assert!(
        !log.contains("moved to a new address"),
        "the lock moved:\n{log}"
    );
    // The harness's counters line (every 10 s when they changed, and at exit): `gate.garbage=N(+d)`.
    let gate = log
        .lines()
        .rfind(|l| l.contains("counters") && l.contains("gate.datagrams="))
        .expect("the link logged its gate counters");
    let count = |key: &str| counter_in_line(gate, &format!("gate.{key}")).unwrap_or(0);
    eprintln!("{gate}");
    assert!(count("garbage") > 10_000, "{gate}");
    assert!(
        count("unsigned") + count("bad_signature") > 10_000,
        "{gate}"
    );
    assert!(count("mavlink1") > 1_000, "{gate}");
}

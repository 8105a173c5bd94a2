//! The link's security against peers nobody here wrote: a signed pymavlink PX4 and actor GPS
//! module (`signed_px4.py`), and an attacker on other ports of the same machine sending
//! phantom actor fixes (wrong key, unsigned, MAVLink 1, replayed), spoofed vehicle positions
//! and a garbage flood. The link runs in this process, driven in real time as `main.rs` drives
//! it.

use std::os::unix::fs::PermissionsExt;
use std::time::{Duration, Instant};

use autopilot::{AutopilotLink, AutopilotParams, SigningParams};
use serde_json::Value;
use shared_types::monotonic_ns;
use system_tests::{free_udp_port, require_python_module, PythonPeer};

fn write_key(dir: &std::path::Path, name: &str) -> (std::path::PathBuf, String) {
    let path = dir.join(name);
    let key = mavlink_conventions::keyfile::write_new_key(&path).unwrap();
    let hex: String = key.as_bytes().iter().map(|b| format!("{b:02x}")).collect();
    assert_eq!(
        std::fs::metadata(&path).unwrap().permissions().mode() & 0o777,
        0o600
    );
    (path, hex)
}

/// CPU time of this process so far [s] (user + system, all threads).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .unwrap()
        .1
        .split_whitespace()
        .collect();
    let ticks: f64 = fields[11].parse::<f64>().unwrap() + fields[12].parse::<f64>().unwrap();
    ticks / 100.0
}

/// Resident memory of this process [MiB].
fn rss_mib() -> f64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: f64 = statm.split_whitespace().nth(1).unwrap().parse().unwrap();
    pages * 4096.0 / (1024.0 * 1024.0)
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn signed_link_flies_with_signed_peers_and_ignores_forged_replayed_spoofed_and_flooded_traffic() {
    require_python_module("pymavlink");
    let dir = tempfile::tempdir().unwrap();
    let (fc_key, fc_hex) = write_key(dir.path(), "fc.key");
    let (actor_key, actor_hex) = write_key(dir.path(), "actor.key");
    let port = free_udp_port();
    let params = AutopilotParams {
        connection: format!("udpin:127.0.0.1:{port}"),
        signing: SigningParams {
            key_file: Some(fc_key.clone()),
            require: true,
            ..Default::default()
        },
        actor_signing: SigningParams {
            key_file: Some(actor_key),
            require: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut link = AutopilotLink::open(&params).expect("link opens");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/signed_px4.py");
    let port_arg = port.to_string();
    let args = ["--port", &port_arg, "--duration", "13"];
    let keys = ["--key", &fc_hex, "--actor-key", &actor_hex];
    let mut peer = PythonPeer::spawn(script, &[&args[..], &keys[..]].concat());

    let deadline = Instant::now() + Duration::from_secs(40);
    let mut fixes = Vec::new();
    let mut state_times = Vec::new();
    let mut max_up_m: f64 = f64::MIN;
    // (t, cpu, rss) samples to find the flood window's cost afterwards.
    let mut usage = Vec::new();
    let status = loop {
        let now = monotonic_ns();
        let out = link.tick(now, None, None);
        for s in &out.vehicle_states {
            state_times.push(now as f64 * 1e-9);
            max_up_m = max_up_m.max(s.pos_enu_m[2]);
        }
        fixes.extend(out.actor_fixes);
        if usage
            .last()
            .is_none_or(|&(t, _, _)| now as f64 * 1e-9 - t > 0.25)
        {
            usage.push((now as f64 * 1e-9, cpu_s(), rss_mib()));
        }
        if let Some(status) = peer.child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "pymavlink peers did not finish");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success(), "signed_px4.py failed: {status}");
    let report: Value = serde_json::from_str(peer.output().trim()).expect("one JSON report");
    let counters = link.counters();
    let gate = link.transport_counters().gate;
    eprintln!("report: {}", {
        let mut r = report.clone();
        r["setpoints"] = Value::from(r["setpoints"].as_array().unwrap().len());
        r["setpoint_z"] = Value::Null;
        r
    });
    eprintln!("link: {counters:?}\ngate: {gate:?}");

    // The signed peers: pymavlink accepted our signatures, we accepted theirs.
    let sig = &report["fc_signatures"];
    assert_eq!(f(&sig["bad"]), 0.0, "pymavlink found bad signatures: {sig}");
    assert!(f(&sig["good"]) > 300.0, "{sig}");
    assert!(report["offboard_t"].is_number(), "never asked for OFFBOARD");
    assert_eq!(counters.offboard_lost, 0, "OFFBOARD lost");
    assert!(counters.offboard_entered >= 1);
    let sent = f(&report["actor_fixes_sent"]);
    assert!(
        fixes.len() as f64 >= sent - 2.0,
        "{} of {sent} real fixes published",
        fixes.len()
    );
    for fix in &fixes {
        assert!(
            (fix.lat_deg - 47.397742).abs() < 1e-6,
            "a phantom fix was published: {fix:?}"
        );
    }

    // Every attack counted by its reason, none published.
    let n = f(&report["attacks_sent"]["wrong_key"]) as u64;
    assert!(gate.bad_signature >= 2 * n, "{gate:?}");
    assert!(gate.unsigned >= n, "{gate:?}");
    assert!(gate.mavlink1 >= n, "{gate:?}");
    assert!(gate.replayed >= n, "{gate:?}");
    assert!(
        max_up_m < 10.5,
        "a spoofed position reached vehicle_state: {max_up_m} m up"
    );

    // The flood: setpoints kept their rate at the real peer, the link stayed cheap.
    let flood = report["flood_window"].as_array().expect("flood ran");
    let (t0, t1) = (f(&flood[0]), f(&flood[1]));
    let flood_sent = f(&report["flood_sent"]);
    assert!(
        flood_sent / (t1 - t0) > 4000.0,
        "the attacker managed only {:.0}/s",
        flood_sent / (t1 - t0)
    );
    assert!(gate.garbage as f64 >= 0.4 * flood_sent, "{gate:?}");
    let setpoints: Vec<f64> = report["setpoints"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let in_flood = setpoints.iter().filter(|&&t| t >= t0 && t < t1).count();
    let rate = in_flood as f64 / (t1 - t0);
    assert!(rate >= 29.0, "setpoints during the flood: {rate:.1} Hz");
    let in_window = |&&(t, _, _): &&(f64, f64, f64)| t >= t0 && t <= t1;
    let window: Vec<_> = usage.iter().filter(in_window).collect();
    let (first, last) = (window.first().unwrap(), window.last().unwrap());
    let cores = (last.1 - first.1) / (last.0 - first.0);
    assert!(
        cores < 1.0,
        "the link used {cores:.2} cores during the flood"
    );
    assert!(
        last.2 - first.2 < 16.0,
        "memory grew {:.1} MiB during the flood",
        last.2 - first.2
    );
    // Vehicle states kept coming through the spoofs and the flood (30 Hz: no gap > 0.15 s).
    let worst_gap = state_times
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(0.0, f64::max);
    assert!(worst_gap < 0.15, "vehicle_state gap of {worst_gap:.2} s");
    eprintln!(
        "flood {:.0}/s: setpoints {rate:.1} Hz, link {cores:.2} cores, rss {:.1} -> {:.1} MiB, worst state gap {worst_gap:.3} s",
        flood_sent / (t1 - t0),
        first.2,
        last.2
    );
    // The timestamp was kept for the next start.
    let stamp = std::fs::read_to_string(format!("{}.timestamp", fc_key.display())).unwrap();
    assert!(stamp.trim().parse::<u64>().unwrap() > 0);
}

//! The command-line tools a user watches the system with.

use harness::Bus;
use shared_types::{Message, VehicleState};
use std::time::Duration;
use system_tests::*;

#[test]
fn echo_prints_each_message_with_its_sequence_and_content() {
    let cfg = TestConfig::new("echo", "");
    let echo = Proc::spawn(
        &bin("cinepilot"),
        &[
            "echo",
            "vehicle_state",
            "--config",
            cfg.path.to_str().unwrap(),
            "--count",
            "3",
            "--timeout",
            "10",
        ],
    );
    let bus = Bus::open(&cfg.domain, "echo_test").unwrap();
    let publisher = bus.publisher::<VehicleState>().unwrap();
    let mut msg = VehicleState::zeroed();
    msg.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
    msg.pos_enu_m = [1.5, 2.5, 3.5];
    let line = eventually(Duration::from_secs(10), || {
        publisher.send(msg, 42).unwrap();
        echo.lines.recv_timeout(Duration::from_millis(50)).ok()
    })
    .expect("echo prints what arrives");
    assert!(line.starts_with("vehicle_state seq="), "{line}");
    assert!(
        line.contains("t_origin_ns=42") && line.contains("pos_enu_m: [1.5, 2.5, 3.5]"),
        "{line}"
    );
}

#[test]
fn bench_ipc_reports_every_case_a_verdict_per_target_and_a_machine_readable_last_line() {
    // A short run: the figures are not checked (timing is the machine's), the structure is.
    let child = std::process::Command::new(bin("cinepilot"))
        .args([
            "bench",
            "ipc",
            "--seconds",
            "0.5",
            "--max-rate-messages",
            "200",
            "--socket-messages",
            "100",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let domain = format!("cinepilot_bench_{pid}");
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let context = format!("{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let last = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(last).expect("last line is JSON");
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 12, "3 sizes x 2 pacings x 2 transports");
    for r in rows {
        assert!(r["count"].as_u64().unwrap() >= 15, "{r}");
        assert!(r["p99_us"].as_f64().unwrap() > 0.0, "{r}");
    }
    // One PASS/FAIL line per target, the same verdicts in the JSON, exit 1 exactly on a FAIL.
    let verdict_lines: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("PASS ") || l.starts_with("FAIL "))
        .collect();
    assert_eq!(verdict_lines.len(), 2, "{context}");
    assert!(verdict_lines[0].contains("iceoryx2 p99"), "{context}");
    assert!(verdict_lines[1].contains("unix-socket p50"), "{context}");
    let verdicts = v["verdicts"].as_array().unwrap();
    assert_eq!(verdicts.len(), 2, "{last}");
    let all_pass = verdicts.iter().all(|x| x["pass"].as_bool().unwrap());
    assert_eq!(v["pass"].as_bool(), Some(all_pass), "{last}");
    assert_eq!(
        out.status.code(),
        Some(if all_pass { 0 } else { 1 }),
        "{context}"
    );
    assert!(stdout.contains("real time: sender "), "{context}");
    assert_eq!(v["probe"].as_array().unwrap().len(), 3, "{last}");
    // The bench's private domain and socket are gone.
    assert_eq!(ipc_files(&domain), 0, "files of {domain} left behind");
    let socket = std::env::temp_dir().join(format!("cinepilot-bench-{pid}.sock"));
    assert!(!socket.exists(), "{} left behind", socket.display());
}

#[test]
fn systemd_units_are_generated_for_each_enabled_process_from_the_config() {
    let cfg = TestConfig::new(
        "systemd",
        "[launcher]\nrestart_initial_ms = 250\n\n[camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.rt]\npriority = 50\n\n[probe]\nenabled = false\n",
    );
    let out = cfg.file("units");
    let status = std::process::Command::new(bin("cinepilot"))
        .args([
            "systemd",
            "--config",
            cfg.path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--user",
            "pilot",
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let camera = std::fs::read_to_string(out.join("cinepilot-camera.service")).unwrap();
    let config = std::fs::canonicalize(&cfg.path).unwrap();
    assert!(
        camera.contains(&format!("cinepilot-camera --config {}", config.display())),
        "{camera}"
    );
    for line in [
        "Type=notify",
        "NotifyAccess=main",
        "WatchdogSec=3000ms",
        "Restart=on-failure",
        "RestartPreventExitStatus=2 3",
        "StartLimitBurst=20",
        "RestartSec=250ms",
        "User=pilot",
        "RemoveIPC=no",
        "LimitRTPRIO=99",
    ] {
        assert!(
            camera.lines().any(|l| l == line),
            "camera unit has {line}:\n{camera}"
        );
    }
    assert!(
        !out.join("cinepilot-probe.service").exists(),
        "disabled processes get no unit"
    );
    let target = std::fs::read_to_string(out.join("cinepilot.target")).unwrap();
    assert!(
        target.contains("Wants=cinepilot-camera.service"),
        "{target}"
    );
    // The installed systemd finds nothing to say about them (no unknown key, no bad value).
    let verify = std::process::Command::new("systemd-analyze")
        .args(["verify", "--man=no"])
        .arg(out.join("cinepilot-camera.service"))
        .arg(out.join("cinepilot.target"))
        .output();
    match verify {
        Ok(v) => {
            let said = String::from_utf8_lossy(&v.stdout).to_string()
                + &String::from_utf8_lossy(&v.stderr);
            assert!(
                v.status.success() && said.trim().is_empty(),
                "systemd-analyze verify: {said}"
            );
        }
        Err(e) => eprintln!("systemd-analyze not available ({e}): units not verified"),
    }
}

#[test]
fn eval_table1_prints_the_table_and_writes_its_files() {
    let cfg = TestConfig::new("eval", "");
    let out = cfg.file("eval");
    let run = std::process::Command::new(bin("cinepilot"))
        .args([
            "eval",
            "table1",
            "--configs",
            "2",
            "--seed",
            "7",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(stdout.contains("visibility"), "{stdout}");
    for f in [
        "single_table1.md",
        "single_runs.csv",
        "single_runs.json",
        "single_visibility.png",
        "single_spheres40_top.png",
    ] {
        assert!(out.join(f).is_file(), "{f} written");
    }
}

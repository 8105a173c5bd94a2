//! The link over a serial line (`serial:DEVICE:BAUD`, how a companion computer is wired to
//! PX4 or ArduPilot), against a pymavlink PX4 on a pseudo-terminal (`serial_px4.py`).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use autopilot::{AutopilotLink, AutopilotParams};
use serde_json::Value;
use shared_types::monotonic_ns;

#[test]
fn the_link_flies_a_serial_flight_controller_and_names_a_missing_device() {
    system_tests::require_python_module("pymavlink");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/serial_px4.py");
    let mut child = Command::new("python3")
        .args([script, "--duration", "5"])
        .env("MAVLINK20", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("python3 starts");
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let device = lines.next().expect("the pty's path").unwrap();
    let params = AutopilotParams {
        connection: format!("serial:{device}:921600"),
        ..Default::default()
    };
    let mut link = AutopilotLink::open(&params).expect("the serial link opens");
    let report = std::thread::spawn(move || lines.next().map(|l| l.unwrap()));
    let deadline = Instant::now() + Duration::from_secs(30);
    let mut states = 0;
    let status = loop {
        states += link.tick(monotonic_ns(), None, None).vehicle_states.len();
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        assert!(Instant::now() < deadline, "serial_px4.py did not finish");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success());
    let r: Value = serde_json::from_str(&report.join().unwrap().expect("a report")).unwrap();
    eprintln!("serial: {states} vehicle states, report {r}");
    assert!(states > 100, "{states} vehicle states over the serial line");
    assert!(r["setpoints"].as_u64().unwrap() > 90, "{r}");
    assert!(r["heartbeats_from_link"].as_u64().unwrap() >= 3, "{r}");
    assert_eq!(r["bad"], 0, "{r}");

    let gone = AutopilotParams {
        connection: format!(
            "{}-gone:921600",
            params.connection.trim_end_matches(":921600")
        ),
        ..Default::default()
    };
    let e = AutopilotLink::open(&gone)
        .err()
        .expect("a missing device fails")
        .to_string();
    assert!(e.contains(&format!("{device}-gone")), "{e}");
}

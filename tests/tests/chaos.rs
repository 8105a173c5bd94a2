//! `cinepilot chaos`: a flight under random SIGKILLs and SIGSTOPs passes its verdict, and the
//! verdict catches a rule broken on purpose (a link configured to fly trajectories 8 s old,
//! judged against the 1 s the system promises): the check at the flight controller finds the
//! setpoints that came from expired trajectories and the exit code is 1.

use serde_json::Value;
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;
use system_tests::*;

/// The two flights run one after the other: each is the whole process set on a 2-core machine.
static ONE_FLIGHT: Mutex<()> = Mutex::new(());

fn chaos(out: &Path, args: &[&str]) -> (Option<i32>, Vec<String>, Value) {
    let _one = ONE_FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let out_s = out.display().to_string();
    let mut all = vec!["chaos", "--out", out_s.as_str()];
    all.extend_from_slice(args);
    let mut p = Proc::spawn(&bin("cinepilot"), &all);
    let status = eventually(Duration::from_secs(180), || {
        p.child.try_wait().ok().flatten()
    })
    .expect("cinepilot chaos ends");
    std::thread::sleep(Duration::from_millis(200));
    let lines = p.seen.lock().unwrap().clone();
    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("chaos.json"))
            .unwrap_or_else(|e| panic!("chaos.json: {e}; {lines:#?}")),
    )
    .expect("chaos.json is JSON");
    (status.code(), lines, report)
}

fn rule<'a>(report: &'a Value, name: &str) -> &'a Value {
    report["rules"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["rule"] == name)
        .unwrap_or_else(|| panic!("no rule '{name}': {report:#}"))
}

#[test]
fn a_flight_under_random_kills_and_stops_keeps_every_rule() {
    let dir = tempfile::tempdir().unwrap();
    let (code, lines, r) = chaos(
        dir.path(),
        &[
            "--duration",
            "32",
            "--every",
            "4",
            "--seed",
            "7",
            "--stop-share",
            "0.3",
        ],
    );
    assert_eq!(code, Some(0), "{lines:#?}");
    assert_eq!(r["pass"], true, "{r:#}");
    let faults = r["faults"].as_array().unwrap();
    assert!(faults.len() >= 5, "{r:#}");
    assert!(
        faults
            .iter()
            .all(|f| f["injected_at_s"].is_number() && f["back_s"].is_number()),
        "every fault injected and every process back: {r:#}"
    );
    let sp = &r["setpoints"];
    assert!(
        sp["checked"].as_u64().unwrap() > 500,
        "the setpoints were checked: {sp:#}"
    );
    assert!(lines.iter().any(|l| l == "PASS"));
    let png = std::fs::read(dir.path().join("chaos.png")).expect("chaos.png");
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(r["shm_after"][0], 0, "the flight's domain is gone: {r:#}");
}

#[test]
fn the_verdict_fails_when_the_vehicle_flies_an_expired_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    // The link is told to fly trajectories up to 8 s old; the planner is kept down 3 s.
    // An overlay of the sim profile (its includes resolve beside the profile).
    let profile = Path::new(env!("CARGO_MANIFEST_DIR")).join("../rt_config/profiles/sim.toml");
    let broken = format!(
        "include = [{:?}]\n[autopilot.params]\nmax_trajectory_age_s = 8.0\n",
        profile.display().to_string()
    );
    let config = dir.path().join("broken.toml");
    std::fs::write(&config, broken).unwrap();
    let out = dir.path().join("out");
    let (code, lines, r) = chaos(
        &out,
        &[
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "20",
            "--every",
            "6",
            "--targets",
            "planner",
            "--stop-share",
            "0",
            "--down",
            "3",
            "--max-trajectory-age",
            "1",
        ],
    );
    assert_eq!(code, Some(1), "{lines:#?}");
    assert_eq!(r["pass"], false);
    let expired = rule(&r, "no expired trajectory flown");
    assert_eq!(expired["pass"], false, "{r:#}");
    let found = r["setpoints"]["from_expired_trajectory"]
        .as_array()
        .unwrap();
    assert!(
        found.iter().all(|e| e["age_s"].as_f64().unwrap() > 1.0),
        "{found:#?}"
    );
    assert!(
        lines
            .iter()
            .any(|l| l.contains("FAIL no expired trajectory flown")),
        "{lines:#?}"
    );
    // The other rules still hold: only the broken one fails.
    assert_eq!(rule(&r, "no collision")["pass"], true, "{r:#}");
    assert_eq!(rule(&r, "processes back within 1 s")["pass"], true, "{r:#}");
}

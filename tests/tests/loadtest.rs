//! `cinepilot loadtest`: a short run (sim profile, one hog core) prints the quiet and the loaded
//! column side by side and a PASS/FAIL line per stage, writes `loadtest.json` and
//! `loadtest.png`, and leaves no shared memory behind. The figures themselves depend on the
//! machine and are not checked here; `cinepilot loadtest --profile drone --cores 2` is the
//! acceptance run.

use serde_json::Value;
use std::time::Duration;
use system_tests::*;

/// The stages the verdict judges, as the output names them.
const STAGES: [&str; 5] = [
    "planner",
    "tracker",
    "capture -> gimbal",
    "detector",
    "shared memory",
];

#[test]
fn a_short_loadtest_prints_both_runs_a_verdict_per_stage_and_cleans_up() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let args = [
        "loadtest",
        "--profile",
        "sim",
        "--duration",
        "8",
        "--cores",
        "1",
        "--hog-mb",
        "64",
        "--out",
        out.as_str(),
    ];
    let mut p = Proc::spawn(&bin("cinepilot"), &args);
    let status = eventually(Duration::from_secs(120), || {
        p.child.try_wait().ok().flatten()
    })
    .expect("cinepilot loadtest ends");
    std::thread::sleep(Duration::from_millis(200));
    let lines = p.seen.lock().unwrap().clone();
    // 0 or 1 by the figures; anything else is an error of the command itself.
    assert!(
        matches!(status.code(), Some(0 | 1)),
        "{status:?}: {lines:#?}"
    );
    let header = lines
        .iter()
        .find(|l| l.contains("quiet (load") && l.contains("loaded, 1 hog cores"))
        .unwrap_or_else(|| panic!("a header with both columns: {lines:#?}"));
    assert!(header.contains('|'), "{header}");
    for process in ["planner", "tracker", "detector", "camera", "autopilot"] {
        assert!(
            lines
                .iter()
                .any(|l| l.starts_with(process) && l.matches('|').count() == 2),
            "a row of {process} with both runs: {lines:#?}"
        );
    }
    assert!(
        lines
            .iter()
            .any(|l| l.starts_with("verdict (") && l.contains("no real-time settings")),
        "the verdict says the sim profile has no RT settings: {lines:#?}"
    );
    for stage in STAGES {
        let verdict = lines
            .iter()
            .filter(|l| {
                (l.starts_with("PASS ") || l.starts_with("FAIL ")) && l[5..].starts_with(stage)
            })
            .count();
        assert_eq!(verdict, 1, "one verdict line for {stage}: {lines:#?}");
    }
    let passed = lines.iter().any(|l| l.starts_with("PASS; wrote"));
    assert_eq!(passed, status.code() == Some(0), "{lines:#?}");

    let report: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("loadtest.json"))
            .unwrap_or_else(|e| panic!("loadtest.json: {e}; {lines:#?}")),
    )
    .expect("loadtest.json is JSON");
    let rules = report["rules"].as_array().expect("rules");
    let stages: Vec<&str> = rules.iter().map(|r| r["stage"].as_str().unwrap()).collect();
    assert_eq!(stages, STAGES, "{report:#}");
    assert!(rules
        .iter()
        .all(|r| r["pass"].is_boolean() && r["rule"].is_string()));
    assert_eq!(report["pass"], status.code() == Some(0));
    for (phase, hog) in [("quiet", 0), ("loaded", 1)] {
        let ph = &report[phase];
        assert_eq!(ph["hog_cores"], hog, "{ph:#}");
        assert!(
            !ph["latency"].as_array().unwrap().is_empty(),
            "{phase}: latency series: {ph:#}"
        );
        assert_eq!(ph["shm_after"][0], 0, "{phase}: nothing left: {ph:#}");
        let domain = ph["domain"].as_str().expect("the run's domain");
        assert_eq!(ipc_files(domain), 0, "{phase}: domain '{domain}' is gone");
    }
    let png = std::fs::read(dir.path().join("loadtest.png")).expect("loadtest.png");
    assert_eq!(&png[1..4], b"PNG");
}

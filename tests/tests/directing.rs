//! Directing a flight: a scenario's shot timeline and an operator's `cinepilot shot` in flight,
//! each flown by the whole process set in simulation and judged from the flight report, which
//! scores the flight shot by shot.

use serde_json::Value;
use std::time::{Duration, Instant};
use system_tests::*;

fn f(v: &Value, path: &str) -> f64 {
    report_number(v, path)
}

fn scenario(name: &str) -> String {
    format!(
        "{}/../processes/sim/examples/{name}",
        env!("CARGO_MANIFEST_DIR")
    )
}

#[test]
fn a_three_shot_timeline_flies_each_shot_without_collision_or_a_jerk_spike_at_the_blends() {
    let dir = tempfile::tempdir().unwrap();
    let s = scenario("three_shot_timeline.toml");
    let (r, lines) = fly_sim(
        dir.path(),
        &["--scenario", &s, "--duration", "52", "--no-video"],
        Duration::from_secs(180),
    );
    assert_eq!(f(&r, "whole_flight.collisions"), 0.0, "{lines:#?}");
    let shots = r["shots"].as_array().expect("shots in the report");
    assert_eq!(shots.len(), 3, "side, orbit, dolly: {shots:#?}");
    let limit = f(&r, "jerk_limit_m_s3");
    for (k, (at_s, what)) in [(0.0, "static"), (20.0, "orbit"), (40.0, "dolly")]
        .into_iter()
        .enumerate()
    {
        let seg = &shots[k];
        assert!(
            (f(seg, "from_s") - at_s).abs() < 1.0,
            "shot {k} came at {} s, the timeline says {at_s} s",
            seg["from_s"]
        );
        assert!(
            seg["shot"].as_str().unwrap().starts_with(what),
            "shot {k}: {}",
            seg["shot"]
        );
        assert_eq!(f(seg, "score.collisions"), 0.0, "{seg:#}");
        assert!(f(seg, "score.visibility") >= 0.9, "{seg:#}");
        assert!(
            f(seg, "score.distance_to_shot_m.median") < 6.0,
            "the drone flies each shot, not the one before: {seg:#}"
        );
        if k > 0 {
            let jerk = f(seg, "transition_max_jerk_m_s3");
            assert!(
                jerk <= limit,
                "jerk across the blend into shot {k}: {jerk:.1} m/s³ > {limit} m/s³"
            );
        }
    }
    assert!(
        dir.path().join("timeline.png").exists(),
        "the timeline marks the changes"
    );
}

#[test]
fn an_operator_shot_from_the_command_line_is_taken_by_the_director_and_flown() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().display().to_string();
    let mut sim = Proc::spawn(
        &bin("cinepilot"),
        &["sim", "--out", &out, "--duration", "32", "--no-video"],
    );
    let started = Instant::now();
    let domain = sim
        .wait_line(Duration::from_secs(30), |l| {
            let (_, rest) = l.split_once("domain '")?;
            Some(rest.split('\'').next()?.to_string())
        })
        .expect("the sim says its domain");
    let config = dir.path().join("config.toml").display().to_string();
    let shot = |args: &[&str]| {
        let mut all = vec!["shot", "--domain", &domain, "--config", &config];
        all.extend_from_slice(args);
        std::process::Command::new(bin("cinepilot"))
            .args(&all)
            .output()
            .expect("cinepilot shot runs")
    };
    // Flight time is counted from just after the launcher starts; give the first shot time.
    std::thread::sleep(Duration::from_secs(14).saturating_sub(started.elapsed()));
    // A request the command line refuses never reaches the director.
    let bad = shot(&["crane", "--rate", "90000"]);
    assert_eq!(bad.status.code(), Some(2), "{bad:?}");
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--rate"));
    let asked_s = started.elapsed().as_secs_f64();
    let good = shot(&[
        "orbit",
        "--scale",
        "medium",
        "--phi",
        "45",
        "--theta",
        "25",
        "--rate",
        "6",
        "--transition",
        "2",
    ]);
    let said = String::from_utf8_lossy(&good.stdout).to_string();
    assert!(good.status.success(), "{good:?}");
    assert!(said.contains("the director took it"), "{said}");
    let lines = sim.finish(Duration::from_secs(120));
    let r = read_report(dir.path(), &lines);
    let shots = r["shots"].as_array().expect("shots in the report");
    assert_eq!(
        shots.len(),
        2,
        "the configured shot, then the operator's: {shots:#?}"
    );
    let orbit = &shots[1];
    assert!(
        orbit["shot"]
            .as_str()
            .unwrap()
            .starts_with("orbit +6.0 deg/s"),
        "{orbit:#}"
    );
    assert!(
        (f(orbit, "from_s") - asked_s).abs() < 2.0,
        "taken at {} s, asked at {asked_s:.1} s",
        orbit["from_s"]
    );
    assert_eq!(f(&r, "whole_flight.collisions"), 0.0);
    assert!(f(orbit, "score.visibility") >= 0.9, "{orbit:#}");
    assert!(
        f(orbit, "transition_max_jerk_m_s3") <= f(&r, "jerk_limit_m_s3"),
        "{orbit:#}"
    );
}

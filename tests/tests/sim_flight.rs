//! `cinepilot sim`, the main job: the simulator and every flight process, each its own OS
//! process in a domain of its own, fly a scenario; the flight report (from ground truth, exact
//! geometry) is what a user reads, so these tests read it too.

use serde_json::Value;
use std::time::Duration;
use system_tests::*;

fn f(v: &Value, path: &str) -> f64 {
    report_number(v, path)
}

#[test]
fn default_scenario_flies_a_minute_without_collision_near_the_shot_with_the_actor_in_view() {
    let dir = tempfile::tempdir().unwrap();
    let (r, lines) = fly_sim(dir.path(), &["--duration", "60"], Duration::from_secs(180));
    let score = &r["score"];
    assert!(score.is_object(), "the flight was scored: {r:#}");
    assert_eq!(f(score, "collisions"), 0.0, "{score:#}");
    assert_eq!(f(&r, "whole_flight.collisions"), 0.0);
    assert!(
        f(score, "min_clearance_m") > 0.5,
        "clearance above the drone's radius: {score:#}"
    );
    assert!(
        f(score, "visibility") >= 0.9,
        "actor visible from truth {:.3}",
        f(score, "visibility")
    );
    // Where no obstacle forbids the ideal shot, the drone stays within a few metres of it (the
    // actor's GPS alone is off by about 2 m).
    let free_median = f(score, "distance_to_free_shot_m.median");
    assert!(
        free_median < 4.5,
        "median distance to the free shot {free_median:.2} m"
    );
    assert!(f(score, "shot_free") > 0.5);
    assert!(f(score, "duration_s") > 40.0, "scored most of the minute");
    assert!(
        f(&r, "plans") > 200.0,
        "about 5 plans a second: {}",
        r["plans"]
    );
    // Every process's latency and deadline misses are in the report.
    let latency = r["latency"].as_array().unwrap();
    for process in [
        "sim",
        "autopilot",
        "forecaster",
        "planner",
        "director",
        "camera",
        "probe",
    ] {
        let rows: Vec<&Value> = latency.iter().filter(|l| l["process"] == process).collect();
        assert!(!rows.is_empty(), "{process} missing from {latency:#?}");
        assert!(rows.iter().all(|l| l["deadline_misses"].is_u64()));
    }
    let plan = latency
        .iter()
        .find(|l| l["process"] == "planner" && l["series"] == "plan")
        .expect("the planner's plan time");
    assert!(f(plan, "count") > 200.0);
    // The director's shot reaches the planner and the tracker, which start after it.
    for reader in ["planner", "tracker"] {
        let shot = latency
            .iter()
            .find(|l| l["process"] == reader && l["series"] == "e2e.shot")
            .unwrap_or_else(|| panic!("{reader} reads the shot: {latency:#?}"));
        assert!(
            f(shot, "count") >= 1.0,
            "{reader} never got the director's shot: {shot}"
        );
    }
    for (_, restarts) in r["restarts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].clone(), p[1].as_u64().unwrap()))
    {
        assert_eq!(restarts, 0, "no process died: {lines:#?}");
    }
    for file in [
        "top.png",
        "side.png",
        "timeline.png",
        "report.json",
        "config.toml",
    ] {
        let len = std::fs::metadata(dir.path().join(file))
            .unwrap_or_else(|e| panic!("{file}: {e}"))
            .len();
        assert!(len > 1000, "{file} has {len} bytes");
    }
    assert!(
        lines.iter().any(|l| l.contains("Flight report")),
        "the report is printed: {lines:#?}"
    );
}

#[test]
fn killing_the_planner_mid_flight_makes_the_drone_hold_then_follow_again() {
    let dir = tempfile::tempdir().unwrap();
    let (r, lines) = fly_sim(
        dir.path(),
        &["--duration", "42", "--kill", "planner@22+4", "--no-video"],
        Duration::from_secs(150),
    );
    let fault = &r["faults"][0];
    let killed = f(fault, "injected_at_s");
    assert!((22.0..23.0).contains(&killed), "{fault:#}");
    let expiry = f(fault, "trajectory_expiry_s");
    assert!(
        expiry <= killed + 1.3,
        "the last trajectory came just before the kill: {fault:#}"
    );
    // At the last trajectory's expiry the link brakes the drone (3 m/s²) to a hold: it is at
    // rest soon after (braking from a walking shot's 1-2 m/s takes well under a second; the
    // bound allows the 4 m/s this scenario flies at its fastest) and stays put until the
    // planner is back.
    let rest = f(fault, "at_rest_after_expiry_s");
    assert!(
        rest < 1.8,
        "at rest {rest:.2} s after the expiry: {fault:#}"
    );
    let speed = f(fault, "max_speed_after_rest_m_s");
    let drift = f(fault, "drift_after_rest_m");
    assert!(speed < 0.5, "holding: max speed {speed:.2} m/s: {fault:#}");
    assert!(drift < 0.5, "holding: drift {drift:.2} m: {fault:#}");
    let resumed = f(fault, "resumed_s");
    assert!(
        resumed > killed + 4.0 && resumed < killed + 8.0,
        "the planner came back after its 4 s down: {fault:#}"
    );
    // The actor walked on meanwhile: once plans arrive again, the drone follows.
    let moved = f(fault, "moved_after_resume_m");
    assert!(
        moved > 2.0,
        "moved {moved:.1} m in 5 s after the resume: {fault:#}"
    );
    assert_eq!(f(&r, "whole_flight.collisions"), 0.0);
    let planner_restarts = r["restarts"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p[0] == "planner")
        .map(|p| p[1].as_u64().unwrap());
    assert_eq!(planner_restarts, Some(1), "{lines:#?}");
    assert!(lines.iter().any(|l| l.contains("fault injection: SIGKILL")));
}

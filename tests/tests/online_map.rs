//! Flying a world the planner is not given (`cinepilot sim --unknown-map`): the simulator's
//! LiDAR sweeps the world, the mapper process learns it in flight and sends the planner the
//! blocks of its distance fields; the planner starts with every voxel unknown (solid) and flies
//! only what has been seen. The report scores the flight and the learnt map against the world.

use std::time::Duration;
use system_tests::*;

#[test]
fn the_default_scenario_is_filmed_on_a_map_learnt_in_flight_without_collision() {
    let dir = tempfile::tempdir().unwrap();
    let (r, lines) = fly_sim(
        dir.path(),
        &[
            "--unknown-map",
            "--duration",
            "45",
            "--no-video",
            "--no-record",
        ],
        Duration::from_secs(200),
    );
    let f = |path: &str| report_number(&r, path);
    assert_eq!(f("whole_flight.collisions"), 0.0, "{lines:#?}");
    // The drone's radius is 0.5 m: its body never touched what it could not see either.
    assert!(
        f("whole_flight.min_clearance_m") > 0.5,
        "{}",
        r["whole_flight"]
    );
    assert!(f("score.visibility") >= 0.95, "{}", r["score"]);
    // The planner flew on what the mapper sent, for its own grid.
    let planner_log = std::fs::read_to_string(dir.path().join("logs/planner.log")).unwrap();
    // The harness's counters line (every 10 s when they changed, and at exit):
    // `map_blocks=N(+d) map_blocks_refused=0`.
    let applied = planner_log
        .lines()
        .rfind(|l| l.contains("counters") && l.contains("map_blocks="))
        .unwrap_or_else(|| panic!("no map update applied: {planner_log}"))
        .to_string();
    let count = |key: &str| counter_in_line(&applied, key);
    assert!(count("map_blocks").is_some_and(|n| n > 0), "{applied}");
    assert_eq!(count("map_blocks_refused"), Some(0), "{applied}");
    // The learnt map lies on the world's surfaces (within a voxel, 0.5 m) and knows much of
    // the surface near the path.
    let m = &r["map"];
    assert!(f("map.surface_points") > 1000.0, "{m:#}");
    assert!(f("map.surface_error_m.median") <= 0.5, "{m:#}");
    assert!(f("map.coverage_near_path") > 0.2, "{m:#}");
    for file in ["map/surface.ply", "map/map.sdf"] {
        assert!(dir.path().join(file).is_file(), "{file} not written");
    }
}

//! The example scenarios plan, and broken scenario files fail with errors naming the field.

use std::path::{Path, PathBuf};

use planner::scenario::{load_scenario, Scenario};
use planner::{plan_scenario, ScenarioError};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name)
}

#[test]
fn every_example_scenario_plans_within_limits_and_clear_of_its_obstacles() {
    for name in [
        "side_shot_spheres.json",
        "wall_across_path.json",
        "orbit.json",
        "terrain.json",
    ] {
        let report = plan_scenario(&example(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(report.limits.within_limits, "{name}: {:?}", report.limits);
        assert!(
            report.costs_after.total < report.costs_before.total,
            "{name}: cost did not fall"
        );
        if let Some(clearance) = report.min_primitive_clearance_m {
            assert!(
                clearance > 0.0,
                "{name}: path hits an obstacle ({clearance} m)"
            );
        }
        assert_eq!(report.trajectory.len(), 101);
        assert!((report.trajectory[100].t - report.trajectory[0].t - 10.0).abs() < 1e-9);
        let json = serde_json::to_value(&report).unwrap();
        assert!(
            json["trajectory"][3]["position"]
                .as_array()
                .is_some_and(|p| p.len() == 3),
            "{name}"
        );
    }
}

fn write_scenario(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) -> PathBuf {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(example("side_shot_spheres.json")).unwrap())
            .unwrap();
    edit(&mut v);
    let path = dir.join("scenario.json");
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    path
}

fn field_of(err: ScenarioError) -> String {
    match err {
        ScenarioError::Field { field, message, .. } => format!("{field}: {message}"),
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn scenario_errors_name_the_offending_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_scenario(dir.path(), |v| {
        v["map"]["primitives"][1]["radiuss"] = 1.0.into()
    });
    let msg = field_of(plan_scenario(&path).unwrap_err());
    assert!(
        msg.starts_with("map.primitives[1]") && msg.contains("radiuss"),
        "{msg}"
    );

    let path = write_scenario(dir.path(), |v| {
        v["planner"] = serde_json::json!({ "weights": { "shot": "high" } })
    });
    let msg = field_of(plan_scenario(&path).unwrap_err());
    assert!(msg.starts_with("planner.weights.shot"), "{msg}");

    let path = write_scenario(dir.path(), |v| {
        v["map"]["primitives"][2]["radius"] = (-1.0).into()
    });
    let msg = field_of(plan_scenario(&path).unwrap_err());
    assert!(
        msg.starts_with("map.primitives[2].radius") && msg.contains("positive"),
        "{msg}"
    );

    let path = write_scenario(dir.path(), |v| {
        v["actor"]["path"] = serde_json::json!([[1.0, 0, 0, 1], [0.5, 1, 0, 1]])
    });
    let msg = field_of(plan_scenario(&path).unwrap_err());
    assert!(msg.starts_with("actor.path"), "{msg}");
}

#[test]
fn scenario_map_files_are_resolved_relative_to_the_scenario_and_missing_ones_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = write_scenario(dir.path(), |v| {
        v["map"]["point_clouds"] = serde_json::json!(["scan.pcd"])
    });
    let msg = plan_scenario(&path).unwrap_err().to_string();
    assert!(
        msg.contains(&dir.path().join("scan.pcd").display().to_string()),
        "{msg}"
    );
}

#[test]
fn scenario_map_cache_is_written_then_hit_and_a_corrupt_one_rebuilt() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(example("hill.csv"), dir.path().join("hill.csv")).unwrap();
    let path = write_scenario(dir.path(), |v| {
        v["map"]["height_map"] = serde_json::json!({ "file": "hill.csv" });
        v["map"]["cache"] = "map.sdfcache".into();
    });
    let first = plan_scenario(&path).unwrap();
    assert!(
        first
            .map
            .cache
            .as_deref()
            .is_some_and(|c| c.starts_with("rebuilt")),
        "{:?}",
        first.map.cache
    );
    let second = plan_scenario(&path).unwrap();
    assert_eq!(second.map.cache.as_deref(), Some("hit"));
    assert_eq!(first.trajectory, second.trajectory);
    let cache = dir.path().join("map.sdfcache");
    let mut bytes = std::fs::read(&cache).unwrap();
    let at = bytes.len() / 3;
    bytes[at] ^= 0x40;
    std::fs::write(&cache, bytes).unwrap();
    let third = plan_scenario(&path).unwrap();
    assert!(
        third
            .map
            .cache
            .as_deref()
            .is_some_and(|c| c.contains("checksum")),
        "{:?}",
        third.map.cache
    );
    assert_eq!(first.trajectory, third.trajectory);
    // Editing the height map invalidates the cache.
    let hill = std::fs::read_to_string(dir.path().join("hill.csv")).unwrap();
    std::fs::write(dir.path().join("hill.csv"), hill.replacen("0.", "1.", 1)).unwrap();
    let fourth = plan_scenario(&path).unwrap();
    assert!(
        fourth
            .map
            .cache
            .as_deref()
            .is_some_and(|c| c.contains("different")),
        "{:?}",
        fourth.map.cache
    );
}

#[test]
fn scenario_round_trips_through_json() {
    let s: Scenario = load_scenario(&example("orbit.json")).unwrap();
    let back: Scenario = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
    assert_eq!(s, back);
}

#[test]
fn scenario_written_with_the_old_mps_spelling_loads_as_the_new_one() {
    let dir = tempfile::tempdir().unwrap();
    let old = write_scenario(dir.path(), |v| {
        v["planner"] = serde_json::json!({
            "speed_floor_mps": 2.0, "heading_hold_speed_mps": 0.5,
            "limits": { "max_speed_mps": 6.0, "max_acceleration_mps2": 4.0 }
        })
    });
    let old = load_scenario(&old).unwrap();
    let new = write_scenario(dir.path(), |v| {
        v["planner"] = serde_json::json!({
            "speed_floor_m_s": 2.0, "heading_hold_speed_m_s": 0.5,
            "limits": { "max_speed_m_s": 6.0, "max_acceleration_m_s2": 4.0 }
        })
    });
    let new = load_scenario(&new).unwrap();
    assert_eq!(old, new);
    assert_eq!(new.planner.limits.max_speed_m_s, 6.0);
}

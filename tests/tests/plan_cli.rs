//! `cinepilot plan` as a careless user or an attacker meets it: every absurd input (a grid whose
//! voxel count overflows, a billion trajectory points, a drone at 1e30 m, a 1e-300 m voxel, a
//! shot scale of zero) exits 2 at once with a message naming the field, never a panic, an abort,
//! a hang or NaN reported as success; a plan that must not be flown exits 1 after writing its
//! report; a valid one exits 0.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use system_tests::bin;

fn base() -> serde_json::Value {
    serde_json::json!({
        "map": {
            "bounds": {"min": [-10, -15, -2], "max": [40, 25, 20]},
            "voxel_size_m": 0.25,
            "primitives": [
                {"type": "sphere", "center": [10.3, 3.5, 1.6], "radius": 1.5},
                {"type": "sphere", "center": [4.0, -4.0, 1.0], "radius": 2.0}
            ]
        },
        "actor": {"path": [[0.0, 0.0, 0.0, 1.0], [12.0, 24.0, 0.0, 1.0]]},
        "shot": {
            "type": "static",
            "params": {"scale": {"fraction": 0.2}, "phi_rel_rad": 1.5, "theta_rel_rad": 0.15}
        },
        "drone": {"position": [0.0, 7.7, 2.2], "velocity": [2.0, 0.0, 0.0]}
    })
}

/// Runs `cinepilot plan` on `scenario`: exit code, stderr, and the report path.
fn plan(dir: &Path, scenario: &serde_json::Value) -> (Option<i32>, String, PathBuf) {
    let file = dir.join("scenario.json");
    std::fs::write(&file, serde_json::to_string(scenario).unwrap()).unwrap();
    let out = dir.join("plan.json");
    let _ = std::fs::remove_file(&out);
    let started = Instant::now();
    let o = Command::new(bin("cinepilot"))
        .args(["plan", "--scenario"])
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "plan took {:?}",
        started.elapsed()
    );
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        out,
    )
}

/// What is wrong, how to break the scenario so, and the field the error must name.
type Case = (&'static str, fn(&mut serde_json::Value), &'static str);

#[test]
fn each_absurd_scenario_exits_2_naming_its_field_and_writes_no_plan() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [Case; 7] = [
        (
            "bounds whose voxel count overflows",
            |v| {
                v["map"]["bounds"] =
                    serde_json::json!({"min": [-9e6, -9e6, -9e6], "max": [9e6, 9e6, 9e6]})
            },
            "map.voxel_size_m",
        ),
        (
            "bounds of 1e30 m",
            |v| v["map"]["bounds"]["max"] = serde_json::json!([1e30, 25, 20]),
            "map.bounds",
        ),
        (
            "a voxel of 1e-300 m",
            |v| v["map"]["voxel_size_m"] = serde_json::json!(1e-300),
            "map.voxel_size_m",
        ),
        (
            "a billion trajectory points",
            |v| v["planner"] = serde_json::json!({"points": 1_000_000_000u64}),
            "points",
        ),
        (
            "a drone at 1e30 m",
            |v| v["drone"]["position"] = serde_json::json!([1e30, 0.0, 2.0]),
            "drone.position",
        ),
        (
            "a shot scale of zero",
            |v| v["shot"]["params"]["scale"] = serde_json::json!({"fraction": 0.0}),
            "shot.params.scale",
        ),
        (
            "an actor 1e30 m away",
            |v| v["actor"]["path"][1] = serde_json::json!([12.0, 1e30, 0.0, 1.0]),
            "actor.path",
        ),
    ];
    for (what, edit, field) in cases {
        let mut v = base();
        edit(&mut v);
        let (code, err, out) = plan(dir.path(), &v);
        assert_eq!(code, Some(2), "{what}: exit code; stderr: {err}");
        assert!(err.contains(field), "{what}: names {field}: {err}");
        assert!(!err.contains("panicked"), "{what}: {err}");
        assert!(!out.exists(), "{what}: no plan written");
    }
}

#[test]
fn a_valid_plan_exits_0_and_one_that_must_not_be_flown_exits_1_with_its_report() {
    let dir = tempfile::tempdir().unwrap();
    let (code, err, out) = plan(dir.path(), &base());
    assert_eq!(code, Some(0), "{err}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(report["collision_free"], true);
    // A wall along the shot's path, the drone beside it, and the obstacle cost (and with it
    // the safety pass) off: the shot pulls the plan into the wall.
    let mut through = base();
    through["map"]["primitives"][0] = serde_json::json!({"type": "box", "center": [12.0, 7.7, 5.0], "half_extents": [30.0, 1.0, 10.0]});
    through["drone"]["position"] = serde_json::json!([0.0, 10.5, 2.2]);
    through["planner"] = serde_json::json!({"costs": {"obstacle": false}});
    let (code, err, out) = plan(dir.path(), &through);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("must not be flown"), "{err}");
    assert!(out.exists(), "the report is written for inspection");
}

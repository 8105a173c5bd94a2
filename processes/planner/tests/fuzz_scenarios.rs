//! 1,000 random mutations of a scenario file, as a careless user or an attacker writes them: one
//! to three fields set to absurd values (zero, negative, 1e-300, 1e30, a billion, the wrong
//! type, nothing). Every one either plans to a finite trajectory or is refused with an error that
//! names the file; none panics, none takes more than a few seconds, none returns NaN. With
//! `FUZZ_TRACE=1` each case is printed before it runs (to find the one that hangs).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use planner::plan_scenario;
use serde_json::{json, Value};

fn base() -> Value {
    json!({
        "map": {
            "bounds": {"min": [-10, -15, -2], "max": [40, 25, 20]},
            "voxel_size_m": 0.5,
            "primitives": [
                {"type": "sphere", "center": [10.3, 3.5, 1.6], "radius": 1.5},
                {"type": "box", "center": [18.0, 9.5, 2.5], "half_extents": [1.0, 2.0, 2.5]}
            ]
        },
        "actor": {"path": [[0.0, 0.0, 0.0, 1.0], [6.0, 12.0, 0.0, 1.0], [12.0, 24.0, 3.0, 1.0]]},
        "shot": {
            "type": "static",
            "params": {"scale": {"fraction": 0.2}, "phi_rel_rad": 1.5, "theta_rel_rad": 0.15}
        },
        "drone": {"position": [0.0, 7.7, 2.2], "velocity": [2.0, 0.0, 0.0]},
        "planner": {"limits": {}, "optimizer": {}, "weights": {}}
    })
}

const FIELDS: [&str; 24] = [
    "/map/bounds/min/0",
    "/map/bounds/max/2",
    "/map/voxel_size_m",
    "/map/truncation_m",
    "/map/primitives/0/radius",
    "/map/primitives/1/half_extents/1",
    "/map/primitives/1/center/2",
    "/actor/path/0/0",
    "/actor/path/1/0",
    "/actor/path/1/2",
    "/shot/params/scale/fraction",
    "/shot/params/phi_rel_rad",
    "/shot/params/theta_rel_rad",
    "/shot/params/screen_x",
    "/drone/position/0",
    "/drone/velocity/1",
    "/t0",
    "/planner/points",
    "/planner/dt_s",
    "/planner/weights/obstacle",
    "/planner/optimizer/eta",
    "/planner/occlusion_samples",
    "/planner/drone_radius_m",
    "/planner/limits/max_speed_m_s",
];

fn palette(k: u64) -> Value {
    match k % 16 {
        0 => json!(0),
        1 => json!(-1.0),
        2 => json!(1e-300),
        3 => json!(1e30),
        4 => json!(-1e30),
        5 => json!(1_000_000_000u64),
        6 => json!(0.5),
        7 => json!(3),
        8 => json!(-0.0),
        9 => json!(1e6),
        10 => json!("x"),
        11 => Value::Null,
        12 => json!([]),
        13 => json!({}),
        14 => json!(1e-9),
        _ => json!(42.0),
    }
}

/// Sets the value at a JSON pointer, creating the objects on the way.
fn set(v: &mut Value, pointer: &str, value: Value) {
    let mut at = v;
    let parts: Vec<&str> = pointer.trim_start_matches('/').split('/').collect();
    for (i, p) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        at = match at {
            Value::Array(a) => {
                let idx: usize = p.parse().unwrap();
                if idx >= a.len() {
                    return;
                }
                &mut a[idx]
            }
            Value::Object(o) => {
                if last {
                    o.insert(p.to_string(), value);
                    return;
                }
                o.entry(p.to_string()).or_insert_with(|| json!({}))
            }
            _ => return,
        };
        if last {
            *at = value;
            return;
        }
    }
}

#[test]
fn a_thousand_mutated_scenarios_plan_finite_or_are_refused_naming_the_file_and_never_panic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mutant.json");
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let (mut planned, mut refused) = (0, 0);
    let mut slowest = Duration::ZERO;
    for case in 0..1000 {
        let mut v = base();
        let changes = 1 + next() % 3;
        let mut what = Vec::new();
        for _ in 0..changes {
            let field = FIELDS[(next() % FIELDS.len() as u64) as usize];
            let value = palette(next());
            what.push(format!("{field} = {value}"));
            set(&mut v, field, value);
        }
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
        if std::env::var_os("FUZZ_TRACE").is_some() {
            eprintln!("case {case}: {what:?}");
        }
        let started = Instant::now();
        let outcome = catch_unwind(AssertUnwindSafe(|| plan_scenario(&path)));
        let took = started.elapsed();
        slowest = slowest.max(took);
        let outcome = outcome.unwrap_or_else(|_| panic!("case {case} panicked: {what:?}"));
        assert!(
            took < Duration::from_secs(10),
            "case {case} took {took:?}: {what:?}"
        );
        match outcome {
            Ok(report) => {
                planned += 1;
                for s in &report.trajectory {
                    let values = s.position.iter().chain(&s.velocity).chain(&s.acceleration);
                    assert!(
                        values.clone().all(|x| x.is_finite()),
                        "case {case}: NaN in the plan: {what:?}"
                    );
                }
                assert!(report.actor_visibility.is_finite(), "case {case}: {what:?}");
            }
            Err(e) => {
                refused += 1;
                let msg = e.to_string();
                assert!(
                    msg.contains("mutant.json"),
                    "case {case}: the error names the file: {msg} ({what:?})"
                );
            }
        }
    }
    eprintln!("{planned} planned, {refused} refused, slowest {slowest:?}");
    assert!(
        planned > 100 && refused > 100,
        "{planned} planned, {refused} refused"
    );
}

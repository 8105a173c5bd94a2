//! Offline planning problems as JSON files (the map part is the world's [`MapSpec`]). The schema
//! is documented field by field in `processes/planner/README.md`; unknown fields are rejected and
//! every error names the field (`map.primitives[2].radius`).

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use world::geometry;
use world::MapSpec;

use crate::actor;
use crate::error::ScenarioError;
use crate::map::{BuildDistanceMap, MapReport};
use crate::optimizer::StopReason;
use crate::planner::{CostBreakdown, DroneState, PlanRequest, Planner, PlannerConfig};
use crate::shot::Shot;
use crate::sight;
use crate::trajectory::LimitCheck;

/// The actor's path: timed samples `[t, x, y, z]`, linearly interpolated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorSpec {
    pub path: Vec<[f64; 4]>,
}

/// A complete offline planning problem.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub map: MapSpec,
    pub actor: ActorSpec,
    pub shot: Shot,
    pub drone: DroneState,
    /// Plan start time, s (default: the first actor sample's time).
    #[serde(default)]
    pub t0: Option<f64>,
    #[serde(default)]
    pub planner: PlannerConfig,
}

/// A trajectory point with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedState {
    pub t: f64,
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

/// A path point with its time.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimedPoint {
    pub t: f64,
    pub position: Vector3<f64>,
}

/// What [`plan_scenario`] produced, serialisable to JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanReport {
    pub scenario: PathBuf,
    pub map: MapReport,
    pub trajectory: Vec<TimedState>,
    pub ideal_path: Vec<TimedPoint>,
    pub actor_path: Vec<TimedPoint>,
    pub costs_before: CostBreakdown,
    pub costs_after: CostBreakdown,
    pub iterations: usize,
    pub stop: StopReason,
    pub plan_time_s: f64,
    pub limits: LimitCheck,
    /// The planner's own check against its map: smallest clearance along the plan (m), whether
    /// the drone's body stays clear, and the safety-pass rounds that ran.
    pub map_clearance_m: f64,
    pub collision_free: bool,
    pub safety_rounds: usize,
    /// `Some` when no plan was both collision-free and within the limits: `trajectory` is then
    /// a braking stop, and this says what was wrong with the last plan tried (and holds it).
    pub braking: Option<Box<crate::planner::Rejection>>,
    /// Fraction of camera-to-actor segments that nothing blocks: primitives in exact geometry,
    /// and point clouds and the terrain by marching the segment through the distance map.
    pub actor_visibility: f64,
    /// Smallest exact clearance between the trajectory's segments and the primitives, m.
    pub min_primitive_clearance_m: Option<f64>,
}

/// How far outside the map's bounds the drone or the actor may be, m: a plan's 10 s horizon
/// reaches no farther, and a position of 1e30 m would make every distance overflow.
pub const MAX_OUTSIDE_MAP_M: f64 = 1000.0;

/// Reads a scenario file; errors name the JSON field.
pub fn load_scenario(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
        path: path.into(),
        source,
    })?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    serde_path_to_error::deserialize(de).map_err(|e| ScenarioError::Field {
        path: path.into(),
        field: e.path().to_string(),
        message: e.into_inner().to_string(),
    })
}

/// Loads, builds the map for, and plans one scenario from a cold start.
pub fn plan_scenario(path: &Path) -> Result<PlanReport, ScenarioError> {
    let scenario = load_scenario(path)?;
    let field = |field: &str, message: String| ScenarioError::Field {
        path: path.into(),
        field: field.into(),
        message,
    };
    if scenario.actor.path.is_empty() {
        return Err(field("actor.path", "needs at least one sample".into()));
    }
    let timed: Vec<(f64, Vector3<f64>)> = scenario
        .actor
        .path
        .iter()
        .map(|&[t, x, y, z]| (t, Vector3::new(x, y, z)))
        .collect();
    let forecast = actor::from_timed_positions(&timed);
    actor::validate(&forecast).map_err(|e| field("actor.path", e.to_string()))?;
    scenario
        .shot
        .validate("shot")
        .map_err(|e| field(&e.field, e.message))?;
    let (map, map_report) = scenario.map.build(path)?;
    let reach = |p: &Vector3<f64>| {
        let (lo, hi) = (
            Vector3::from(scenario.map.bounds.min),
            Vector3::from(scenario.map.bounds.max),
        );
        (0..3).all(|k| p[k] >= lo[k] - MAX_OUTSIDE_MAP_M && p[k] <= hi[k] + MAX_OUTSIDE_MAP_M)
    };
    if !reach(&scenario.drone.position) {
        return Err(field(
            "drone.position",
            format!(
                "{:?} is more than {MAX_OUTSIDE_MAP_M} m outside the map's bounds",
                scenario.drone.position
            ),
        ));
    }
    if let Some(i) = timed.iter().position(|(_, p)| !reach(p)) {
        return Err(field(
            &format!("actor.path[{i}]"),
            format!(
                "{:?} is more than {MAX_OUTSIDE_MAP_M} m outside the map's bounds",
                timed[i].1
            ),
        ));
    }
    let speed = scenario.drone.velocity.norm();
    if speed.is_nan() || speed > actor::MAX_SPEED_M_S {
        return Err(field(
            "drone.velocity",
            format!(
                "must be finite and below {} m/s, got {:?}",
                actor::MAX_SPEED_M_S,
                scenario.drone.velocity
            ),
        ));
    }
    let solid_beyond_primitives =
        !scenario.map.point_clouds.is_empty() || scenario.map.height_map.is_some();
    let primitives = scenario.map.primitives(path)?;
    let mut planner = Planner::new(std::sync::Arc::new(map), scenario.planner)
        .map_err(|e| field("planner", e.to_string()))?;
    let request = PlanRequest {
        t0: scenario.t0.unwrap_or(timed[0].0),
        drone: scenario.drone,
        actor_forecast: &forecast,
        shot: &scenario.shot,
    };
    let result = planner
        .plan(&request, None)
        .map_err(|source| ScenarioError::Plan {
            path: path.into(),
            source,
        })?;
    let tr = &result.trajectory;
    let time = |i: usize| tr.t0 + i as f64 * tr.dt;
    let timed_points = |v: &[Vector3<f64>]| -> Vec<TimedPoint> {
        v.iter()
            .enumerate()
            .map(|(i, &position)| TimedPoint {
                t: time(i),
                position,
            })
            .collect()
    };
    let actor_radius = scenario.planner.actor_radius_m;
    let visible = tr
        .positions
        .iter()
        .zip(&result.actor_path)
        .filter(|(q, a)| {
            geometry::segment_is_clear(&primitives, q, a)
                && (!solid_beyond_primitives
                    || sight::line_of_sight_is_clear(planner.map(), q, a, actor_radius))
        })
        .count();
    let clearance = (!primitives.is_empty()).then(|| {
        tr.positions
            .windows(2)
            .map(|w| geometry::segment_clearance(&primitives, &w[0], &w[1]))
            .fold(f64::INFINITY, f64::min)
    });
    Ok(PlanReport {
        scenario: path.into(),
        map: map_report,
        trajectory: (0..tr.positions.len())
            .map(|i| TimedState {
                t: time(i),
                position: tr.positions[i],
                velocity: tr.velocities[i],
                acceleration: tr.accelerations[i],
            })
            .collect(),
        ideal_path: timed_points(&result.ideal_path),
        actor_path: timed_points(&result.actor_path),
        costs_before: result.initial_costs,
        costs_after: result.final_costs,
        iterations: result.iterations,
        stop: result.stop,
        plan_time_s: result.compute_time_s,
        limits: result.limits,
        map_clearance_m: result.min_clearance_m,
        collision_free: result.collision_free,
        safety_rounds: result.safety_rounds,
        braking: result.braking.clone(),
        actor_visibility: visible as f64 / tr.positions.len() as f64,
        min_primitive_clearance_m: clearance,
    })
}

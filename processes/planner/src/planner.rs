//! The planner the 5 Hz process and the evaluation call: one [`Planner`] per map and
//! configuration, one [`Planner::plan`] per forecast.
//!
//! Everything the descent touches is allocated in [`Planner::new`]; a plan allocates only its
//! result. The metric `M` depends on the horizon and the weights alone, so it is factored once
//! when the planner is built and reused by every plan.
//!
//! Every plan it returns starts at the drone's position and velocity and is either collision-free
//! and within the vehicle's limits, or a braking trajectory flagged as such
//! ([`PlanResult::braking`]): the descent's plans are projected within the limits
//! ([`crate::feasible::project`]) and checked against the map after every round of the safety
//! pass, and the best valid one is kept. The descent and the safety pass stop when the time
//! budget ([`PlannerConfig::budget_ms`]) is spent.
//!
//! The optimizer's relative stopping rule ([`OptimizerConfig::min_relative_decrease`]) ends the
//! main descent only. When it ended it and the plan then fails the check, the descent is resumed
//! without the rule up to the iteration cap before any safety round, so an early stop never
//! hands the safety pass a plan the full descent would have moved further off the map.
//!
//! [`Planner::plan`] runs these phases in order, each in a module of its own:
//! [`checks`] (the request), [`targets`] (actor path, held heading, ideal path), [`start`]
//! (the descent's first trajectory), [`descent`] (the main descent), [`safety_pass`],
//! [`visibility`] (the visibility pass) and [`assembly`] (the result or the braking fallback).
//! They share a [`context::PlanContext`] (what one plan reads) and a [`workspace::Workspace`]
//! (the buffers it writes).
//!
//! [`OptimizerConfig::min_relative_decrease`]: crate::optimizer::OptimizerConfig::min_relative_decrease

mod assembly;
mod checks;
mod context;
mod descent;
mod objective;
mod safety_pass;
mod start;
mod targets;
#[cfg(test)]
mod test_scene;
mod visibility;
mod workspace;

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::actor::ActorSample;
use crate::banded::{BandedCholesky, BandedSymmetric};
pub use crate::config::{CostWeights, EnabledCosts, PlannerConfig, MAX_POINTS};
use crate::cost::shot::ShotCost;
use crate::error::PlanError;
use crate::optimizer::StopReason;
pub use crate::safety::SafetyConfig;
use crate::sdf::SignedDistanceMap;
use crate::shot::Shot;
use crate::trajectory::{LimitCheck, TimedTrajectory};

use context::PlanContext;
use targets::{HeadingHold, Targets};
use visibility::UnseenMemory;
use workspace::Workspace;

/// [m] how much deeper than its start a plan of a drone that starts inside its radius of the map
/// may go and still count as collision-free (the start point is pinned; the map's interpolation
/// varies by about this between neighbouring samples).
const START_TOLERANCE_M: f64 = 0.05;

/// The drone's state at the start of the plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DroneState {
    /// m (ENU).
    pub position: Vector3<f64>,
    /// m/s.
    #[serde(default)]
    pub velocity: Vector3<f64>,
}

/// One planning problem.
#[derive(Debug, Clone, Copy)]
pub struct PlanRequest<'a> {
    /// Start time of the plan, s (the forecast's clock).
    pub t0: f64,
    pub drone: DroneState,
    pub actor_forecast: &'a [ActorSample],
    pub shot: &'a Shot,
}

/// Each term's (unweighted) value and the weighted total `J`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CostBreakdown {
    pub smooth: f64,
    pub obstacle: f64,
    pub occlusion: f64,
    pub shot: f64,
    #[serde(default)]
    pub limits: f64,
    pub total: f64,
}

/// What was wrong with the best plan the descent found, when the planner returns a braking
/// trajectory instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejected {
    /// It came closer to the map than the drone's radius.
    Collides,
    /// It broke the speed, acceleration or jerk limit even after the projection.
    ExceedsLimits,
}

/// The plan the planner would not return (the last the safety pass tried), why, and its checks.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rejection {
    pub reason: Rejected,
    /// The descent's plan projected within the limits (as far as the projection could).
    pub plan: TimedTrajectory,
    pub min_clearance_m: f64,
    pub limits: LimitCheck,
}

/// A plan and how it was reached.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlanResult {
    pub trajectory: TimedTrajectory,
    /// `ξ_shot` at the trajectory's times.
    pub ideal_path: Vec<Vector3<f64>>,
    /// Actor positions at the trajectory's times.
    pub actor_path: Vec<Vector3<f64>>,
    pub iterations: usize,
    pub stop: StopReason,
    pub initial_costs: CostBreakdown,
    pub final_costs: CostBreakdown,
    /// Of `trajectory`, from the drone's velocity at its start.
    pub limits: LimitCheck,
    /// Smallest distance from the drone's centre to an obstacle of the map anywhere along the
    /// plan (its points and the straight segments between them, sampled at half a voxel), m.
    /// The actor's sphere is not counted.
    pub min_clearance_m: f64,
    /// Whether the drone's body (`drone_radius_m`) stays clear of the map along the whole plan
    /// (`min_clearance_m >= drone_radius_m`), or, for a drone that starts closer than that (on
    /// the ground, before take-off), whether the plan goes no deeper than its start (5 cm
    /// tolerance). A plan that is not must not be flown.
    pub collision_free: bool,
    /// Rounds of the safety pass that ran (0: the descent's plan kept its clearance margin).
    pub safety_rounds: usize,
    /// Rounds of the visibility pass that ran (0: the plan saw the actor throughout, or the
    /// occlusion cost is off).
    pub visibility_rounds: usize,
    /// `Some`: no plan was both collision-free and within the limits, and `trajectory` is a
    /// braking trajectory from the drone's state ([`crate::feasible::braking`]); this is the
    /// last plan tried and what was wrong with it. It must not be kept as the next warm start.
    pub braking: Option<Box<Rejection>>,
    /// Wall-clock time of the plan, s.
    pub compute_time_s: f64,
}

/// A planner for one map and configuration, with all working memory preallocated.
#[derive(Debug)]
pub struct Planner {
    map: Arc<SignedDistanceMap>,
    config: PlannerConfig,
    metric: BandedCholesky,
    /// The plan's actor path, headings and ideal path, rebuilt by every plan.
    targets: Targets,
    /// The heading held across plans while the actor stands.
    hold: HeadingHold,
    work: Workspace,
    /// The points a visibility round could not bring into view, kept across plans.
    unseen: UnseenMemory,
}

impl Planner {
    /// Validates `config` and factors the metric `M = A_smooth + λ3 A_shot`.
    pub fn new(map: Arc<SignedDistanceMap>, config: PlannerConfig) -> Result<Self, PlanError> {
        config.validate()?;
        let n = config.points;
        let metric = BandedCholesky::factor(&Self::metric_matrix(&config))?;
        Ok(Self {
            map,
            metric,
            targets: Targets::new(n),
            hold: HeadingHold::default(),
            work: Workspace::new(n, config.dt_s),
            unseen: UnseenMemory::new(n),
            config,
        })
    }

    /// The metric `M = A_smooth + λ3 A_shot` of a valid `config` over the free points `1..n`
    /// (bandwidth 2; `A_shot` only with the shot cost on).
    pub fn metric_matrix(config: &PlannerConfig) -> BandedSymmetric {
        let smooth = objective::smooth_cost(config, Vector3::zeros());
        let mut m: BandedSymmetric = smooth.hessian();
        if config.costs.shot {
            let a_shot = ShotCost::hessian(config.points);
            for i in 0..config.points - 1 {
                m.add(i, i, config.weights.shot * a_shot.get(i, i));
            }
        }
        m
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    pub fn map(&self) -> &Arc<SignedDistanceMap> {
        &self.map
    }

    /// The map to write an online mapper's blocks into (copied first only if someone else
    /// still holds it).
    pub fn map_mut(&mut self) -> &mut SignedDistanceMap {
        Arc::make_mut(&mut self.map)
    }

    /// Plans from `request`, starting the descent from `warm_start` (the previous plan) when
    /// given, else from the ideal path bent to start at the drone.
    pub fn plan(
        &mut self,
        request: &PlanRequest,
        warm_start: Option<&TimedTrajectory>,
    ) -> Result<PlanResult, PlanError> {
        let started = Instant::now();
        let deadline = started + Duration::from_secs_f64(self.config.budget_ms * 1e-3);
        let (ctx, work, unseen) = self.prepare(request, warm_start, Some(deadline))?;
        let main = descent::main_descent(&ctx, work);
        let safety = safety_pass::safety_pass(&ctx, work, &main);
        let mut progress = safety.progress;
        let mut best = safety.best;
        let visibility_rounds = if best.is_some() {
            visibility::visibility_pass(
                &ctx,
                work,
                unseen,
                warm_start.is_some(),
                safety.limit_factor,
                &mut best,
                &mut progress,
            )
        } else {
            0
        };
        let outcome = assembly::Passes {
            initial_costs: main.initial_costs,
            best,
            last: safety.last,
            progress,
            safety_rounds: safety.rounds,
            visibility_rounds,
        };
        let mut result = assembly::assemble(&ctx, work, request.drone.position, outcome)?;
        result.compute_time_s = started.elapsed().as_secs_f64();
        Ok(result)
    }

    /// The phases before the descent: checks the request, builds the plan's targets and writes
    /// the starting trajectory into the workspace, and returns the plan's context with the
    /// buffers the later phases write.
    fn prepare(
        &mut self,
        request: &PlanRequest,
        warm_start: Option<&TimedTrajectory>,
        deadline: Option<Instant>,
    ) -> Result<(PlanContext<'_>, &mut Workspace, &mut UnseenMemory), PlanError> {
        checks::check_request(request)?;
        let Self {
            map,
            config,
            metric,
            targets,
            hold,
            work,
            unseen,
        } = self;
        targets.build(request, config, hold);
        start::initial_trajectory(
            request,
            config.dt_s,
            &targets.ideal,
            warm_start,
            &mut work.xi,
        );
        let ctx = PlanContext::new(config, map, metric, targets, request, deadline);
        Ok((ctx, work, unseen))
    }
}

//! What every phase of one plan reads and none writes: the planner's configuration, map and
//! metric, the plan's targets, the drone's start, the deadline and the clearances a plan is
//! held to.

use std::time::Instant;

use nalgebra::Vector3;

use super::objective::Objective;
use super::targets::Targets;
use super::{PlanRequest, START_TOLERANCE_M};
use crate::banded::BandedCholesky;
use crate::config::PlannerConfig;
use crate::optimizer::{Descent, OptimizerConfig, StopReason};
use crate::sdf::SignedDistanceMap;

/// One plan's fixed inputs, shared by its phases.
pub(super) struct PlanContext<'a> {
    pub config: &'a PlannerConfig,
    pub map: &'a SignedDistanceMap,
    pub metric: &'a BandedCholesky,
    pub targets: &'a Targets,
    /// Start time, s, and the drone's velocity there, m/s.
    pub t0: f64,
    pub v0: Vector3<f64>,
    pub deadline: Option<Instant>,
    /// [m] clearance the safety pass drives a plan to: the drone radius plus the margin, or as
    /// much as the pinned start has, if that is less.
    pub needed: f64,
    /// [m] clearance a plan must keep to count as collision-free (see
    /// [`super::PlanResult::collision_free`]).
    pub allowed: f64,
    /// The descent of a safety or visibility round: short already, so without the relative
    /// rule, which must not stop it before it moved the plan.
    pub round: OptimizerConfig,
}

impl<'a> PlanContext<'a> {
    pub fn new(
        config: &'a PlannerConfig,
        map: &'a SignedDistanceMap,
        metric: &'a BandedCholesky,
        targets: &'a Targets,
        request: &PlanRequest,
        deadline: Option<Instant>,
    ) -> Self {
        let radius = config.drone_radius_m;
        let start_clearance = map.distance(&request.drone.position);
        Self {
            config,
            map,
            metric,
            targets,
            t0: request.t0,
            v0: request.drone.velocity,
            deadline,
            needed: (radius + config.safety.margin_m).min(start_clearance),
            allowed: radius.min(start_clearance - START_TOLERANCE_M),
            round: OptimizerConfig {
                max_iterations: config.safety.iterations,
                min_relative_decrease: 0.0,
                ..config.optimizer
            },
        }
    }

    /// The cost terms of a plan: `point_weights` are the safety pass's multipliers of the
    /// obstacle term, `occlusion_weights` the visibility pass's of the occlusion term (`None`
    /// outside them), `limit_factor` the safety pass's multiplier of the limit term.
    pub fn objective<'b>(
        &'b self,
        point_weights: Option<&'b [f64]>,
        occlusion_weights: Option<&'b [f64]>,
        limit_factor: f64,
    ) -> Objective<'b> {
        Objective::new(
            (
                self.config,
                self.map,
                &self.targets.actor,
                &self.targets.ideal,
            ),
            self.v0,
            point_weights,
            occlusion_weights,
            limit_factor,
        )
    }

    /// A descent with `config` in this plan's metric, up to its deadline.
    pub fn descent<'b>(&'b self, config: &'b OptimizerConfig) -> Descent<'b> {
        Descent {
            metric: self.metric,
            config,
            deadline: self.deadline,
        }
    }

    /// Whether the time budget is spent (the descent reported it, or the clock says so).
    pub fn out_of_time(&self, stop: StopReason) -> bool {
        stop == StopReason::Budget || self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

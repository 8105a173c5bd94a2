//! The cost `J` of one plan: its five terms, borrowing the plan's targets and the passes'
//! per-point weights, evaluated with each term's value.

use nalgebra::Vector3;

use super::CostBreakdown;
use crate::config::PlannerConfig;
use crate::cost::limits::LimitCost;
use crate::cost::obstacle::ObstacleCost;
use crate::cost::occlusion::OcclusionCost;
use crate::cost::shot::ShotCost;
use crate::cost::smooth::SmoothCost;
use crate::cost::SpeedWeight;
use crate::sdf::SignedDistanceMap;

/// `J_lim` starts at this fraction of the vehicle's limits, so the descent's plans keep a
/// little inside them and the projection has little to change.
const LIMIT_COST_AIM: f64 = 0.9;

/// What a plan's cost terms borrow: configuration, map, actor and ideal paths.
pub(super) type ObjectiveParts<'a> = (
    &'a PlannerConfig,
    &'a SignedDistanceMap,
    &'a [Vector3<f64>],
    &'a [Vector3<f64>],
);

/// The cost terms of one plan.
pub(super) struct Objective<'a> {
    config: &'a PlannerConfig,
    smooth: SmoothCost,
    obstacle: ObstacleCost<'a>,
    occlusion: OcclusionCost<'a>,
    shot: ShotCost<'a>,
    limits: LimitCost,
    /// The safety pass's multiplier of the limit weight (1 outside it).
    limit_factor: f64,
}

impl<'a> Objective<'a> {
    /// The terms of a plan from the drone's `start_velocity`: `point_weights` multiply the
    /// obstacle term per point, `occlusion_weights` the occlusion term (`None`: 1),
    /// `limit_factor` the limit weight.
    pub fn new(
        (config, map, actor, ideal): ObjectiveParts<'a>,
        start_velocity: Vector3<f64>,
        point_weights: Option<&'a [f64]>,
        occlusion_weights: Option<&'a [f64]>,
        limit_factor: f64,
    ) -> Self {
        let speed = SpeedWeight {
            dt: config.dt_s,
            floor: config.speed_floor_m_s,
        };
        Self {
            config,
            smooth: smooth_cost(config, start_velocity),
            obstacle: ObstacleCost {
                map,
                epsilon: config.obstacle_epsilon_m,
                drone_radius: config.drone_radius_m,
                actor,
                actor_radius: config.actor_radius_m,
                speed,
                point_weights,
            },
            occlusion: OcclusionCost {
                map,
                epsilon: config.occlusion_epsilon_m,
                actor,
                samples: config.occlusion_samples,
                speed,
                point_weights: occlusion_weights,
            },
            shot: ShotCost { ideal },
            limits: LimitCost {
                n: config.points,
                dt: config.dt_s,
                start_velocity,
                limits: config.limits.scaled(LIMIT_COST_AIM),
            },
            limit_factor,
        }
    }

    /// `J` and its gradient (added into `grad`), with each term's value.
    pub fn evaluate(&self, xi: &[f64], grad: &mut [f64]) -> CostBreakdown {
        let (w, on) = (&self.config.weights, &self.config.costs);
        let mut c = CostBreakdown {
            smooth: self.smooth.add_value_and_gradient(xi, 1.0, grad),
            ..CostBreakdown::default()
        };
        if on.obstacle {
            c.obstacle = self.obstacle.add_value_and_gradient(xi, w.obstacle, grad);
        }
        if on.occlusion {
            c.occlusion = self.occlusion.add_value_and_gradient(xi, w.occlusion, grad);
        }
        if on.shot {
            c.shot = self.shot.add_value_and_gradient(xi, w.shot, grad);
        }
        if on.limits {
            let weight = w.limits * self.limit_factor;
            c.limits = self.limits.add_value_and_gradient(xi, weight, grad);
        }
        c.total = c.smooth
            + w.obstacle * c.obstacle
            + w.occlusion * c.occlusion
            + w.shot * c.shot
            + w.limits * self.limit_factor * c.limits;
        c
    }

    /// `J` alone, its gradient added into `grad`: what the descent minimises.
    pub fn total(&self, xi: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluate(xi, grad).total
    }
}

/// `J_smooth` of the horizon from the drone's `start_velocity` (its Hessian is the metric's
/// first part).
pub(super) fn smooth_cost(config: &PlannerConfig, start_velocity: Vector3<f64>) -> SmoothCost {
    SmoothCost {
        n: config.points,
        dt: config.dt_s,
        velocity_weight: config.smooth_velocity_weight,
        acceleration_weight: config.smooth_acceleration_weight,
        start_velocity,
    }
}

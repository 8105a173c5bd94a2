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

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::actor::{self, ActorSample};
use crate::banded::{BandedCholesky, BandedSymmetric};
pub use crate::config::{CostWeights, EnabledCosts, PlannerConfig, MAX_POINTS};
use crate::cost::limits::LimitCost;
use crate::cost::obstacle::ObstacleCost;
use crate::cost::occlusion::OcclusionCost;
use crate::cost::shot::ShotCost;
use crate::cost::smooth::SmoothCost;
use crate::cost::{point, SpeedWeight};
use crate::error::PlanError;
use crate::feasible;
use crate::optimizer::{
    covariant_descent, covariant_descent_evaluated, resume_descent, start_gradient, DescentBuffers,
    OptimizerConfig, StopReason,
};
pub use crate::safety::SafetyConfig;
use crate::safety::{path_clearance, raise_weights_near_the_map};
use crate::sdf::SignedDistanceMap;
use crate::shot::{ideal_path, Shot};
use crate::sight::line_of_sight_is_clear;
use crate::trajectory::{DynamicLimits, LimitCheck, TimedTrajectory};

/// `J_lim` starts at this fraction of the vehicle's limits, so the descent's plans keep a
/// little inside them and the projection has little to change.
const LIMIT_COST_AIM: f64 = 0.9;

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
    xi: Vec<f64>,
    actor: Vec<Vector3<f64>>,
    actor_velocity: Vec<Vector3<f64>>,
    headings: Vec<f64>,
    ideal: Vec<Vector3<f64>>,
    buffers: DescentBuffers,
    scratch_grad: Vec<f64>,
    /// The descent's plan projected within the limits, the best valid one so far, and the
    /// candidate differentiated for its limit check.
    candidate: Vec<f64>,
    best: Vec<f64>,
    checked: TimedTrajectory,
    /// The safety pass's multipliers of each point's obstacle term.
    point_weights: Vec<f64>,
    /// The visibility pass's multipliers of each point's occlusion term, which points of the
    /// best plan do not see the actor, and which of a round's plan do not.
    occlusion_weights: Vec<f64>,
    hidden: Vec<bool>,
    candidate_hidden: Vec<bool>,
    /// Times of the points a visibility round could not bring into view, and when that was
    /// (see [`UNSEEN_MEMORY_S`]).
    unseen: Vec<f64>,
    unseen_at: f64,
    last_heading: f64,
    /// Where the actor stood when its heading was last held (None: it is moving).
    held_at: Option<Vector3<f64>>,
}

/// What a plan's cost terms borrow from the planner: configuration, map, actor and ideal paths.
type ObjectiveParts<'a> = (
    &'a PlannerConfig,
    &'a SignedDistanceMap,
    &'a [Vector3<f64>],
    &'a [Vector3<f64>],
);

/// The cost terms of one plan, borrowing the planner's buffers.
struct Objective<'a> {
    config: &'a PlannerConfig,
    smooth: SmoothCost,
    obstacle: ObstacleCost<'a>,
    occlusion: OcclusionCost<'a>,
    shot: ShotCost<'a>,
    limits: LimitCost,
    /// The safety pass's multiplier of the limit weight (1 outside it).
    limit_factor: f64,
}

impl Objective<'_> {
    /// `J` and its gradient (added into `grad`), with each term's value.
    fn evaluate(&self, xi: &[f64], grad: &mut [f64]) -> CostBreakdown {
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
}

impl Planner {
    /// The cost terms of a plan: `point_weights` are the safety pass's multipliers of the
    /// obstacle term (`None` outside it), `limit_factor` its multiplier of the limit term.
    fn objective<'a>(
        (config, map, actor, ideal): ObjectiveParts<'a>,
        start_velocity: Vector3<f64>,
        point_weights: Option<&'a [f64]>,
        occlusion_weights: Option<&'a [f64]>,
        limit_factor: f64,
    ) -> Objective<'a> {
        let speed = SpeedWeight {
            dt: config.dt_s,
            floor: config.speed_floor_m_s,
        };
        Objective {
            config,
            smooth: Self::smooth_cost(config, start_velocity),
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

    /// Validates `config` and factors the metric `M = A_smooth + λ3 A_shot`.
    pub fn new(map: Arc<SignedDistanceMap>, config: PlannerConfig) -> Result<Self, PlanError> {
        config.validate()?;
        let n = config.points;
        let smooth = Self::smooth_cost(&config, Vector3::zeros());
        let mut m: BandedSymmetric = smooth.hessian();
        if config.costs.shot {
            let a_shot = ShotCost::hessian(n);
            for i in 0..n - 1 {
                m.add(i, i, config.weights.shot * a_shot.get(i, i));
            }
        }
        let metric = BandedCholesky::factor(&m)?;
        Ok(Self {
            map,
            config,
            metric,
            xi: vec![0.0; 3 * n],
            actor: vec![Vector3::zeros(); n],
            actor_velocity: vec![Vector3::zeros(); n],
            headings: vec![0.0; n],
            ideal: vec![Vector3::zeros(); n],
            buffers: DescentBuffers::new(n),
            scratch_grad: vec![0.0; 3 * n],
            candidate: vec![0.0; 3 * n],
            best: vec![0.0; 3 * n],
            checked: TimedTrajectory::from_positions(0.0, config.dt_s, vec![Vector3::zeros(); n]),
            point_weights: vec![1.0; n],
            occlusion_weights: vec![1.0; n],
            hidden: vec![false; n],
            candidate_hidden: vec![false; n],
            unseen: Vec::with_capacity(n),
            unseen_at: f64::NEG_INFINITY,
            last_heading: 0.0,
            held_at: None,
        })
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

    fn smooth_cost(config: &PlannerConfig, start_velocity: Vector3<f64>) -> SmoothCost {
        SmoothCost {
            n: config.points,
            dt: config.dt_s,
            velocity_weight: config.smooth_velocity_weight,
            acceleration_weight: config.smooth_acceleration_weight,
            start_velocity,
        }
    }

    /// Plans from `request`, starting the descent from `warm_start` (the previous plan) when
    /// given, else from the ideal path bent to start at the drone.
    pub fn plan(
        &mut self,
        request: &PlanRequest,
        warm_start: Option<&TimedTrajectory>,
    ) -> Result<PlanResult, PlanError> {
        let started = Instant::now();
        actor::validate(request.actor_forecast)?;
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !(request.t0.is_finite()
            && finite(&request.drone.position)
            && finite(&request.drone.velocity))
        {
            return Err(PlanError::NotFinite {
                what: "drone state",
            });
        }
        for (what, value, max) in [
            (
                "drone position",
                request.drone.position.norm(),
                crate::map::MAX_COORDINATE_M,
            ),
            (
                "drone speed",
                request.drone.velocity.norm(),
                actor::MAX_SPEED_M_S,
            ),
            ("plan start time", request.t0.abs(), 1e12),
        ] {
            if value > max {
                return Err(PlanError::OutOfRange { what, value });
            }
        }
        let (n, dt) = (self.config.points, self.config.dt_s);
        let times = (0..n).map(|i| request.t0 + i as f64 * dt);
        for (i, t) in times.clone().enumerate() {
            (self.actor[i], self.actor_velocity[i]) = actor::interpolate(request.actor_forecast, t);
        }
        // A held heading follows the velocity again only once the actor has also left the
        // place where it stopped.
        let hold_speed = self.config.heading_hold_speed_m_s;
        let left = self.held_at.is_none_or(|at| {
            (self.actor[0] - at).xy().norm() >= self.config.heading_hold_distance_m
        });
        actor::headings(
            &self.actor_velocity,
            if left { hold_speed } else { f64::INFINITY },
            self.last_heading,
            &mut self.headings,
        );
        if left && self.actor_velocity[0].xy().norm() > hold_speed {
            self.held_at = None;
        } else if left {
            // Stopped (again), here.
            self.held_at = Some(self.actor[0]);
        }
        self.last_heading = self.headings[0];
        ideal_path(
            request.shot,
            &self.config.framing,
            times,
            &self.actor,
            &self.headings,
            &mut self.ideal,
        );
        if let Some(floor) = self.config.min_altitude_m {
            for p in &mut self.ideal {
                p.z = p.z.max(floor);
            }
        }
        self.initialise(request, warm_start);

        let v0 = request.drone.velocity;
        let parts = (&self.config, &*self.map, &self.actor[..], &self.ideal[..]);
        let objective = Self::objective(parts, v0, None, None, 1.0);
        // The descent starts from this evaluation (its gradient included) instead of its own.
        let initial_costs = objective.evaluate(&self.xi, start_gradient(&mut self.buffers));
        let deadline = Some(started + Duration::from_secs_f64(self.config.budget_ms * 1e-3));
        let outcome = covariant_descent_evaluated(
            &mut self.xi,
            initial_costs.total,
            &self.metric,
            &self.config.optimizer,
            deadline,
            &mut self.buffers,
            &mut |xi, grad| objective.evaluate(xi, grad).total,
        );
        let (mut iterations, mut stop) = (outcome.iterations, outcome.stop);

        // Safety pass: raise the obstacle weight of the points too close to the map until the
        // plan clears it by the drone radius plus the margin (or by as much as its pinned
        // start does, if that is less). Each round's plan is projected within the limits first;
        // every valid projection is a candidate; one still beyond a limit (it lags a plan far
        // beyond them) raises the limit weight by the same factor for the next round.
        let safety = self.config.safety;
        let radius = self.config.drone_radius_m;
        let start_clearance = self.map.distance(&request.drone.position);
        let needed = (radius + safety.margin_m).min(start_clearance);
        let allowed = radius.min(start_clearance - START_TOLERANCE_M);
        // The relative rule ends only the main descent: a safety round is short already and
        // must not stop before it moved the plan off the map.
        let round = OptimizerConfig {
            max_iterations: safety.iterations,
            min_relative_decrease: 0.0,
            ..self.config.optimizer
        };
        // A main descent the relative rule ended whose plan then fails the check is resumed
        // where it stopped (without the rule, up to the iteration cap, at the step size it had
        // reached) before any safety round: it then takes exactly the steps the descent without
        // the rule would have taken, so an early stop never changes a plan that needs the
        // safety pass.
        let mut resumable = outcome.stop == StopReason::RelativeCostConverged;
        let main_cost = outcome.cost;
        let mut best: Option<CostBreakdown> = None;
        let mut last = (Rejected::Collides, 0.0, LimitCheck::default());
        let (mut safety_rounds, mut limit_factor) = (0, 1.0);
        self.point_weights.fill(1.0);
        loop {
            let (clearance, check) = project_and_check(
                &self.map,
                &self.config.limits,
                (request.t0, dt, v0),
                &self.xi,
                &mut self.candidate,
                &mut self.checked,
            );
            let within = check.within_limits;
            if clearance >= allowed && within {
                let costs = objective.evaluate(&self.candidate, &mut self.scratch_grad);
                if best.is_none_or(|b| costs.total < b.total) {
                    best = Some(costs);
                    self.best.copy_from_slice(&self.candidate);
                }
            } else {
                let reason = if clearance < allowed {
                    Rejected::Collides
                } else {
                    Rejected::ExceedsLimits
                };
                last = (reason, clearance, check);
            }
            let clear = clearance >= needed || !self.config.costs.obstacle;
            if (clear && within) || safety_rounds >= safety.rounds {
                break;
            }
            if stop == StopReason::Budget || deadline.is_some_and(|d| Instant::now() >= d) {
                stop = StopReason::Budget;
                break;
            }
            if std::mem::take(&mut resumable) && iterations < self.config.optimizer.max_iterations {
                let rest = OptimizerConfig {
                    max_iterations: self.config.optimizer.max_iterations - iterations,
                    min_relative_decrease: 0.0,
                    ..self.config.optimizer
                };
                let outcome = resume_descent(
                    &mut self.xi,
                    main_cost,
                    &self.metric,
                    &rest,
                    deadline,
                    &mut self.buffers,
                    &mut |xi, grad| objective.evaluate(xi, grad).total,
                );
                iterations += outcome.iterations;
                stop = outcome.stop;
                continue;
            }
            safety_rounds += 1;
            self.xi.copy_from_slice(&self.candidate);
            if !clear {
                raise_weights_near_the_map(
                    &self.map,
                    &self.xi,
                    needed,
                    safety.weight_factor,
                    &mut self.point_weights,
                );
            }
            if !within {
                limit_factor *= safety.weight_factor;
            }
            let objective =
                Self::objective(parts, v0, Some(&self.point_weights), None, limit_factor);
            let outcome = covariant_descent(
                &mut self.xi,
                &self.metric,
                &round,
                deadline,
                &mut self.buffers,
                &mut |xi, grad| objective.evaluate(xi, grad).total,
            );
            iterations += outcome.iterations;
            stop = outcome.stop;
        }

        // Visibility pass: where the best plan loses sight of the actor, raise those points'
        // occlusion weight and descend again from it. A result replaces the plan only if it is
        // within the limits, keeps the clearance margin and hides the actor at fewer points, so
        // the pass never trades safety (or the margin) for the view; a round that does not
        // ends it.
        let mut visibility_rounds = 0;
        if best.is_some() && self.config.costs.occlusion && safety.visibility_rounds > 0 {
            let actor_radius = self.config.actor_radius_m;
            let mut hidden = hidden_points(
                &self.map,
                &self.best,
                &self.actor,
                actor_radius,
                &mut self.hidden,
            );
            self.occlusion_weights.fill(1.0);
            self.xi.copy_from_slice(&self.best);
            // Replans of a plan whose hidden points a round just failed to bring into view do
            // not retry those same points (at 5 Hz that would spend a round on every replan);
            // a cold plan, a new hidden point or the memory's expiry tries again.
            let remembered = warm_start.is_some()
                && request.t0 - self.unseen_at < UNSEEN_MEMORY_S
                && (0..n).filter(|&i| self.hidden[i]).all(|i| {
                    let t = request.t0 + i as f64 * dt;
                    self.unseen.iter().any(|&u| (u - t).abs() <= 0.5 * dt)
                });
            // `self.hidden` marks the best plan's hidden points throughout: the descent always
            // continues from the best plan, and a round's plan is checked into
            // `candidate_hidden`, swapped in when it replaces the best.
            while !remembered && hidden > 0 && visibility_rounds < safety.visibility_rounds {
                if stop == StopReason::Budget || deadline.is_some_and(|d| Instant::now() >= d) {
                    stop = StopReason::Budget;
                    break;
                }
                visibility_rounds += 1;
                for (w, &h) in self.occlusion_weights.iter_mut().zip(&self.hidden) {
                    if h {
                        *w *= safety.weight_factor;
                    }
                }
                let weighted = Self::objective(
                    parts,
                    v0,
                    Some(&self.point_weights),
                    Some(&self.occlusion_weights),
                    limit_factor,
                );
                let outcome = covariant_descent(
                    &mut self.xi,
                    &self.metric,
                    &round,
                    deadline,
                    &mut self.buffers,
                    &mut |xi, grad| weighted.evaluate(xi, grad).total,
                );
                iterations += outcome.iterations;
                if outcome.stop == StopReason::Budget {
                    stop = StopReason::Budget;
                }
                let (clearance, check) = project_and_check(
                    &self.map,
                    &self.config.limits,
                    (request.t0, dt, v0),
                    &self.xi,
                    &mut self.candidate,
                    &mut self.checked,
                );
                let now_hidden = hidden_points(
                    &self.map,
                    &self.candidate,
                    &self.actor,
                    actor_radius,
                    &mut self.candidate_hidden,
                );
                let clear = clearance >= needed || !self.config.costs.obstacle;
                if !(clear && check.within_limits && now_hidden < hidden) {
                    // No progress: a sight line this round could not clear will not clear with
                    // the weight raised again. The best plan's hidden points are remembered.
                    self.unseen.clear();
                    self.unseen.extend(
                        (0..n)
                            .filter(|&i| self.hidden[i])
                            .map(|i| request.t0 + i as f64 * dt),
                    );
                    self.unseen_at = request.t0;
                    break;
                }
                best = Some(objective.evaluate(&self.candidate, &mut self.scratch_grad));
                self.best.copy_from_slice(&self.candidate);
                std::mem::swap(&mut self.hidden, &mut self.candidate_hidden);
                hidden = now_hidden;
                self.xi.copy_from_slice(&self.candidate);
            }
        }

        let (trajectory, braking) = if best.is_some() {
            let positions = self
                .best
                .chunks_exact(3)
                .map(Vector3::from_column_slice)
                .collect();
            (
                TimedTrajectory::from_start(request.t0, dt, v0, positions),
                None,
            )
        } else {
            let start = request.drone.position;
            let stop = feasible::braking(request.t0, dt, n, start, v0, &self.config.limits);
            for (i, p) in stop.positions.iter().enumerate() {
                self.best[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
            }
            let (reason, min_clearance_m, limits) = last;
            let rejection = Rejection {
                reason,
                plan: self.checked.clone(),
                min_clearance_m,
                limits,
            };
            (stop, Some(Box::new(rejection)))
        };
        let finite = |v: &[Vector3<f64>]| v.iter().all(|p| p.iter().all(|x| x.is_finite()));
        if !(finite(&trajectory.positions)
            && finite(&trajectory.velocities)
            && finite(&trajectory.accelerations))
        {
            return Err(PlanError::NotFinite { what: "plan" });
        }
        let final_costs =
            best.unwrap_or_else(|| objective.evaluate(&self.best, &mut self.scratch_grad));
        let clearance = path_clearance(&self.map, &self.best);
        let limits = trajectory.check_limits(&self.config.limits);
        Ok(PlanResult {
            trajectory,
            ideal_path: self.ideal.clone(),
            actor_path: self.actor.clone(),
            iterations,
            stop,
            initial_costs,
            final_costs,
            limits,
            min_clearance_m: clearance,
            collision_free: clearance >= allowed,
            safety_rounds,
            visibility_rounds,
            braking,
            compute_time_s: started.elapsed().as_secs_f64(),
        })
    }

    /// The descent's starting trajectory. Warm: the previous plan resampled at the new times,
    /// continued along a straight segment at its final velocity for the times it does not
    /// cover (snapping the tail to the ideal path instead would put a jump in it that the
    /// smoothness cost then spends many iterations undoing). Cold: the ideal path, offset so it
    /// starts at the drone and the offset fading out linearly over the horizon (also used when
    /// the previous plan does not cover `t0`). Either way point 0 is the drone's position.
    fn initialise(&mut self, request: &PlanRequest, warm_start: Option<&TimedTrajectory>) {
        let (n, dt) = (self.config.points, self.config.dt_s);
        let start = request.drone.position;
        for i in 0..n {
            let t = request.t0 + i as f64 * dt;
            let p = match warm_start {
                Some(prev) if covers(prev, request.t0) => {
                    if t <= prev.end_time() {
                        prev.position_at(t)
                    } else {
                        let last = prev.positions.len() - 1;
                        prev.positions[last] + prev.velocities[last] * (t - prev.end_time())
                    }
                }
                _ => {
                    let fade = 1.0 - i as f64 / (n - 1) as f64;
                    self.ideal[i] + (start - self.ideal[0]) * fade
                }
            };
            let p = if i == 0 { start } else { p };
            self.xi[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
        }
    }
}

/// Projects the descent's iterate `xi` within `limits` into `candidate` (from the drone's
/// state: start time, spacing and velocity), differentiates it into `checked`, and returns its
/// clearance from the map and its limit check.
fn project_and_check(
    map: &SignedDistanceMap,
    limits: &DynamicLimits,
    (t0, dt, v0): (f64, f64, Vector3<f64>),
    xi: &[f64],
    candidate: &mut [f64],
    checked: &mut TimedTrajectory,
) -> (f64, LimitCheck) {
    feasible::project(xi, v0, dt, limits, candidate);
    let clearance = path_clearance(map, candidate);
    checked.set_from_start(t0, dt, v0, candidate);
    (clearance, checked.check_limits(limits))
}

/// How long, s, replans skip the visibility pass for points a round failed to bring into view.
const UNSEEN_MEMORY_S: f64 = 1.0;

/// Marks in `hidden` the points of `xi` (after the pinned start) whose line of sight to the
/// actor enters the map, and counts them.
fn hidden_points(
    map: &SignedDistanceMap,
    xi: &[f64],
    actor: &[Vector3<f64>],
    actor_radius_m: f64,
    hidden: &mut [bool],
) -> usize {
    let mut count = 0;
    for (i, (h, a)) in hidden.iter_mut().zip(actor).enumerate() {
        *h = i > 0 && !line_of_sight_is_clear(map, &point(xi, i), a, actor_radius_m);
        count += usize::from(*h);
    }
    count
}

/// Whether `previous` can warm-start a plan at `t0`: it must have begun by then and not yet
/// ended (a stale plan extrapolated for seconds would start the descent far from anything).
fn covers(previous: &TimedTrajectory, t0: f64) -> bool {
    previous.positions.len() >= 3 && previous.t0 <= t0 && t0 < previous.end_time()
}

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

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::actor::{self, ActorSample};
use crate::banded::{BandedCholesky, BandedSymmetric};
use crate::cost::limits::LimitCost;
use crate::cost::obstacle::ObstacleCost;
use crate::cost::occlusion::OcclusionCost;
use crate::cost::shot::ShotCost;
use crate::cost::smooth::SmoothCost;
use crate::cost::SpeedWeight;
use crate::error::PlanError;
use crate::feasible;
use crate::optimizer::{covariant_descent, DescentBuffers, OptimizerConfig, StopReason};
pub use crate::safety::SafetyConfig;
use crate::safety::{path_clearance, raise_weights_near_the_map};
use crate::sdf::SignedDistanceMap;
use crate::shot::{ideal_path, Framing, Shot};
use crate::trajectory::{DynamicLimits, LimitCheck, TimedTrajectory};

/// `λ1, λ2, λ3` of `J = J_smooth + λ1 J_obs + λ2 J_occ + λ3 J_shot`, and `λ_lim` of the limit
/// penalty `J_lim` added to it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostWeights {
    pub obstacle: f64,
    pub occlusion: f64,
    pub shot: f64,
    /// `J_lim` (zero within the limits): how hard an excess is pushed back.
    pub limits: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            obstacle: 10.0,
            occlusion: 10.0,
            shot: 1.0,
            limits: 100.0,
        }
    }
}

/// `J_lim` starts at this fraction of the vehicle's limits, so the descent's plans keep a
/// little inside them and the projection has little to change.
const LIMIT_COST_AIM: f64 = 0.9;

/// Which optional terms are on (`J_smooth` always is).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnabledCosts {
    pub obstacle: bool,
    pub occlusion: bool,
    pub shot: bool,
    /// `J_lim` (off: only the projection keeps plans within the limits).
    pub limits: bool,
}

impl Default for EnabledCosts {
    fn default() -> Self {
        Self {
            obstacle: true,
            occlusion: true,
            shot: true,
            limits: true,
        }
    }
}

/// Everything a plan depends on besides the map and the request.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Trajectory points `n`, the first pinned to the drone.
    pub points: usize,
    /// Spacing of the points, s.
    pub dt_s: f64,
    pub weights: CostWeights,
    pub costs: EnabledCosts,
    /// Weight of squared velocity in `J_smooth`. Off by default: it pulls every point toward
    /// the start, so a camera following a moving actor would lag behind its shot.
    pub smooth_velocity_weight: f64,
    /// Weight of squared acceleration in `J_smooth`.
    pub smooth_acceleration_weight: f64,
    /// Margin over which the obstacle penalty ramps to zero, m.
    pub obstacle_epsilon_m: f64,
    /// Margin for the line of sight, m.
    pub occlusion_epsilon_m: f64,
    /// Quadrature samples along each camera-to-actor segment.
    pub occlusion_samples: usize,
    pub drone_radius_m: f64,
    /// Radius of the sphere the drone keeps away from the actor, m.
    pub actor_radius_m: f64,
    /// Floor of the speed weighting of `J_obs` and `J_occ`, m/s.
    #[serde(alias = "speed_floor_mps")]
    pub speed_floor_m_s: f64,
    /// Below this horizontal speed the actor's heading is held, m/s.
    #[serde(alias = "heading_hold_speed_mps")]
    pub heading_hold_speed_m_s: f64,
    /// Lowest altitude (ENU z, m) the ideal shot path may ask for. A ground actor's GPS altitude
    /// is noisy by metres; without a floor the shot's tilt above that noise can put the ideal
    /// camera position near or below the ground. None: no floor.
    #[serde(default)]
    pub min_altitude_m: Option<f64>,
    pub framing: Framing,
    pub optimizer: OptimizerConfig,
    pub limits: DynamicLimits,
    pub safety: SafetyConfig,
    /// [ms] wall-clock time a plan may take: the descent and the safety pass stop when it is
    /// spent and the best valid plan so far is returned (else a braking trajectory); the
    /// projection and checks of the last step still run.
    pub budget_ms: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            points: 101,
            dt_s: 0.1,
            weights: CostWeights::default(),
            costs: EnabledCosts::default(),
            smooth_velocity_weight: 0.0,
            smooth_acceleration_weight: 1.0,
            obstacle_epsilon_m: 2.0,
            occlusion_epsilon_m: 1.5,
            occlusion_samples: 10,
            drone_radius_m: 0.5,
            actor_radius_m: 1.0,
            speed_floor_m_s: 1.0,
            heading_hold_speed_m_s: 0.3,
            min_altitude_m: None,
            framing: Framing::default(),
            optimizer: OptimizerConfig::default(),
            limits: DynamicLimits::default(),
            safety: SafetyConfig::default(),
            budget_ms: 50.0,
        }
    }
}

impl PlannerConfig {
    /// Rejects configurations no plan could use, naming the field.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |field: &str, why: &str| Err(PlanError::Config(format!("{field}: {why}")));
        if self.points < 4 {
            return bad("points", "need at least 4");
        }
        let positive = [
            ("dt_s", self.dt_s),
            ("obstacle_epsilon_m", self.obstacle_epsilon_m),
            ("occlusion_epsilon_m", self.occlusion_epsilon_m),
            ("optimizer.eta", self.optimizer.eta),
            ("framing.actor_height_m", self.framing.actor_height_m),
            ("framing.vertical_fov_rad", self.framing.vertical_fov_rad),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, "must be a positive number");
            }
        }
        let non_negative = [
            ("weights.obstacle", self.weights.obstacle),
            ("weights.occlusion", self.weights.occlusion),
            ("weights.shot", self.weights.shot),
            ("smooth_velocity_weight", self.smooth_velocity_weight),
            (
                "smooth_acceleration_weight",
                self.smooth_acceleration_weight,
            ),
            ("drone_radius_m", self.drone_radius_m),
            ("actor_radius_m", self.actor_radius_m),
            ("speed_floor_m_s", self.speed_floor_m_s),
            ("safety.margin_m", self.safety.margin_m),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, "must be a non-negative number");
            }
        }
        if self.smooth_velocity_weight == 0.0 && self.smooth_acceleration_weight == 0.0 {
            return bad(
                "smooth_velocity_weight",
                "smoothness needs a velocity or acceleration weight",
            );
        }
        if !(self.safety.weight_factor.is_finite() && self.safety.weight_factor > 1.0) {
            return bad("safety.weight_factor", "must be a number above 1");
        }
        if self.occlusion_samples == 0 {
            return bad("occlusion_samples", "need at least 1");
        }
        if self.min_altitude_m.is_some_and(|z| !z.is_finite()) {
            return bad("min_altitude_m", "must be a finite number");
        }
        // Feasibility and the budget (issue 13).
        self.limits.validate().map_err(PlanError::Config)?;
        if !(self.budget_ms.is_finite() && self.budget_ms > 0.0) {
            return bad("budget_ms", "must be a positive number");
        }
        if !(self.weights.limits.is_finite() && self.weights.limits >= 0.0) {
            return bad("weights.limits", "must be a non-negative number");
        }
        Ok(())
    }
}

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
    last_heading: f64,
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
            last_heading: 0.0,
        })
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    pub fn map(&self) -> &Arc<SignedDistanceMap> {
        &self.map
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
        let (n, dt) = (self.config.points, self.config.dt_s);
        let times = (0..n).map(|i| request.t0 + i as f64 * dt);
        for (i, t) in times.clone().enumerate() {
            (self.actor[i], self.actor_velocity[i]) = actor::interpolate(request.actor_forecast, t);
        }
        actor::headings(
            &self.actor_velocity,
            self.config.heading_hold_speed_m_s,
            self.last_heading,
            &mut self.headings,
        );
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
        let objective = Self::objective(parts, v0, None, 1.0);
        let initial_costs = objective.evaluate(&self.xi, &mut self.scratch_grad);
        let deadline = Some(started + Duration::from_secs_f64(self.config.budget_ms * 1e-3));
        let outcome = covariant_descent(
            &mut self.xi,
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
        let round = OptimizerConfig {
            max_iterations: safety.iterations,
            ..self.config.optimizer
        };
        let mut best: Option<CostBreakdown> = None;
        let mut last = (Rejected::Collides, 0.0, LimitCheck::default());
        let (mut safety_rounds, mut limit_factor) = (0, 1.0);
        self.point_weights.fill(1.0);
        loop {
            let limits = &self.config.limits;
            feasible::project(&self.xi, v0, dt, limits, &mut self.candidate);
            let clearance = path_clearance(&self.map, &self.candidate);
            self.checked
                .set_from_start(request.t0, dt, v0, &self.candidate);
            let check = self.checked.check_limits(limits);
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
            let objective = Self::objective(parts, v0, Some(&self.point_weights), limit_factor);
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

/// Whether `previous` can warm-start a plan at `t0`: it must have begun by then and not yet
/// ended (a stale plan extrapolated for seconds would start the descent far from anything).
fn covers(previous: &TimedTrajectory, t0: f64) -> bool {
    previous.positions.len() >= 3 && previous.t0 <= t0 && t0 < previous.end_time()
}

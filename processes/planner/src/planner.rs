//! The planner the 5 Hz process and the evaluation call: one [`Planner`] per map and
//! configuration, one [`Planner::plan`] per forecast.
//!
//! Everything the descent touches is allocated in [`Planner::new`]; a plan allocates only its
//! result. The metric `M` depends on the horizon and the weights alone, so it is factored once
//! when the planner is built and reused by every plan.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::actor::{self, ActorSample};
use crate::banded::{BandedCholesky, BandedSymmetric};
use crate::cost::obstacle::ObstacleCost;
use crate::cost::occlusion::OcclusionCost;
use crate::cost::shot::ShotCost;
use crate::cost::smooth::SmoothCost;
use crate::cost::{point, SpeedWeight};
use crate::error::PlanError;
use crate::optimizer::{covariant_descent, DescentBuffers, OptimizerConfig, StopReason};
use crate::sdf::SignedDistanceMap;
use crate::shot::{ideal_path, Framing, Shot};
use crate::trajectory::{DynamicLimits, LimitCheck, TimedTrajectory};

/// `λ1, λ2, λ3` of `J = J_smooth + λ1 J_obs + λ2 J_occ + λ3 J_shot`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostWeights {
    pub obstacle: f64,
    pub occlusion: f64,
    pub shot: f64,
}

impl Default for CostWeights {
    fn default() -> Self {
        Self {
            obstacle: 10.0,
            occlusion: 10.0,
            shot: 1.0,
        }
    }
}

/// Which optional terms are on (`J_smooth` always is).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnabledCosts {
    pub obstacle: bool,
    pub occlusion: bool,
    pub shot: bool,
}

impl Default for EnabledCosts {
    fn default() -> Self {
        Self {
            obstacle: true,
            occlusion: true,
            shot: true,
        }
    }
}

/// The safety pass after the descent (see [`Planner::plan`]).
///
/// CHOMP's penalty is linear inside an (inflated) obstacle, so `J_obs` pulls a point out with a
/// force bounded by `λ1 s_i / (n-1)` however deep it is; where `J_occ` (shortening a blocked
/// sight line) and `J_shot` push harder, the descent settles inside the drone's radius. That
/// penalty is an exact penalty of each point's constraint "clearance >= drone radius": beyond a
/// finite weight (the force the other terms exert there) its minimum is feasible. So while the
/// plan comes within `margin_m` of touching the map, the obstacle weight of the points that do
/// (both ends of each segment too close) is multiplied by `weight_factor` and the descent
/// resumed from the plan for at most `iterations` steps, up to `rounds` times. Only those
/// points' weights rise, so the rest of the plan keeps its trade-offs (raising `λ1` for the
/// whole plan pushed it away from every obstacle within `ε_obs` and lost visibility).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Clearance beyond the drone radius a plan must keep from the map, or it is re-optimised
    /// with a larger obstacle weight, m. The default covers the map's own error (half a voxel
    /// of the default 0.25 m grid, more between voxel centres).
    pub margin_m: f64,
    /// Times the weights are raised at most (0: no safety pass, only the report).
    pub rounds: usize,
    /// Factor on a too-close point's obstacle weight per round.
    pub weight_factor: f64,
    /// Descent iterations per round at most.
    pub iterations: usize,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            margin_m: 0.25,
            rounds: 8,
            weight_factor: 4.0,
            iterations: 25,
        }
    }
}

/// Most trajectory points a plan may have (the planner preallocates a few arrays of this length;
/// `points = 1e9` used to abort on allocation).
pub const MAX_POINTS: usize = 10_000;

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
        if self.points > MAX_POINTS {
            return bad(
                "points",
                &format!(
                    "{} is more than the {MAX_POINTS} a plan may have",
                    self.points
                ),
            );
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
        // Beyond these the descent's steps overflow (a weight of 1e30 made every plan infinite).
        let at_most = [
            ("weights.obstacle", self.weights.obstacle, 1e6),
            ("weights.occlusion", self.weights.occlusion, 1e6),
            ("weights.shot", self.weights.shot, 1e6),
            ("smooth_velocity_weight", self.smooth_velocity_weight, 1e6),
            (
                "smooth_acceleration_weight",
                self.smooth_acceleration_weight,
                1e6,
            ),
            ("optimizer.eta", self.optimizer.eta, 1e6),
            ("dt_s", self.dt_s, 10.0),
            ("drone_radius_m", self.drone_radius_m, 100.0),
            ("actor_radius_m", self.actor_radius_m, 100.0),
            ("obstacle_epsilon_m", self.obstacle_epsilon_m, 100.0),
            ("occlusion_epsilon_m", self.occlusion_epsilon_m, 100.0),
            ("safety.margin_m", self.safety.margin_m, 100.0),
            ("speed_floor_m_s", self.speed_floor_m_s, 1e3),
            ("framing.actor_height_m", self.framing.actor_height_m, 1e3),
        ];
        for (field, v, max) in at_most {
            if v > max {
                return bad(field, &format!("{v} is more than {max}"));
            }
        }
        if self.dt_s < 1e-3 {
            return bad("dt_s", "must be at least 1 ms");
        }
        if self.framing.vertical_fov_rad >= std::f64::consts::PI {
            return bad("framing.vertical_fov_rad", "must be below pi");
        }
        if self.occlusion_samples > 1000 {
            return bad("occlusion_samples", "at most 1000");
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
    pub total: f64,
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
    /// The safety pass's multipliers of each point's obstacle term.
    point_weights: Vec<f64>,
    last_heading: f64,
}

/// The cost terms of one plan, borrowing the planner's buffers.
struct Objective<'a> {
    config: &'a PlannerConfig,
    smooth: SmoothCost,
    obstacle: ObstacleCost<'a>,
    occlusion: OcclusionCost<'a>,
    shot: ShotCost<'a>,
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
        c.total = c.smooth + w.obstacle * c.obstacle + w.occlusion * c.occlusion + w.shot * c.shot;
        c
    }
}

impl Planner {
    /// The cost terms of a plan: `point_weights` are the safety pass's multipliers of the
    /// obstacle term (`None` outside it).
    fn objective<'a>(
        config: &'a PlannerConfig,
        map: &'a SignedDistanceMap,
        actor: &'a [Vector3<f64>],
        ideal: &'a [Vector3<f64>],
        start_velocity: Vector3<f64>,
        point_weights: Option<&'a [f64]>,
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
        let objective =
            Self::objective(&self.config, &self.map, &self.actor, &self.ideal, v0, None);
        let initial_costs = objective.evaluate(&self.xi, &mut self.scratch_grad);
        let mut outcome = covariant_descent(
            &mut self.xi,
            &self.metric,
            &self.config.optimizer,
            &mut self.buffers,
            &mut |xi, grad| objective.evaluate(xi, grad).total,
        );
        let mut iterations = outcome.iterations;

        // Safety pass: raise the obstacle weight of the points too close to the map until the
        // plan clears it by the drone radius plus the margin (or by as much as its pinned
        // start does, if that is less).
        let safety = self.config.safety;
        let start_clearance = self.map.distance(&request.drone.position);
        let needed = (self.config.drone_radius_m + safety.margin_m).min(start_clearance);
        let mut clearance = path_clearance(&self.map, &self.xi);
        let mut safety_rounds = 0;
        let round = OptimizerConfig {
            max_iterations: safety.iterations,
            ..self.config.optimizer
        };
        self.point_weights.fill(1.0);
        while self.config.costs.obstacle && clearance < needed && safety_rounds < safety.rounds {
            safety_rounds += 1;
            raise_weights_near_the_map(
                &self.map,
                &self.xi,
                needed,
                safety.weight_factor,
                &mut self.point_weights,
            );
            let objective = Self::objective(
                &self.config,
                &self.map,
                &self.actor,
                &self.ideal,
                v0,
                Some(&self.point_weights),
            );
            outcome = covariant_descent(
                &mut self.xi,
                &self.metric,
                &round,
                &mut self.buffers,
                &mut |xi, grad| objective.evaluate(xi, grad).total,
            );
            iterations += outcome.iterations;
            clearance = path_clearance(&self.map, &self.xi);
        }
        let objective =
            Self::objective(&self.config, &self.map, &self.actor, &self.ideal, v0, None);
        let final_costs = objective.evaluate(&self.xi, &mut self.scratch_grad);

        let positions = self
            .xi
            .chunks_exact(3)
            .map(Vector3::from_column_slice)
            .collect();
        let trajectory = TimedTrajectory::from_positions(request.t0, dt, positions);
        let limits = trajectory.check_limits(&self.config.limits);
        Ok(PlanResult {
            trajectory,
            ideal_path: self.ideal.clone(),
            actor_path: self.actor.clone(),
            iterations,
            stop: outcome.stop,
            initial_costs,
            final_costs,
            limits,
            min_clearance_m: clearance,
            collision_free: clearance
                >= self
                    .config
                    .drone_radius_m
                    .min(start_clearance - START_TOLERANCE_M),
            safety_rounds,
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

/// Smallest map distance along the piecewise-linear path through the points of `xi`, each
/// segment sampled at most half a voxel apart (the interpolated map is smooth within a voxel,
/// so a closer pass between samples is off by a small fraction of the voxel).
fn path_clearance(map: &SignedDistanceMap, xi: &[f64]) -> f64 {
    let start = map.distance(&point(xi, 0));
    (0..xi.len() / 3 - 1)
        .map(|i| segment_clearance(map, &point(xi, i), &point(xi, i + 1)))
        .fold(start, f64::min)
}

/// Smallest map distance on the segment `a`-`b` (excluding `a`), sampled at half a voxel.
fn segment_clearance(map: &SignedDistanceMap, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let step = 0.5 * map.grid().voxel_size;
    let length = (b - a).norm();
    if !length.is_finite() {
        return f64::NEG_INFINITY;
    }
    // A segment of a plan is a few metres; one of kilometres is checked more coarsely rather
    // than for ever.
    let samples = (length / step).ceil().clamp(1.0, MAX_SEGMENT_SAMPLES) as usize;
    (1..=samples)
        .map(|k| map.distance(&a.lerp(b, k as f64 / samples as f64)))
        .fold(f64::INFINITY, f64::min)
}

/// Most samples of one segment in [`segment_clearance`].
const MAX_SEGMENT_SAMPLES: f64 = 100_000.0;

/// Multiplies by `factor` the obstacle weight of both ends of every segment that comes closer
/// than `needed` to the map (the pinned start has no weight to raise).
fn raise_weights_near_the_map(
    map: &SignedDistanceMap,
    xi: &[f64],
    needed: f64,
    factor: f64,
    weights: &mut [f64],
) {
    let mut raised_last = false;
    for i in 0..weights.len() - 1 {
        if segment_clearance(map, &point(xi, i), &point(xi, i + 1)) < needed {
            if i > 0 && !raised_last {
                weights[i] *= factor;
            }
            weights[i + 1] *= factor;
            raised_last = true;
        } else {
            raised_last = false;
        }
    }
}

/// Whether `previous` can warm-start a plan at `t0`: it must have begun by then and not yet
/// ended (a stale plan extrapolated for seconds would start the descent far from anything).
fn covers(previous: &TimedTrajectory, t0: f64) -> bool {
    previous.positions.len() >= 3 && previous.t0 <= t0 && t0 < previous.end_time()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use world::geometry::{Primitive, Sphere};

    #[test]
    fn clearance_counts_a_sphere_cut_between_two_plan_points() {
        let grid = GridSpec::from_bounds(
            Vector3::new(-5.0, -5.0, -5.0),
            Vector3::new(5.0, 5.0, 5.0),
            0.25,
        )
        .unwrap();
        let sphere = Primitive::Sphere(Sphere {
            center: Vector3::zeros(),
            radius: 1.0,
        });
        let map = SignedDistanceMap::from_primitives(grid, &[sphere], 5.0).unwrap();
        // Both points are 2 m from the surface; the segment between them passes 0.2 m from it.
        let (a, b) = (Vector3::new(-2.7, 1.2, 0.0), Vector3::new(2.7, 1.2, 0.0));
        assert!(map.distance(&a) > 1.9 && map.distance(&b) > 1.9);
        let xi: Vec<f64> = [a, b].iter().flat_map(|p| [p.x, p.y, p.z]).collect();
        let clearance = path_clearance(&map, &xi);
        assert!((clearance - 0.2).abs() < 0.1, "clearance {clearance}");
    }
}

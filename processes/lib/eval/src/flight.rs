//! Flying one world with one cost setting: a single 10 s plan from a perfect forecast (the
//! paper's Table 1), or receding-horizon replanning at 5 Hz from the forecaster's Kalman filter
//! fed with noisy GPS fixes (closer to real flight).

use std::sync::Arc;

use forecaster::{Fix, Forecaster, ForecasterConfig};
use nalgebra::Vector3;
use planner::{
    ActorSample, DroneState, Framing, PlanRequest, Planner, PlannerConfig, Shot, SignedDistanceMap,
    TimedTrajectory,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::error::EvalError;
use crate::metrics::PathSample;
use crate::world::{ideal_camera, World};

/// Which optional costs the planner uses (`J_smooth` and `J_shot` are always on).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CostSetting {
    /// `J_occ + J_obs`.
    OcclusionAndObstacle,
    /// `J_obs` alone.
    ObstacleOnly,
}

impl CostSetting {
    pub const ALL: [CostSetting; 2] = [Self::OcclusionAndObstacle, Self::ObstacleOnly];

    pub fn label(self) -> &'static str {
        match self {
            Self::OcclusionAndObstacle => "J_occ + J_obs",
            Self::ObstacleOnly => "J_obs",
        }
    }

    /// `base` with this setting's terms switched on and off.
    pub fn apply(self, base: &PlannerConfig) -> PlannerConfig {
        let mut c = *base;
        c.costs.obstacle = true;
        c.costs.shot = true;
        c.costs.occlusion = self == Self::OcclusionAndObstacle;
        c
    }
}

/// The actor's GPS as the receding-horizon mode sees it: white noise on the true centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsNoise {
    /// Horizontal standard deviation per axis, m.
    pub h_std_m: f64,
    /// Vertical standard deviation, m.
    pub v_std_m: f64,
    /// Fix rate, Hz.
    pub rate_hz: f64,
    /// Fixes fed to the filter before the first plan, s (so it has a velocity).
    pub warmup_s: f64,
}

impl Default for GpsNoise {
    /// A consumer GPS module on the actor (the forecaster's own tests use the same figures).
    fn default() -> Self {
        Self {
            h_std_m: 1.5,
            v_std_m: 3.0,
            rate_hz: 5.0,
            warmup_s: 2.0,
        }
    }
}

/// What the receding-horizon mode needs beyond the planner.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecedingConfig {
    /// Length of the flight, s.
    pub duration_s: f64,
    /// Replanning rate, Hz.
    pub replan_hz: f64,
    pub gps: GpsNoise,
    #[serde(skip)]
    pub forecaster: ForecasterConfig,
}

impl Default for RecedingConfig {
    fn default() -> Self {
        Self {
            duration_s: 20.0,
            replan_hz: 5.0,
            gps: GpsNoise::default(),
            forecaster: ForecasterConfig::default(),
        }
    }
}

/// A flown (or, in single mode, planned) camera path and what the planner spent on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Flight {
    pub samples: Vec<PathSample>,
    /// Wall-clock time of every plan, s.
    pub plan_times_s: Vec<f64>,
    /// Descent iterations of every plan.
    pub iterations: Vec<usize>,
    /// Whether every plan stayed within the planner's dynamic limits.
    pub within_limits: bool,
    /// Plans (as flown: a refused plan's braking trajectory) within the planner's speed,
    /// acceleration and jerk limits, from the drone's velocity at their start.
    pub plans_within_limits: usize,
    /// Plans whose descent came within the safety margin of the map, so that the planner's
    /// safety pass raised the obstacle weight.
    pub safety_passes: usize,
    /// Plans the planner refused (not collision-free against its map, or beyond the limits)
    /// and replaced by a braking trajectory. The planner process publishes that braking
    /// trajectory; both modes fly it.
    pub refused_plans: usize,
    /// The first refused plan, as the planner last tried it, with the truth at its times (to
    /// see what the planner would have flown).
    pub first_refused: Option<Vec<PathSample>>,
}

/// Everything a flight shares between its cost settings.
pub struct Scene<'a> {
    pub world: &'a World,
    pub map: Arc<SignedDistanceMap>,
    pub shot: &'a Shot,
    pub framing: &'a Framing,
}

impl Scene<'_> {
    /// Point `i` of `tr` with the truth at its time.
    fn truth(&self, tr: &TimedTrajectory, i: usize) -> PathSample {
        let t = tr.t0 + i as f64 * tr.dt;
        PathSample {
            t_s: t,
            drone_m: tr.positions[i],
            drone_vel_m_s: tr.velocities[i],
            drone_acc_m_s2: tr.accelerations[i],
            actor_centre_m: self.world.actor.position_at(t),
            ideal_m: ideal_camera(&self.world.actor, self.shot, self.framing, t),
        }
    }

    /// Every point of `tr` with the truth at its time.
    fn path(&self, tr: &TimedTrajectory) -> Vec<PathSample> {
        (0..tr.positions.len()).map(|i| self.truth(tr, i)).collect()
    }

    /// The drone starts on `ξ_shot` at t = 0, moving with it.
    fn start_state(&self) -> DroneState {
        let h = 1e-3;
        let at = |t| ideal_camera(&self.world.actor, self.shot, self.framing, t);
        DroneState {
            position: self.world.drone_start,
            velocity: (at(h) - at(-h)) / (2.0 * h),
        }
    }

    fn plan_error(
        &self,
        setting: CostSetting,
        t: f64,
    ) -> impl Fn(planner::PlanError) -> EvalError + '_ {
        move |source| EvalError::Plan {
            spheres: self.world.spheres,
            index: self.world.index,
            setting: setting.label(),
            t,
            source,
        }
    }
}

/// One plan over the horizon from t = 0 with the true actor path as the forecast.
pub fn single_plan(
    scene: &Scene,
    setting: CostSetting,
    base: &PlannerConfig,
) -> Result<Flight, EvalError> {
    let config = setting.apply(base);
    let horizon = (config.points - 1) as f64 * config.dt_s;
    let forecast = scene.world.actor.samples(0.0, horizon, config.dt_s);
    let mut planner =
        Planner::new(scene.map.clone(), config).map_err(scene.plan_error(setting, 0.0))?;
    let result = planner
        .plan(
            &PlanRequest {
                t0: 0.0,
                drone: scene.start_state(),
                actor_forecast: &forecast,
                shot: scene.shot,
            },
            None,
        )
        .map_err(scene.plan_error(setting, 0.0))?;
    Ok(Flight {
        samples: scene.path(&result.trajectory),
        plan_times_s: vec![result.compute_time_s],
        iterations: vec![result.iterations],
        within_limits: result.limits.within_limits,
        plans_within_limits: usize::from(result.limits.within_limits),
        safety_passes: usize::from(result.safety_rounds > 0),
        refused_plans: usize::from(result.braking.is_some()),
        first_refused: result.braking.map(|r| scene.path(&r.plan)),
    })
}

/// Replans at `replan_hz` for `duration_s`, each time from the forecaster's 10 s forecast after
/// the newest noisy fix, warm-started from the previous plan; between replans the drone flies
/// the previous plan exactly. `noise_seed` fixes the GPS noise (the same for both settings, so
/// they are compared on the same fixes).
pub fn receding_horizon(
    scene: &Scene,
    setting: CostSetting,
    base: &PlannerConfig,
    receding: &RecedingConfig,
    noise_seed: [u8; 32],
) -> Result<Flight, EvalError> {
    let config = setting.apply(base);
    let mut planner =
        Planner::new(scene.map.clone(), config).map_err(scene.plan_error(setting, 0.0))?;
    let mut forecaster = Forecaster::new(&receding.forecaster);
    let mut rng = ChaCha8Rng::from_seed(noise_seed);
    let gps = &receding.gps;
    let (h_noise, v_noise) = (
        Normal::new(0.0, gps.h_std_m).expect("finite std"),
        Normal::new(0.0, gps.v_std_m).expect("finite std"),
    );
    let mut feed = |forecaster: &mut Forecaster, t: f64| {
        let truth = scene.world.actor.position_at(t);
        let noise = Vector3::new(
            h_noise.sample(&mut rng),
            h_noise.sample(&mut rng),
            v_noise.sample(&mut rng),
        );
        // Every fix is finite with non-negative accuracy, so the filter cannot refuse it.
        let _ = forecaster.on_fix(&Fix {
            t_s: t,
            pos_enu_m: truth + noise,
            h_std_m: gps.h_std_m,
            v_std_m: gps.v_std_m,
        });
    };
    let fix_dt = 1.0 / gps.rate_hz;
    let warmup_fixes = (gps.warmup_s * gps.rate_hz).round() as usize;
    for k in (1..=warmup_fixes).rev() {
        feed(&mut forecaster, -(k as f64) * fix_dt);
    }

    let replan_dt = 1.0 / receding.replan_hz;
    let replans = (receding.duration_s * receding.replan_hz).round() as usize;
    let mut flight = Flight {
        samples: Vec::new(),
        plan_times_s: Vec::with_capacity(replans),
        iterations: Vec::with_capacity(replans),
        within_limits: true,
        plans_within_limits: 0,
        safety_passes: 0,
        refused_plans: 0,
        first_refused: None,
    };
    let mut next_fix = 0.0;
    let mut drone = scene.start_state();
    let mut previous: Option<TimedTrajectory> = None;
    for k in 0..replans {
        let t = k as f64 * replan_dt;
        while next_fix <= t + 1e-9 {
            feed(&mut forecaster, next_fix);
            next_fix += fix_dt;
        }
        let forecast: Vec<ActorSample> = forecaster
            .forecast()
            .ok_or(EvalError::NoForecast {
                spheres: scene.world.spheres,
                index: scene.world.index,
                t,
            })?
            .iter()
            .map(|s| ActorSample {
                t: s.t_s,
                position: s.pos_enu_m,
                velocity: s.vel_enu_m_s,
            })
            .collect();
        let result = planner
            .plan(
                &PlanRequest {
                    t0: t,
                    drone,
                    actor_forecast: &forecast,
                    shot: scene.shot,
                },
                previous.as_ref(),
            )
            .map_err(scene.plan_error(setting, t))?;
        flight.plan_times_s.push(result.compute_time_s);
        flight.iterations.push(result.iterations);
        flight.within_limits &= result.limits.within_limits;
        flight.plans_within_limits += usize::from(result.limits.within_limits);
        flight.safety_passes += usize::from(result.safety_rounds > 0);
        // As the planner process: a refused plan's braking trajectory is flown (and the next
        // plan starts cold).
        let refused = result.braking.is_some();
        if let Some(r) = result.braking.filter(|_| flight.first_refused.is_none()) {
            flight.first_refused = Some(scene.path(&r.plan));
        }
        flight.refused_plans += usize::from(refused);
        let tr = result.trajectory;
        let t_next = t + replan_dt;
        let flown_until = if k + 1 == replans {
            t_next + 1e-9
        } else {
            t_next - 1e-9
        };
        for i in 0..tr.positions.len() {
            if tr.t0 + i as f64 * tr.dt > flown_until {
                break;
            }
            flight.samples.push(scene.truth(&tr, i));
        }
        drone = DroneState {
            position: tr.position_at(t_next),
            velocity: velocity_at(&tr, t_next),
        };
        previous = (!refused).then_some(tr);
    }
    Ok(flight)
}

/// Velocity of `tr` at `t` by linear interpolation of its sampled velocities.
fn velocity_at(tr: &TimedTrajectory, t: f64) -> Vector3<f64> {
    let last = (tr.velocities.len() - 1) as f64;
    let u = ((t - tr.t0) / tr.dt).clamp(0.0, last);
    let i = (u.floor() as usize).min(tr.velocities.len() - 2);
    tr.velocities[i].lerp(&tr.velocities[i + 1], u - i as f64)
}

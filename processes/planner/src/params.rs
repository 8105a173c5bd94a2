//! What the 5 Hz planner process needs beyond the algorithm: its params in the system TOML, and
//! the conversions between bus messages and the planner's types. Still free of IPC: the process's
//! `main.rs` only moves these between the bus and [`crate::Planner`].

use std::path::Path;

use nalgebra::Vector3;
use rt_config::ParamError;
use serde::Deserialize;

use crate::actor::ActorSample;
use crate::error::ScenarioError;
use crate::grid::GridSpec;
use crate::map::BuildDistanceMap;
use crate::sdf::SignedDistanceMap;
use crate::shot::{Framing, Shot, ShotParams, ShotScale};
use crate::trajectory::TimedTrajectory;
use crate::PlannerConfig;
use world::MapSpec;

/// `[planner.params]` of the system configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerParams {
    /// The world's map, loaded at start-up (relative paths from the config file). Absent:
    /// free space (no obstacle cost; occlusion only by nothing).
    #[serde(default)]
    pub map: Option<MapSpec>,
    /// The optimiser, costs, weights, horizon (`points` x `dt_s`) and limits.
    #[serde(default)]
    pub planner: PlannerConfig,
    /// The shot filmed until a `shot` message arrives.
    #[serde(default = "default_shot")]
    pub shot: Shot,
    /// [ms] a forecast older than this (from its first sample) is stale: hold position.
    #[serde(default = "default_forecast_age")]
    pub max_forecast_age_ms: f64,
    /// [ms] a vehicle state older than this is stale: hold position.
    #[serde(default = "default_state_age")]
    pub max_state_age_ms: f64,
}

fn default_shot() -> Shot {
    Shot::Static {
        params: ShotParams {
            scale: ShotScale::Long,
            phi_rel_rad: std::f64::consts::FRAC_PI_2,
            theta_rel_rad: 0.35,
            screen_x: 0.5,
            screen_y: 0.5,
        },
    }
}
fn default_forecast_age() -> f64 {
    1000.0
}
fn default_state_age() -> f64 {
    500.0
}

impl rt_config::Params for PlannerParams {
    /// Checks what serde cannot: the offending key below `planner.params` and why.
    fn validate(&self) -> Result<(), ParamError> {
        self.planner
            .validate()
            .map_err(|e| ParamError::new("planner", e.to_string()))?;
        if self.planner.points > shared_types::MAX_HORIZON_POINTS {
            return Err(ParamError::new(
                "planner.points",
                format!(
                    "{} exceeds the {} a trajectory message carries",
                    self.planner.points,
                    shared_types::MAX_HORIZON_POINTS
                ),
            ));
        }
        self.shot
            .validate("shot")
            .map_err(|e| ParamError::new(e.field, e.message))?;
        for (key, v) in [
            ("max_forecast_age_ms", self.max_forecast_age_ms),
            ("max_state_age_ms", self.max_state_age_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ParamError::new(
                    key,
                    format!("must be a positive number, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

impl PlannerParams {
    /// The distance map: built (or read from its cache) from `map`, or free space.
    pub fn build_map(&self, config_file: &Path) -> Result<SignedDistanceMap, ScenarioError> {
        match &self.map {
            Some(spec) => spec.build(config_file).map(|(map, _)| map),
            None => {
                let grid = GridSpec::from_bounds(
                    Vector3::new(-1.0, -1.0, -1.0),
                    Vector3::new(1.0, 1.0, 1.0),
                    0.5,
                )
                .map_err(|e| ScenarioError::Field {
                    path: config_file.into(),
                    field: "planner.params.map".into(),
                    message: e.to_string(),
                })?;
                SignedDistanceMap::from_primitives(grid, &[], 5.0).map_err(|e| {
                    ScenarioError::Field {
                        path: config_file.into(),
                        field: "planner.params.map".into(),
                        message: e.to_string(),
                    }
                })
            }
        }
    }
}

/// The forecast message as planner samples on the plan's clock (seconds of CLOCK_MONOTONIC).
pub fn forecast_samples(f: &shared_types::ActorForecast, out: &mut Vec<ActorSample>) {
    out.clear();
    let t0 = f.t0_ns as f64 * 1e-9;
    for i in 0..f.n as usize {
        out.push(ActorSample {
            t: t0 + i as f64 * f.dt_s,
            position: f.pos_enu_m[i].into(),
            velocity: f.vel_enu_m_s[i].into(),
        });
    }
}

/// The planner's shot for a `shot` message: the message carries the camera-actor distance,
/// which becomes the shot scale that gives it under the configured framing.
pub fn shot_from_message(m: &shared_types::Shot, framing: &Framing) -> Shot {
    let fraction =
        framing.actor_height_m / (2.0 * m.distance_m * (0.5 * framing.vertical_fov_rad).tan());
    let params = ShotParams {
        scale: ShotScale::Fraction(fraction),
        phi_rel_rad: m.phi_rel_rad,
        theta_rel_rad: m.theta_rel_rad,
        screen_x: m.sp_x,
        screen_y: m.sp_y,
    };
    let t_start = m.stamp.t_origin_ns as f64 * 1e-9;
    let dynamic = |orbit: f64, dolly: f64, tilt: f64| Shot::Dynamic {
        params,
        t_start,
        orbit_rate_rad_s: orbit,
        dolly_rate_m_s: dolly,
        tilt_rate_rad_s: tilt,
    };
    match shared_types::ShotMotion::from_u8(m.motion) {
        Some(shared_types::ShotMotion::Orbit) => dynamic(m.rate, 0.0, 0.0),
        Some(shared_types::ShotMotion::Dolly) => dynamic(0.0, m.rate, 0.0),
        Some(shared_types::ShotMotion::Crane) => dynamic(0.0, 0.0, m.rate),
        Some(shared_types::ShotMotion::Static) | None => Shot::Static { params },
    }
}

/// Blends from the shot being filmed to a new one over `duration_s` from `t_now`.
pub fn transition(from: Shot, to: Shot, t_now: f64, duration_s: f64) -> Shot {
    if duration_s <= 0.0 {
        return to;
    }
    Shot::Transition {
        from: Box::new(from),
        to: Box::new(to),
        t_start: t_now,
        duration_s,
    }
}

/// Writes `tr` into a trajectory message, yaw facing the actor at each point.
pub fn fill_message(
    tr: &TimedTrajectory,
    actor: &[Vector3<f64>],
    m: &mut shared_types::Trajectory,
) {
    let n = tr.positions.len().min(shared_types::MAX_HORIZON_POINTS);
    m.t_start_ns = (tr.t0 * 1e9).round() as u64;
    m.dt_s = tr.dt;
    m.n = n as u32;
    m.hold = 0;
    for i in 0..n {
        m.pos_enu_m[i] = tr.positions[i].into();
        m.vel_enu_m_s[i] = tr.velocities[i].into();
        m.acc_enu_m_s2[i] = tr.accelerations[i].into();
        let to_actor = actor
            .get(i)
            .map_or(Vector3::zeros(), |a| a - tr.positions[i]);
        m.yaw_enu_rad[i] = if to_actor.xy().norm() > 1e-3 {
            to_actor.y.atan2(to_actor.x)
        } else {
            0.0
        };
    }
}

/// A hold-position trajectory: `n` points at `pos` from `t_start_ns`, zero velocity, yaw kept.
pub fn fill_hold(
    pos: [f64; 3],
    yaw: f64,
    t_start_ns: u64,
    n: usize,
    dt_s: f64,
    m: &mut shared_types::Trajectory,
) {
    let n = n.clamp(1, shared_types::MAX_HORIZON_POINTS);
    m.t_start_ns = t_start_ns;
    m.dt_s = dt_s;
    m.n = n as u32;
    m.hold = 1;
    for i in 0..n {
        m.pos_enu_m[i] = pos;
        m.vel_enu_m_s[i] = [0.0; 3];
        m.acc_enu_m_s2[i] = [0.0; 3];
        m.yaw_enu_rad[i] = yaw;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shot_message_distance_survives_the_conversion_to_a_shot_scale() {
        let framing = Framing::default();
        let mut m: shared_types::Shot = <shared_types::Shot as shared_types::Message>::zeroed();
        m.distance_m = 12.0;
        m.phi_rel_rad = 1.0;
        m.sp_x = 0.33;
        m.sp_y = 0.5;
        let shot = shot_from_message(&m, &framing);
        let g = shot.geometry_at(0.0, &framing);
        assert!((g.distance_m - 12.0).abs() < 1e-9, "{g:?}");
        assert_eq!(g.screen_x, 0.33);
        m.motion = shared_types::ShotMotion::Orbit as u8;
        m.rate = 0.2;
        assert!(
            matches!(shot_from_message(&m, &framing), Shot::Dynamic { orbit_rate_rad_s, .. } if orbit_rate_rad_s == 0.2)
        );
    }

    #[test]
    fn default_params_are_valid_and_build_free_space() {
        let p: PlannerParams = toml::from_str("").unwrap();
        rt_config::Params::validate(&p).unwrap();
        let map = p.build_map(Path::new("x.toml")).unwrap();
        assert!(map.distance(&Vector3::new(0.0, 0.0, 0.0)) > 1.0);
    }
}

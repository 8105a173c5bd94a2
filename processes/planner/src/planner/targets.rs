//! The second phase: what the plan aims at. The actor's path at the plan's times, the actor's
//! heading (held while it stands, across plans), and the ideal camera path `ξ_shot` the shot
//! asks for along it, kept above the altitude floor.

use nalgebra::Vector3;

use super::PlanRequest;
use crate::actor;
use crate::config::PlannerConfig;
use crate::shot::ideal_path;

/// The actor's heading across plans: which it was, and where the actor stood when it was last
/// held.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct HeadingHold {
    last_heading: f64,
    /// None: the actor is moving.
    held_at: Option<Vector3<f64>>,
}

impl HeadingHold {
    /// Writes the actor's heading at each point into `headings`: its velocity's while it moves
    /// faster than the hold speed, else the last heading held. Once held, the heading follows
    /// the velocity again only when the actor has also left the place where it stopped by
    /// [`PlannerConfig::heading_hold_distance_m`].
    pub fn headings(
        &mut self,
        config: &PlannerConfig,
        actor_start: Vector3<f64>,
        velocities: &[Vector3<f64>],
        headings: &mut [f64],
    ) {
        let hold_speed = config.heading_hold_speed_m_s;
        let left = self
            .held_at
            .is_none_or(|at| (actor_start - at).xy().norm() >= config.heading_hold_distance_m);
        actor::headings(
            velocities,
            if left { hold_speed } else { f64::INFINITY },
            self.last_heading,
            headings,
        );
        if left && velocities[0].xy().norm() > hold_speed {
            self.held_at = None;
        } else if left {
            // Stopped (again), here.
            self.held_at = Some(actor_start);
        }
        self.last_heading = headings[0];
    }
}

/// The plan's targets at its `n` times.
#[derive(Debug, Clone)]
pub(super) struct Targets {
    pub actor: Vec<Vector3<f64>>,
    pub actor_velocity: Vec<Vector3<f64>>,
    pub headings: Vec<f64>,
    /// `ξ_shot`.
    pub ideal: Vec<Vector3<f64>>,
}

impl Targets {
    pub fn new(n: usize) -> Self {
        Self {
            actor: vec![Vector3::zeros(); n],
            actor_velocity: vec![Vector3::zeros(); n],
            headings: vec![0.0; n],
            ideal: vec![Vector3::zeros(); n],
        }
    }

    /// Samples the forecast at the plan's times, the headings through `hold`, and the ideal
    /// path of the request's shot, no point of it below [`PlannerConfig::min_altitude_m`].
    pub fn build(&mut self, request: &PlanRequest, config: &PlannerConfig, hold: &mut HeadingHold) {
        let (n, dt) = (config.points, config.dt_s);
        let times = (0..n).map(|i| request.t0 + i as f64 * dt);
        for (i, t) in times.clone().enumerate() {
            (self.actor[i], self.actor_velocity[i]) = actor::interpolate(request.actor_forecast, t);
        }
        hold.headings(
            config,
            self.actor[0],
            &self.actor_velocity,
            &mut self.headings,
        );
        ideal_path(
            request.shot,
            &config.framing,
            times,
            &self.actor,
            &self.headings,
            &mut self.ideal,
        );
        if let Some(floor) = config.min_altitude_m {
            for p in &mut self.ideal {
                p.z = p.z.max(floor);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::FRAC_PI_2;

    use super::*;
    use crate::planner::test_scene::Scene;

    fn config() -> PlannerConfig {
        PlannerConfig {
            heading_hold_distance_m: 1.0,
            ..PlannerConfig::default()
        }
    }

    /// Headings of an actor at `at` whose velocity is `v` at every point.
    fn heading(hold: &mut HeadingHold, at: [f64; 3], v: [f64; 3]) -> f64 {
        let mut out = [0.0; 4];
        hold.headings(
            &config(),
            Vector3::from(at),
            &[Vector3::from(v); 4],
            &mut out,
        );
        out[0]
    }

    #[test]
    fn a_moving_actor_faces_along_its_velocity() {
        let mut hold = HeadingHold::default();
        let h = heading(&mut hold, [0.0; 3], [0.0, 3.0, 0.0]);
        assert!((h - FRAC_PI_2).abs() < 1e-12, "{h}");
    }

    #[test]
    fn a_stopped_actor_keeps_its_heading_through_velocity_noise_until_it_walks_away() {
        let mut hold = HeadingHold::default();
        heading(&mut hold, [0.0; 3], [0.0, 3.0, 0.0]);
        // Stops: the heading is held there.
        assert!((heading(&mut hold, [0.0; 3], [0.0; 3]) - FRAC_PI_2).abs() < 1e-12);
        // Its filtered velocity wanders past the hold speed, eastward, within the hold distance.
        let noisy = heading(&mut hold, [0.3, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert!((noisy - FRAC_PI_2).abs() < 1e-12, "{noisy}");
        // Walking east and 1 m away from where it stopped, it faces east.
        let walked = heading(&mut hold, [1.5, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert!(walked.abs() < 1e-12, "{walked}");
    }

    #[test]
    fn the_ideal_path_keeps_above_the_altitude_floor() {
        let scene = Scene::open();
        let low = PlannerConfig::default();
        let mut targets = Targets::new(low.points);
        targets.build(&scene.request(), &low, &mut HeadingHold::default());
        let lowest = targets
            .ideal
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        let floor = lowest + 2.0;
        let floored = PlannerConfig {
            min_altitude_m: Some(floor),
            ..low
        };
        targets.build(&scene.request(), &floored, &mut HeadingHold::default());
        assert!(targets.ideal.iter().all(|p| p.z >= floor));
        assert!(targets.ideal.iter().any(|p| p.z == floor));
        // The actor's own path is not raised.
        assert!((targets.actor[0].z - 1.0).abs() < 1e-12);
    }
}

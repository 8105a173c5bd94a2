//! The director: which shot the drone films. It turns the shot described in the configuration
//! (the planner's own shot format: a scale, a line-of-action angle, a tilt, a screen position,
//! optionally a motion) into the `shot` message that the planner flies and the tracker frames.
//!
//! Pure: no IPC, no clock. The operator's commands in flight (issue "Operator and ecosystem")
//! arrive here as further shots.

use cinepilot_planner::{Framing, Shot};
use rt_config::ParamError;
use serde::Deserialize;
use shared_types::{ActorKind, ShotMotion};

/// `[director.params]` of the system configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DirectorParams {
    /// The shot to film from the start.
    pub shot: Shot,
    /// What the actor is, for the tracker's choice among detections.
    #[serde(default = "person")]
    pub actor: ActorName,
    /// The actor's size and the camera's field of view, to turn a shot scale into a distance.
    #[serde(default)]
    pub framing: FramingParams,
    /// [s] blend time from the shot being filmed to this one.
    #[serde(default)]
    pub transition_s: f64,
}

fn person() -> ActorName {
    ActorName::Person
}

/// An actor kind by name in the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorName {
    Person,
    Car,
    Bicycle,
    Motorcycle,
}

impl From<ActorName> for ActorKind {
    fn from(a: ActorName) -> Self {
        match a {
            ActorName::Person => ActorKind::Person,
            ActorName::Car => ActorKind::Car,
            ActorName::Bicycle => ActorKind::Bicycle,
            ActorName::Motorcycle => ActorKind::Motorcycle,
        }
    }
}

/// The framing in configuration units (degrees).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FramingParams {
    /// [m] the actor's height.
    pub actor_height_m: f64,
    /// [deg] the camera's vertical field of view.
    pub vertical_fov_deg: f64,
}

impl Default for FramingParams {
    fn default() -> Self {
        let f = Framing::default();
        Self {
            actor_height_m: f.actor_height_m,
            vertical_fov_deg: f.vertical_fov_rad.to_degrees(),
        }
    }
}

impl FramingParams {
    pub fn framing(&self) -> Framing {
        Framing {
            actor_height_m: self.actor_height_m,
            vertical_fov_rad: self.vertical_fov_deg.to_radians(),
        }
    }
}

impl DirectorParams {
    /// Checks what serde cannot, returning the key below `director.params` and why; on success
    /// the message the director publishes.
    pub fn message(&self) -> Result<shared_types::Shot, ParamError> {
        let f = &self.framing;
        if !(f.actor_height_m.is_finite() && f.actor_height_m > 0.0 && f.actor_height_m < 50.0) {
            return Err(ParamError::new(
                "framing.actor_height_m",
                format!("{} is not a height in (0, 50) m", f.actor_height_m),
            ));
        }
        if !(f.vertical_fov_deg > 1.0 && f.vertical_fov_deg < 170.0) {
            return Err(ParamError::new(
                "framing.vertical_fov_deg",
                format!("{} is outside (1, 170) degrees", f.vertical_fov_deg),
            ));
        }
        if !(self.transition_s.is_finite() && (0.0..=600.0).contains(&self.transition_s)) {
            return Err(ParamError::new(
                "transition_s",
                format!("{} is outside 0..=600 s", self.transition_s),
            ));
        }
        let m = shot_message(
            &self.shot,
            &f.framing(),
            self.actor.into(),
            self.transition_s,
        )
        .map_err(|why| ParamError::new("shot", why))?;
        shared_types::Message::validate(&m)
            .map_err(|e| ParamError::new(format!("shot ({})", e.field), e.reason))?;
        Ok(m)
    }
}

/// The `shot` message for `shot`: its scale becomes a camera–actor distance for `framing`, its
/// motion one of the message's motions. A shot whose parameters change in more than one way at
/// once, or a timed transition, has no message form: the director sends shots one at a time.
pub fn shot_message(
    shot: &Shot,
    framing: &Framing,
    actor: ActorKind,
    transition_s: f64,
) -> Result<shared_types::Shot, String> {
    let (params, motion, rate) = match shot {
        Shot::Static { params } => (params, ShotMotion::Static, 0.0),
        Shot::Dynamic {
            params,
            orbit_rate_rad_s,
            dolly_rate_m_s,
            tilt_rate_rad_s,
            ..
        } => {
            let moving: Vec<(ShotMotion, f64)> = [
                (ShotMotion::Orbit, *orbit_rate_rad_s),
                (ShotMotion::Dolly, *dolly_rate_m_s),
                (ShotMotion::Crane, *tilt_rate_rad_s),
            ]
            .into_iter()
            .filter(|(_, r)| *r != 0.0)
            .collect();
            match moving.as_slice() {
                [] => (params, ShotMotion::Static, 0.0),
                [(m, r)] => (params, *m, *r),
                _ => {
                    return Err(
                        "a dynamic shot that orbits, dollies or cranes at once has no message \
                         form: give one rate"
                            .into(),
                    )
                }
            }
        }
        Shot::Transition { .. } => {
            return Err(
                "a transition is the director's to make: give the shot to end on and \
                 `transition_s`"
                    .into(),
            )
        }
    };
    let mut m = <shared_types::Shot as shared_types::Message>::zeroed();
    m.distance_m = params.scale.distance(framing);
    m.phi_rel_rad = params.phi_rel_rad;
    m.theta_rel_rad = params.theta_rel_rad;
    m.sp_x = params.screen_x;
    m.sp_y = params.screen_y;
    m.rate = rate;
    m.transition_s = transition_s;
    m.motion = motion as u8;
    m.actor_kind = actor as u8;
    Ok(m)
}

/// The director's params are valid when they make a shot message.
impl rt_config::Params for DirectorParams {
    fn validate(&self) -> Result<(), ParamError> {
        self.message().map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(text: &str) -> DirectorParams {
        toml::from_str(text).unwrap()
    }

    const SIDE: &str = r#"
[shot]
type = "static"
params = { scale = { fraction = 0.16 }, phi_rel_rad = 1.5708, theta_rel_rad = 0.35, screen_x = 0.5, screen_y = 0.4 }
"#;

    #[test]
    fn a_static_shot_becomes_the_distance_that_gives_its_scale() {
        let m = params(SIDE).message().unwrap();
        // 1.8 m tall at 16 % of a 60 degree frame: 1.8 / (2 d tan 30) = 0.16.
        let d = 1.8 / (2.0 * 0.16 * 30f64.to_radians().tan());
        assert!((m.distance_m - d).abs() < 1e-9, "{}", m.distance_m);
        assert_eq!(
            (m.sp_x, m.sp_y, m.motion),
            (0.5, 0.4, ShotMotion::Static as u8)
        );
        assert_eq!(m.actor_kind, ActorKind::Person as u8);
    }

    #[test]
    fn the_planner_reads_back_the_shot_the_director_sent() {
        let p = params(SIDE);
        let m = p.message().unwrap();
        let back = cinepilot_planner::params::shot_from_message(&m, &p.framing.framing());
        let (a, b) = (
            p.shot.geometry_at(0.0, &Framing::default()),
            back.geometry_at(0.0, &Framing::default()),
        );
        assert!((a.distance_m - b.distance_m).abs() < 1e-9);
        assert_eq!(
            (a.phi_rel_rad, a.theta_rel_rad),
            (b.phi_rel_rad, b.theta_rel_rad)
        );
    }

    #[test]
    fn an_orbit_is_sent_with_its_rate() {
        let p = params(
            r#"actor = "bicycle"
[shot]
type = "dynamic"
params = { scale = "long", phi_rel_rad = 1.0, theta_rel_rad = 0.3 }
orbit_rate_rad_s = 0.1
"#,
        );
        let m = p.message().unwrap();
        assert_eq!((m.motion, m.rate), (ShotMotion::Orbit as u8, 0.1));
        assert_eq!(m.actor_kind, ActorKind::Bicycle as u8);
    }

    #[test]
    fn a_shot_with_two_motions_is_refused_naming_the_key() {
        let p = params(
            r#"[shot]
type = "dynamic"
params = { scale = "long", phi_rel_rad = 1.0, theta_rel_rad = 0.3 }
orbit_rate_rad_s = 0.1
dolly_rate_m_s = -0.5
"#,
        );
        let ParamError { key, why } = p.message().unwrap_err();
        assert_eq!(key, "shot");
        assert!(why.contains("one rate"), "{why}");
    }

    #[test]
    fn an_absurd_scale_or_field_of_view_is_refused() {
        let p = params(&SIDE.replace("0.16", "0.0001"));
        let key = p.message().unwrap_err().key;
        assert!(key.starts_with("shot (distance_m)"), "{key}");
        let p = params(&format!("{SIDE}\n[framing]\nvertical_fov_deg = 0.0\n"));
        assert_eq!(p.message().unwrap_err().key, "framing.vertical_fov_deg");
    }
}

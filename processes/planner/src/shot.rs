//! Shots: the cinematography parameters of the paper's figure 3 and the ideal camera path
//! `ξ_shot` they define around the actor's forecast.
//!
//! Conventions: the camera sits at `a + d [cos θ cos(ψ + φ), cos θ sin(ψ + φ), sin θ]` where `a`
//! is the actor, `ψ` the actor's heading (ENU yaw), `φ = phi_rel` the line-of-action angle
//! (0: in front of the actor looking back at them, π/2: on the actor's left, π: behind),
//! `θ = theta_rel` the tilt (positive: camera above the actor looking down) and `d` the
//! distance that makes the actor fill the shot scale's fraction of the image height.
//! Angles are radians. The screen position is carried for the gimbal; it does not move the drone.

use std::f64::consts::PI;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use world::angle::wrap_pi;

/// How large the actor appears: the fraction of the image height the actor's projection fills.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShotScale {
    /// The actor fills 5 % of the frame height: landscape with a figure.
    ExtremeLong,
    /// 15 %: the actor in their surroundings.
    Long,
    /// 30 %.
    Medium,
    /// 60 %: as close as a drone sensibly flies to a person.
    CloseUp,
    /// An explicit fraction in (0, 1].
    Fraction(f64),
}

impl ShotScale {
    pub fn fraction(self) -> f64 {
        match self {
            ShotScale::ExtremeLong => 0.05,
            ShotScale::Long => 0.15,
            ShotScale::Medium => 0.3,
            ShotScale::CloseUp => 0.6,
            ShotScale::Fraction(f) => f,
        }
    }

    /// Camera-to-actor distance, m, for a pinhole camera: an object of height `h` at distance
    /// `d` spans `h / (2 d tan(fov/2))` of the image height.
    pub fn distance(self, framing: &Framing) -> f64 {
        framing.actor_height_m / (2.0 * self.fraction() * (0.5 * framing.vertical_fov_rad).tan())
    }
}

/// What the shot scale is measured against: the actor's size and the camera's lens.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Framing {
    pub actor_height_m: f64,
    pub vertical_fov_rad: f64,
}

impl Default for Framing {
    fn default() -> Self {
        Self {
            actor_height_m: 1.8,
            vertical_fov_rad: 60f64.to_radians(),
        }
    }
}

fn screen_centre() -> f64 {
    0.5
}

/// The parameters of a static shot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShotParams {
    pub scale: ShotScale,
    /// Line-of-action angle relative to the actor's heading, rad.
    pub phi_rel_rad: f64,
    /// Tilt, rad, positive above the actor.
    pub theta_rel_rad: f64,
    /// Desired horizontal screen position of the actor, 0..1 (for the gimbal).
    #[serde(default = "screen_centre")]
    pub screen_x: f64,
    /// Desired vertical screen position of the actor, 0..1 (for the gimbal).
    #[serde(default = "screen_centre")]
    pub screen_y: f64,
}

/// A shot's parameters resolved at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShotGeometry {
    pub distance_m: f64,
    pub phi_rel_rad: f64,
    pub theta_rel_rad: f64,
    pub screen_x: f64,
    pub screen_y: f64,
}

/// Tilt stays off the vertical, where the line-of-action angle would lose its meaning.
const MAX_TILT_RAD: f64 = 0.5 * PI - 0.05;
/// A dolly never brings the camera closer than this, m.
const MIN_DISTANCE_M: f64 = 1.0;

/// A shot: static, dynamic (parameters moving at constant rates) or a smooth transition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Shot {
    Static {
        params: ShotParams,
    },
    /// From `t_start` (s) the parameters move: an orbit (`orbit_rate_rad_s`), a dolly in or out
    /// (`dolly_rate_m_s`, negative moves in), a crane up or down (`tilt_rate_rad_s`).
    Dynamic {
        params: ShotParams,
        #[serde(default)]
        t_start: f64,
        #[serde(default)]
        orbit_rate_rad_s: f64,
        #[serde(default)]
        dolly_rate_m_s: f64,
        #[serde(default)]
        tilt_rate_rad_s: f64,
    },
    /// Blends `from` into `to` with a smoothstep over `duration_s` starting at `t_start`:
    /// distance and screen position linearly in the blend factor, angles along the shorter arc.
    Transition {
        from: Box<Shot>,
        to: Box<Shot>,
        t_start: f64,
        duration_s: f64,
    },
}

impl Shot {
    /// The parameters at time `t`, s.
    pub fn geometry_at(&self, t: f64, framing: &Framing) -> ShotGeometry {
        match self {
            Shot::Static { params } => ShotGeometry {
                distance_m: params.scale.distance(framing),
                phi_rel_rad: params.phi_rel_rad,
                theta_rel_rad: params.theta_rel_rad.clamp(-MAX_TILT_RAD, MAX_TILT_RAD),
                screen_x: params.screen_x,
                screen_y: params.screen_y,
            },
            Shot::Dynamic {
                params,
                t_start,
                orbit_rate_rad_s,
                dolly_rate_m_s,
                tilt_rate_rad_s,
            } => {
                let dt = (t - t_start).max(0.0);
                ShotGeometry {
                    distance_m: (params.scale.distance(framing) + dolly_rate_m_s * dt)
                        .max(MIN_DISTANCE_M),
                    phi_rel_rad: wrap_pi(params.phi_rel_rad + orbit_rate_rad_s * dt),
                    theta_rel_rad: (params.theta_rel_rad + tilt_rate_rad_s * dt)
                        .clamp(-MAX_TILT_RAD, MAX_TILT_RAD),
                    screen_x: params.screen_x,
                    screen_y: params.screen_y,
                }
            }
            Shot::Transition {
                from,
                to,
                t_start,
                duration_s,
            } => {
                let (a, b) = (from.geometry_at(t, framing), to.geometry_at(t, framing));
                let x = if *duration_s > 0.0 {
                    ((t - t_start) / duration_s).clamp(0.0, 1.0)
                } else if t >= *t_start {
                    1.0
                } else {
                    0.0
                };
                let s = x * x * (3.0 - 2.0 * x);
                let lerp = |u: f64, v: f64| u + s * (v - u);
                ShotGeometry {
                    distance_m: lerp(a.distance_m, b.distance_m),
                    phi_rel_rad: wrap_pi(
                        a.phi_rel_rad + s * wrap_pi(b.phi_rel_rad - a.phi_rel_rad),
                    ),
                    theta_rel_rad: lerp(a.theta_rel_rad, b.theta_rel_rad),
                    screen_x: lerp(a.screen_x, b.screen_x),
                    screen_y: lerp(a.screen_y, b.screen_y),
                }
            }
        }
    }
}

/// A shot field that is not a usable number: its path (`shot.params.scale`) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ShotError {
    pub field: String,
    pub message: String,
}

fn shot_error(at: &str, name: &str, message: String) -> ShotError {
    ShotError {
        field: format!("{at}.{name}"),
        message,
    }
}

impl ShotParams {
    /// Refuses parameters no camera position follows from, naming the field under `at`.
    pub fn validate(&self, at: &str) -> Result<(), ShotError> {
        let f = self.scale.fraction();
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            return Err(shot_error(
                at,
                "scale",
                format!("the actor's share of the frame must be in (0, 1], got {f}"),
            ));
        }
        for (name, v) in [
            ("phi_rel_rad", self.phi_rel_rad),
            ("theta_rel_rad", self.theta_rel_rad),
        ] {
            if !v.is_finite() {
                return Err(shot_error(
                    at,
                    name,
                    format!("must be a finite angle, got {v}"),
                ));
            }
        }
        for (name, v) in [("screen_x", self.screen_x), ("screen_y", self.screen_y)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(shot_error(at, name, format!("must be in 0..1, got {v}")));
            }
        }
        Ok(())
    }
}

impl Shot {
    /// Refuses a shot whose parameters, rates or times are not usable numbers, naming the field
    /// under `at` (`shot.params.scale`, `shot.to.duration_s`).
    pub fn validate(&self, at: &str) -> Result<(), ShotError> {
        let finite = |name: &str, v: f64| {
            if v.is_finite() {
                Ok(())
            } else {
                Err(shot_error(
                    at,
                    name,
                    format!("must be a finite number, got {v}"),
                ))
            }
        };
        match self {
            Shot::Static { params } => params.validate(&format!("{at}.params")),
            Shot::Dynamic {
                params,
                t_start: start,
                orbit_rate_rad_s: orbit,
                dolly_rate_m_s: dolly,
                tilt_rate_rad_s: tilt,
            } => {
                params.validate(&format!("{at}.params"))?;
                [
                    ("t_start", start),
                    ("orbit_rate_rad_s", orbit),
                    ("dolly_rate_m_s", dolly),
                    ("tilt_rate_rad_s", tilt),
                ]
                .into_iter()
                .try_for_each(|(name, v)| finite(name, *v))
            }
            Shot::Transition {
                from,
                to,
                t_start: start,
                duration_s,
            } => {
                from.validate(&format!("{at}.from"))?;
                to.validate(&format!("{at}.to"))?;
                finite("t_start", *start)?;
                if !(duration_s.is_finite() && *duration_s >= 0.0) {
                    return Err(shot_error(
                        at,
                        "duration_s",
                        format!("must be a non-negative number of seconds, got {duration_s}"),
                    ));
                }
                Ok(())
            }
        }
    }
}

impl ShotGeometry {
    /// The camera position for an actor at `actor` with heading `heading_rad`.
    pub fn camera_position(&self, actor: &Vector3<f64>, heading_rad: f64) -> Vector3<f64> {
        let az = heading_rad + self.phi_rel_rad;
        let (ct, st) = (self.theta_rel_rad.cos(), self.theta_rel_rad.sin());
        actor + Vector3::new(ct * az.cos(), ct * az.sin(), st) * self.distance_m
    }
}

/// Fills `out[i]` with `ξ_shot` at `times[i]`, for actor positions and headings at those times.
pub fn ideal_path(
    shot: &Shot,
    framing: &Framing,
    times: impl Iterator<Item = f64>,
    actor: &[Vector3<f64>],
    headings: &[f64],
    out: &mut [Vector3<f64>],
) {
    for (((t, a), h), o) in times.zip(actor).zip(headings).zip(out.iter_mut()) {
        *o = shot.geometry_at(t, framing).camera_position(a, *h);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(scale: ShotScale) -> ShotParams {
        ShotParams {
            scale,
            phi_rel_rad: 0.5 * PI,
            theta_rel_rad: 0.0,
            screen_x: 0.5,
            screen_y: 0.5,
        }
    }

    #[test]
    fn shot_scale_distance_makes_the_actor_fill_the_fraction_of_the_frame() {
        let f = Framing::default();
        let d = ShotScale::Fraction(0.25).distance(&f);
        let projected = f.actor_height_m / (2.0 * d * (0.5 * f.vertical_fov_rad).tan());
        assert!((projected - 0.25).abs() < 1e-12);
        assert!(ShotScale::ExtremeLong.distance(&f) > ShotScale::Long.distance(&f));
        assert!(ShotScale::Long.distance(&f) > ShotScale::CloseUp.distance(&f));
    }

    #[test]
    fn side_shot_puts_the_camera_on_the_actors_left() {
        let shot = Shot::Static {
            params: side(ShotScale::Long),
        };
        let g = shot.geometry_at(0.0, &Framing::default());
        let cam = g.camera_position(&Vector3::new(1.0, 2.0, 0.0), 0.0);
        assert!((cam - Vector3::new(1.0, 2.0 + g.distance_m, 0.0)).norm() < 1e-9);
    }

    #[test]
    fn orbit_advances_the_line_of_action_at_its_rate() {
        let shot = Shot::Dynamic {
            params: side(ShotScale::Long),
            t_start: 1.0,
            orbit_rate_rad_s: 0.2,
            dolly_rate_m_s: -0.5,
            tilt_rate_rad_s: 0.0,
        };
        let f = Framing::default();
        let g0 = shot.geometry_at(0.5, &f);
        let g = shot.geometry_at(3.0, &f);
        assert!((g.phi_rel_rad - (0.5 * PI + 0.4)).abs() < 1e-12);
        assert!((g0.distance_m - g.distance_m - 1.0).abs() < 1e-12);
    }

    #[test]
    fn crane_raises_the_tilt_at_its_rate_and_stops_short_of_vertical() {
        let shot = Shot::Dynamic {
            params: side(ShotScale::Medium),
            t_start: 0.0,
            orbit_rate_rad_s: 0.0,
            dolly_rate_m_s: 0.0,
            tilt_rate_rad_s: 0.1,
        };
        let f = Framing::default();
        assert!((shot.geometry_at(2.0, &f).theta_rel_rad - 0.2).abs() < 1e-12);
        let high = shot.geometry_at(100.0, &f);
        assert!(high.theta_rel_rad < 0.5 * PI);
        let cam = high.camera_position(&Vector3::zeros(), 0.0);
        assert!(cam.z > 0.99 * high.distance_m);
    }

    #[test]
    fn transition_blends_smoothly_along_the_shorter_arc() {
        let mut a = side(ShotScale::Long);
        a.phi_rel_rad = 3.0;
        let mut b = side(ShotScale::Long);
        b.phi_rel_rad = -3.0;
        let shot = Shot::Transition {
            from: Box::new(Shot::Static { params: a }),
            to: Box::new(Shot::Static { params: b }),
            t_start: 1.0,
            duration_s: 2.0,
        };
        let f = Framing::default();
        assert_eq!(shot.geometry_at(0.0, &f).phi_rel_rad, 3.0);
        assert!((shot.geometry_at(3.5, &f).phi_rel_rad + 3.0).abs() < 1e-12);
        // Halfway the blend crosses ±π, not 0.
        let mid = shot.geometry_at(2.0, &f).phi_rel_rad;
        assert!(mid.abs() > 3.0, "{mid}");
        // Smoothstep: slow at the ends.
        let early = wrap_pi(shot.geometry_at(1.1, &f).phi_rel_rad - 3.0).abs();
        assert!(early < 0.02, "{early}");
    }

    #[test]
    fn shots_deserialise_from_json() {
        let s: Shot = serde_json::from_str(
            r#"{"type":"dynamic","params":{"scale":{"fraction":0.2},"phi_rel_rad":0,"theta_rel_rad":0.3},"orbit_rate_rad_s":0.1}"#,
        )
        .unwrap();
        assert!(matches!(s, Shot::Dynamic { orbit_rate_rad_s, .. } if orbit_rate_rad_s == 0.1));
        let bad = serde_json::from_str::<Shot>(
            r#"{"type":"static","params":{"scale":"long","phi_rel_rad":0,"theta_rel_rad":0,"zoom":2}}"#,
        );
        assert!(bad.unwrap_err().to_string().contains("zoom"));
    }
}

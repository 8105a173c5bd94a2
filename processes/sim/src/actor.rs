//! A scripted actor: a walker, runner, cyclist or car moving in the horizontal plane and
//! following the terrain.
//!
//! The actor is a unicycle (heading and speed). Each script pattern gives a desired heading and
//! speed over time; the actor turns toward the heading no faster than its kind's turn-rate and
//! lateral-acceleration limits allow and changes speed within its acceleration limits, so its
//! motion is smooth. A small seeded wander (first-order Gauss-Markov on speed and heading) makes
//! tracks look human rather than ruled; the same seed gives the same track.

use nalgebra::{Vector2, Vector3};
use rand::{rngs::StdRng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;

use world::angle::wrap_pi;

/// Height of the ground [m] at an ENU (x east, y north) position [m].
pub type Terrain = dyn Fn(f64, f64) -> f64 + Send;

/// How the actor moves (the `kind` key of `[sim.actor]`): walking, running, cycling or driving,
/// each with its own motion limits. What the actor is, on the bus, is `shared_types::ActorKind`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MotionKind {
    #[default]
    Walk,
    Run,
    Bicycle,
    Car,
}

/// Typical motion limits of a motion kind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KindLimits {
    pub cruise_speed_m_s: f64,
    pub max_speed_m_s: f64,
    pub max_accel_m_s2: f64,
    pub max_decel_m_s2: f64,
    pub max_turn_rate_rad_s: f64,
    pub max_lateral_accel_m_s2: f64,
}

impl MotionKind {
    pub fn limits(self) -> KindLimits {
        let (cruise, max, accel, decel, turn_deg, lateral) = match self {
            Self::Walk => (1.4, 2.2, 1.0, 1.5, 120.0, 2.0),
            Self::Run => (3.5, 6.0, 2.0, 3.0, 90.0, 4.0),
            Self::Bicycle => (6.0, 12.0, 1.5, 3.0, 45.0, 3.0),
            Self::Car => (12.0, 30.0, 3.0, 6.0, 30.0, 4.0),
        };
        KindLimits {
            cruise_speed_m_s: cruise,
            max_speed_m_s: max,
            max_accel_m_s2: accel,
            max_decel_m_s2: decel,
            max_turn_rate_rad_s: f64::to_radians(turn_deg),
            max_lateral_accel_m_s2: lateral,
        }
    }
}

/// A point of a timed waypoint list.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// When to be there [s, script time].
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
}

/// How the actor moves; speeds default to the kind's cruise speed.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum Pattern {
    /// (Braces so that unknown keys in its table are refused, as for the other variants.)
    Straight {},
    /// Constant turn rate, counter-clockwise positive.
    Curve { turn_rate_deg_s: f64 },
    /// Alternates `angle_deg` left and right of the start heading every `leg_s`.
    ZigZag { leg_s: f64, angle_deg: f64 },
    /// Moves for `go_s`, stands for `stop_s`, and again.
    StopAndGo { go_s: f64, stop_s: f64 },
    /// Straight, then turns round at `after_s` and comes back.
    UTurn { after_s: f64 },
    /// Reaches each point at its time (as far as the speed limit allows), then stops.
    Waypoints { points: Vec<Waypoint> },
}

/// Random wander on top of the pattern.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Wander {
    /// Std dev of the speed variation, as a fraction of the commanded speed.
    pub speed_std_frac: f64,
    /// Std dev of the heading variation [deg].
    pub heading_std_deg: f64,
    /// Correlation time of both [s].
    pub correlation_s: f64,
}

impl Default for Wander {
    fn default() -> Self {
        Self {
            speed_std_frac: 0.05,
            heading_std_deg: 3.0,
            correlation_s: 5.0,
        }
    }
}

/// The actor's script (`[sim.actor]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorScript {
    #[serde(default)]
    pub kind: MotionKind,
    /// Start position, east and north [m].
    #[serde(default)]
    pub start_enu_m: [f64; 2],
    /// Start heading [deg], 0 = east, counter-clockwise positive.
    #[serde(default)]
    pub heading_deg: f64,
    /// Commanded speed [m/s]; the kind's cruise speed when absent.
    #[serde(default, alias = "speed_mps")]
    pub speed_m_s: Option<f64>,
    pub pattern: Pattern,
    #[serde(default)]
    pub wander: Wander,
    #[serde(default)]
    pub seed: u64,
}

impl Default for ActorScript {
    fn default() -> Self {
        Self {
            kind: MotionKind::Walk,
            start_enu_m: [0.0, 0.0],
            heading_deg: 0.0,
            speed_m_s: None,
            pattern: Pattern::Straight {},
            wander: Wander::default(),
            seed: 0,
        }
    }
}

/// A script that cannot run; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("actor script: `{field}`: {reason}")]
pub struct ScriptError {
    pub field: &'static str,
    pub reason: String,
}

/// The actor's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorState {
    pub t_s: f64,
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_m_s: Vector3<f64>,
    /// [rad], 0 = east, counter-clockwise positive.
    pub heading_rad: f64,
    pub speed_m_s: f64,
}

/// Gain of the heading loop toward the pattern's heading [1/s].
const HEADING_GAIN: f64 = 2.0;

/// The simulated actor.
#[derive(Debug, Clone)]
pub struct Actor {
    script: ActorScript,
    limits: KindLimits,
    cruise: f64,
    t: f64,
    xy: Vector2<f64>,
    z: f64,
    vz: f64,
    heading: f64,
    speed: f64,
    rng: StdRng,
    wander_speed: f64,
    wander_heading: f64,
    next_waypoint: usize,
}

impl Actor {
    /// Places the actor at its start on `terrain`, standing.
    pub fn new(script: ActorScript, terrain: &Terrain) -> Result<Self, ScriptError> {
        validate(&script)?;
        let limits = script.kind.limits();
        let cruise = script.speed_m_s.unwrap_or(limits.cruise_speed_m_s);
        let [x, y] = script.start_enu_m;
        Ok(Self {
            limits,
            cruise,
            t: 0.0,
            xy: Vector2::new(x, y),
            z: terrain(x, y),
            vz: 0.0,
            heading: wrap_pi(script.heading_deg.to_radians()),
            speed: 0.0,
            rng: StdRng::seed_from_u64(script.seed),
            wander_speed: 0.0,
            wander_heading: 0.0,
            next_waypoint: 0,
            script,
        })
    }

    pub fn state(&self) -> ActorState {
        let dir = Vector2::new(self.heading.cos(), self.heading.sin()) * self.speed;
        ActorState {
            t_s: self.t,
            pos_enu_m: Vector3::new(self.xy.x, self.xy.y, self.z),
            vel_enu_m_s: Vector3::new(dir.x, dir.y, self.vz),
            heading_rad: self.heading,
            speed_m_s: self.speed,
        }
    }

    /// Advances `dt` seconds.
    pub fn step(&mut self, dt: f64, terrain: &Terrain) {
        let (heading_cmd, speed_cmd) = self.pattern_command();
        self.advance_wander(dt);
        let heading_cmd = heading_cmd + self.wander_heading;
        let speed_cmd =
            (speed_cmd * (1.0 + self.wander_speed)).clamp(0.0, self.limits.max_speed_m_s);

        let l = &self.limits;
        let dv = speed_cmd - self.speed;
        self.speed += dv.clamp(-l.max_decel_m_s2 * dt, l.max_accel_m_s2 * dt);
        let max_turn = l
            .max_turn_rate_rad_s
            .min(l.max_lateral_accel_m_s2 / self.speed.max(0.1));
        let turn = (HEADING_GAIN * wrap_pi(heading_cmd - self.heading)).clamp(-max_turn, max_turn);
        self.heading = wrap_pi(self.heading + turn * dt);

        self.xy += Vector2::new(self.heading.cos(), self.heading.sin()) * self.speed * dt;
        let z = terrain(self.xy.x, self.xy.y);
        self.vz = (z - self.z) / dt;
        self.z = z;
        self.t += dt;
    }

    /// The pattern's heading and speed at the current time.
    fn pattern_command(&mut self) -> (f64, f64) {
        let h0 = self.script.heading_deg.to_radians();
        let t = self.t;
        match &self.script.pattern {
            Pattern::Straight {} => (h0, self.cruise),
            Pattern::Curve { turn_rate_deg_s } => {
                // Lead the heading by the loop's lag so the turn rate is the commanded one.
                let w = turn_rate_deg_s.to_radians();
                (h0 + w * t + w / HEADING_GAIN, self.cruise)
            }
            Pattern::ZigZag { leg_s, angle_deg } => {
                let side = if (t / leg_s).floor() as i64 % 2 == 0 {
                    1.0
                } else {
                    -1.0
                };
                (h0 + side * angle_deg.to_radians(), self.cruise)
            }
            Pattern::StopAndGo { go_s, stop_s } => {
                let moving = t.rem_euclid(go_s + stop_s) < *go_s;
                (h0, if moving { self.cruise } else { 0.0 })
            }
            Pattern::UTurn { after_s } => (
                if t < *after_s {
                    h0
                } else {
                    h0 + std::f64::consts::PI
                },
                self.cruise,
            ),
            Pattern::Waypoints { points } => {
                // Advance past reached points; the arrival radius grows with speed.
                let radius = (self.speed * 0.5).max(0.5);
                while points
                    .get(self.next_waypoint)
                    .is_some_and(|w| (Vector2::new(w.x_m, w.y_m) - self.xy).norm() < radius)
                {
                    self.next_waypoint += 1;
                }
                match points.get(self.next_waypoint) {
                    None => (self.heading, 0.0),
                    Some(w) => {
                        let to = Vector2::new(w.x_m, w.y_m) - self.xy;
                        let time_left = (w.t_s - t).max(0.1);
                        (to.y.atan2(to.x), to.norm() / time_left)
                    }
                }
            }
        }
    }

    fn advance_wander(&mut self, dt: f64) {
        let w = &self.script.wander;
        let phi = (-dt / w.correlation_s).exp();
        let k = (1.0 - phi * phi).sqrt();
        let (ns, nh): (f64, f64) = (
            StandardNormal.sample(&mut self.rng),
            StandardNormal.sample(&mut self.rng),
        );
        self.wander_speed = phi * self.wander_speed + k * w.speed_std_frac * ns;
        self.wander_heading = phi * self.wander_heading + k * w.heading_std_deg.to_radians() * nh;
    }
}

fn validate(s: &ActorScript) -> Result<(), ScriptError> {
    let bad = |field: &'static str, reason: &str| {
        Err(ScriptError {
            field,
            reason: reason.into(),
        })
    };
    if !(s.start_enu_m.iter().all(|c| c.is_finite()) && s.heading_deg.is_finite()) {
        return bad("start_enu_m/heading_deg", "must be finite");
    }
    let max = s.kind.limits().max_speed_m_s;
    if let Some(v) = s.speed_m_s {
        if !(v.is_finite() && (0.0..=max).contains(&v)) {
            return bad(
                "speed_m_s",
                &format!("must be within 0..={max} m/s for {:?}", s.kind),
            );
        }
    }
    let w = &s.wander;
    if !(w.speed_std_frac >= 0.0 && w.heading_std_deg >= 0.0 && w.correlation_s > 0.0) {
        return bad("wander", "std devs must be >= 0 and correlation_s > 0");
    }
    match &s.pattern {
        Pattern::Straight {} => Ok(()),
        Pattern::Curve { turn_rate_deg_s } if !turn_rate_deg_s.is_finite() => {
            bad("pattern.turn_rate_deg_s", "must be finite")
        }
        Pattern::ZigZag { leg_s, angle_deg } if !(*leg_s > 0.0 && angle_deg.is_finite()) => {
            bad("pattern", "zig_zag needs leg_s > 0 and a finite angle_deg")
        }
        Pattern::StopAndGo { go_s, stop_s } if !(*go_s > 0.0 && *stop_s >= 0.0) => {
            bad("pattern", "stop_and_go needs go_s > 0 and stop_s >= 0")
        }
        Pattern::UTurn { after_s } if after_s.is_nan() || *after_s < 0.0 => {
            bad("pattern.after_s", "must be >= 0")
        }
        Pattern::Waypoints { points } => {
            let finite = points
                .iter()
                .all(|w| w.t_s.is_finite() && w.x_m.is_finite() && w.y_m.is_finite());
            let ordered = points.windows(2).all(|p| p[1].t_s > p[0].t_s);
            if points.is_empty() || !finite || !ordered {
                bad(
                    "pattern.points",
                    "needs finite points with strictly increasing t_s",
                )
            } else {
                Ok(())
            }
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;

    fn flat(_: f64, _: f64) -> f64 {
        0.0
    }

    fn script(kind: MotionKind, pattern: Pattern) -> ActorScript {
        ActorScript {
            kind,
            pattern,
            seed: 7,
            ..ActorScript::default()
        }
    }

    /// Runs for `seconds`, returning the states every step.
    fn run(s: ActorScript, seconds: f64) -> Vec<ActorState> {
        let mut a = Actor::new(s, &flat).unwrap();
        (0..(seconds / DT).round() as usize)
            .map(|_| {
                a.step(DT, &flat);
                a.state()
            })
            .collect()
    }

    #[test]
    fn speeds_stay_in_range_and_near_cruise_for_every_kind() {
        for kind in [
            MotionKind::Walk,
            MotionKind::Run,
            MotionKind::Bicycle,
            MotionKind::Car,
        ] {
            let l = kind.limits();
            let zig = Pattern::ZigZag {
                leg_s: 8.0,
                angle_deg: 30.0,
            };
            let states = run(script(kind, zig), 120.0);
            let after_start = &states[2000..];
            let max = after_start.iter().map(|s| s.speed_m_s).fold(0.0, f64::max);
            let mean =
                after_start.iter().map(|s| s.speed_m_s).sum::<f64>() / after_start.len() as f64;
            assert!(max <= l.max_speed_m_s, "{kind:?}: {max}");
            // Wander is 5 % of the speed: the mean stays within 5 % of cruise.
            assert!(
                (mean / l.cruise_speed_m_s - 1.0).abs() < 0.05,
                "{kind:?}: mean {mean}"
            );
        }
    }

    #[test]
    fn acceleration_is_bounded_by_the_kind_limits() {
        for kind in [MotionKind::Walk, MotionKind::Car] {
            let l = kind.limits();
            let bound = l
                .max_accel_m_s2
                .max(l.max_decel_m_s2)
                .hypot(l.max_lateral_accel_m_s2);
            let states = run(
                script(
                    kind,
                    Pattern::StopAndGo {
                        go_s: 10.0,
                        stop_s: 5.0,
                    },
                ),
                60.0,
            );
            let zig = run(
                script(
                    kind,
                    Pattern::ZigZag {
                        leg_s: 5.0,
                        angle_deg: 60.0,
                    },
                ),
                60.0,
            );
            for s in [states, zig] {
                for w in s.windows(2) {
                    let a = (w[1].vel_enu_m_s - w[0].vel_enu_m_s).norm() / DT;
                    assert!(a <= bound * 1.01, "{kind:?}: {a} m/s² at {} s", w[1].t_s);
                }
            }
        }
    }

    #[test]
    fn u_turn_reverses_heading() {
        let s = ActorScript {
            heading_deg: 90.0,
            ..script(MotionKind::Run, Pattern::UTurn { after_s: 10.0 })
        };
        let states = run(s, 30.0);
        let before = states[999].heading_rad;
        let after = states.last().unwrap();
        assert!(wrap_pi(before - std::f64::consts::FRAC_PI_2).abs() < 0.15);
        assert!(wrap_pi(after.heading_rad - before - std::f64::consts::PI).abs() < 0.15);
        assert!(
            after.vel_enu_m_s.y < -3.0,
            "running back south: {:?}",
            after.vel_enu_m_s
        );
    }

    #[test]
    fn stop_and_go_comes_to_a_full_stop_and_moves_again() {
        let states = run(
            script(
                MotionKind::Bicycle,
                Pattern::StopAndGo {
                    go_s: 10.0,
                    stop_s: 6.0,
                },
            ),
            30.0,
        );
        // Braking from 6 m/s at 3 m/s² takes 2 s: stopped from 12 s to 16 s.
        for s in &states[1250..1600] {
            assert_eq!(s.speed_m_s, 0.0, "at {} s", s.t_s);
        }
        assert!(states[2500].speed_m_s > 5.0);
    }

    #[test]
    fn curve_turns_at_the_commanded_rate() {
        let wander = Wander {
            speed_std_frac: 0.0,
            heading_std_deg: 0.0,
            ..Wander::default()
        };
        let s = ActorScript {
            wander,
            ..script(
                MotionKind::Walk,
                Pattern::Curve {
                    turn_rate_deg_s: 10.0,
                },
            )
        };
        let states = run(s, 40.0);
        let turned = wrap_pi(states[2499].heading_rad - states[1999].heading_rad);
        assert!(
            (turned - 50f64.to_radians()).abs() < 0.01,
            "{}",
            turned.to_degrees()
        );
    }

    #[test]
    fn waypoints_are_reached_on_time() {
        let points = vec![
            Waypoint {
                t_s: 10.0,
                x_m: 10.0,
                y_m: 0.0,
            },
            Waypoint {
                t_s: 20.0,
                x_m: 10.0,
                y_m: 12.0,
            },
        ];
        let states = run(
            script(MotionKind::Walk, Pattern::Waypoints { points }),
            30.0,
        );
        let at = |t: f64| states[(t / DT).round() as usize - 1].pos_enu_m;
        assert!(
            (at(10.0) - Vector3::new(10.0, 0.0, 0.0)).norm() < 1.5,
            "{:?}",
            at(10.0)
        );
        assert!(
            (at(20.0) - Vector3::new(10.0, 12.0, 0.0)).norm() < 1.5,
            "{:?}",
            at(20.0)
        );
        assert!(
            states.last().unwrap().speed_m_s < 0.01,
            "stops after the last point"
        );
    }

    #[test]
    fn same_seed_gives_the_same_track_and_another_seed_another() {
        let zig = || {
            script(
                MotionKind::Walk,
                Pattern::ZigZag {
                    leg_s: 4.0,
                    angle_deg: 20.0,
                },
            )
        };
        let a = run(zig(), 20.0);
        let b = run(zig(), 20.0);
        let c = run(ActorScript { seed: 8, ..zig() }, 20.0);
        assert_eq!(a, b);
        assert_ne!(a.last().unwrap().pos_enu_m, c.last().unwrap().pos_enu_m);
    }

    #[test]
    fn actor_follows_the_terrain() {
        let slope = |x: f64, _: f64| 0.1 * x;
        let mut a = Actor::new(script(MotionKind::Run, Pattern::Straight {}), &slope).unwrap();
        for _ in 0..1000 {
            a.step(DT, &slope);
        }
        let s = a.state();
        assert!((s.pos_enu_m.z - 0.1 * s.pos_enu_m.x).abs() < 1e-12);
        assert!((s.vel_enu_m_s.z - 0.1 * s.vel_enu_m_s.x).abs() < 0.05);
    }

    #[test]
    fn scripts_parse_from_toml_and_bad_ones_are_refused() {
        let s: ActorScript = toml::from_str(
            "kind = \"car\"\nheading_deg = 45\nseed = 3\n\
             [pattern]\ntype = \"zig_zag\"\nleg_s = 5.0\nangle_deg = 20.0\n",
        )
        .unwrap();
        assert_eq!(s.kind, MotionKind::Car);
        assert_eq!(
            s.pattern,
            Pattern::ZigZag {
                leg_s: 5.0,
                angle_deg: 20.0
            }
        );
        let w: ActorScript = toml::from_str(
            "[pattern]\ntype = \"waypoints\"\npoints = [{ t_s = 5, x_m = 3, y_m = 4 }]\n",
        )
        .unwrap();
        assert!(matches!(w.pattern, Pattern::Waypoints { .. }));
        assert!(
            toml::from_str::<ActorScript>("[pattern]\ntype = \"straight\"\nspeed = 2\n").is_err()
        );
        assert!(
            toml::from_str::<ActorScript>("colour = 1\n[pattern]\ntype = \"straight\"\n").is_err()
        );
        let too_fast = ActorScript {
            speed_m_s: Some(5.0),
            ..ActorScript::default()
        };
        assert_eq!(Actor::new(too_fast, &flat).unwrap_err().field, "speed_m_s");
        let backwards = Pattern::Waypoints {
            points: vec![
                Waypoint {
                    t_s: 5.0,
                    x_m: 0.0,
                    y_m: 0.0,
                },
                Waypoint {
                    t_s: 4.0,
                    x_m: 1.0,
                    y_m: 0.0,
                },
            ],
        };
        assert!(Actor::new(script(MotionKind::Walk, backwards), &flat).is_err());
    }
}

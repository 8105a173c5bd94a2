//! The director: which shot the drone films. It turns the shot described in the configuration
//! (the planner's own shot format: a scale, a line-of-action angle, a tilt, a screen position,
//! optionally a motion) into the `shot` message that the planner flies and the tracker frames.
//!
//! It also directs the flight over time: a configured timeline of shots (a scenario's
//! `[[shots]]`), and the operator's requests in flight (`shot_request`, from `cinepilot shot` or
//! the Foxglove bridge), which it checks against the same limits as the configuration before any
//! reaches the planner. [`Direction`] decides what to publish and when.
//!
//! Pure: no IPC, no clock (times are given).

use planner::{Framing, Shot};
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
    /// Later shots, each at a time after the run started (the launcher's start, so a
    /// restarted director keeps to the same clock), in increasing order.
    #[serde(default)]
    pub timeline: Vec<TimedShot>,
    /// [s] an operator's request that comes sooner than this after the last change waits until
    /// then (the latest one wins), so a flood of requests cannot keep the planner from settling.
    #[serde(default = "default_min_request_interval_s")]
    pub min_request_interval_s: f64,
}

fn default_min_request_interval_s() -> f64 {
    1.0
}

/// One entry of the timeline.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedShot {
    /// [s] after the run started.
    pub at_s: f64,
    /// [s] blend time from the shot being filmed to this one.
    #[serde(default = "default_timeline_transition_s")]
    pub transition_s: f64,
    pub shot: Shot,
}

/// The paper blends between shots; a cut is asked for with 0.
fn default_timeline_transition_s() -> f64 {
    3.0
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
        check_transition("transition_s", self.transition_s)?;
        if !(self.min_request_interval_s.is_finite()
            && (0.0..=60.0).contains(&self.min_request_interval_s))
        {
            return Err(ParamError::new(
                "min_request_interval_s",
                format!("{} is outside 0..=60 s", self.min_request_interval_s),
            ));
        }
        self.timeline()?;
        self.checked_message("shot", &self.shot, self.transition_s)
    }

    /// The timeline as `(at_s, message)`, checked: times finite, non-negative and increasing,
    /// every shot a valid message.
    pub fn timeline(&self) -> Result<Vec<(f64, shared_types::Shot)>, ParamError> {
        let mut last = 0.0;
        self.timeline
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let key = |k: &str| format!("timeline[{i}].{k}");
                if !(t.at_s.is_finite() && t.at_s >= last && t.at_s <= 86_400.0) {
                    return Err(ParamError::new(
                        key("at_s"),
                        format!(
                            "{} is not a time in {last}..=86400 s (the timeline goes forward)",
                            t.at_s
                        ),
                    ));
                }
                last = t.at_s;
                check_transition(&key("transition_s"), t.transition_s)?;
                Ok((
                    t.at_s,
                    self.checked_message(&key("shot"), &t.shot, t.transition_s)?,
                ))
            })
            .collect()
    }

    fn checked_message(
        &self,
        key: &str,
        shot: &Shot,
        transition_s: f64,
    ) -> Result<shared_types::Shot, ParamError> {
        let m = shot_message(
            shot,
            &self.framing.framing(),
            self.actor.into(),
            transition_s,
        )
        .map_err(|why| ParamError::new(key, why))?;
        shared_types::Message::validate(&m)
            .map_err(|e| ParamError::new(format!("{key} ({})", e.field), e.reason))?;
        Ok(m)
    }
}

fn check_transition(key: &str, transition_s: f64) -> Result<(), ParamError> {
    if transition_s.is_finite() && (0.0..=600.0).contains(&transition_s) {
        Ok(())
    } else {
        Err(ParamError::new(
            key,
            format!("{transition_s} is outside 0..=600 s"),
        ))
    }
}

/// What the director does over a run: the configured shot, the timeline's entries as their
/// times come, the operator's requests (checked, and spaced by `min_request_interval_s`).
#[derive(Debug)]
pub struct Direction {
    /// The timeline's shots not yet published, earliest first.
    timeline: std::collections::VecDeque<(f64, shared_types::Shot)>,
    actor_kind: u8,
    min_interval_s: f64,
    /// The latest request not yet taken.
    pending: Option<shared_types::Shot>,
    /// [s] run time of the last shot published.
    last_change_s: Option<f64>,
    /// The shot on the topic now.
    current: shared_types::Shot,
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused(pub String);

impl Direction {
    /// The director of `params` (which must be valid: see [`DirectorParams::message`]).
    pub fn new(params: &DirectorParams) -> Result<Self, ParamError> {
        let first = params.message()?;
        Ok(Self {
            timeline: params.timeline()?.into(),
            actor_kind: first.actor_kind,
            min_interval_s: params.min_request_interval_s,
            pending: None,
            last_change_s: None,
            current: first,
        })
    }

    /// The shot to publish when the director (re)starts at `run_s` into the run: the latest
    /// timeline entry already due, else the configured shot; cut to at once (a restarted
    /// director's planner is already flying it or about to be).
    pub fn start(&mut self, run_s: f64) -> shared_types::Shot {
        while self.timeline.front().is_some_and(|(at, _)| *at <= run_s) {
            let (_, m) = self.timeline.pop_front().expect("checked");
            self.current = m;
        }
        self.last_change_s = Some(run_s);
        self.current
    }

    /// An operator's request, checked: `Err` says why it is refused. A valid one is taken at
    /// the next [`Direction::due`] once the interval since the last change has passed.
    pub fn request(&mut self, r: &shared_types::ShotRequest) -> Result<(), Refused> {
        shared_types::Message::validate(r)
            .map_err(|e| Refused(format!("{}: {}", e.field, e.reason)))?;
        let mut m = r.shot;
        // The tracker picks the actor among detections by its kind: that is the
        // configuration's, not the operator's to change in flight.
        m.actor_kind = self.actor_kind;
        m.stamp = shared_types::Stamp::default();
        self.pending = Some(m);
        Ok(())
    }

    /// The shot to publish now at `run_s`, if any: a due timeline entry, else a pending request
    /// whose interval has passed (a timeline entry due at the same time wins: the scenario's
    /// script, and the request waits its turn).
    pub fn due(&mut self, run_s: f64) -> Option<shared_types::Shot> {
        let mut next = None;
        while self.timeline.front().is_some_and(|(at, _)| *at <= run_s) {
            next = self.timeline.pop_front().map(|(_, m)| m);
        }
        let spaced = self
            .last_change_s
            .is_none_or(|t| run_s - t >= self.min_interval_s);
        if next.is_none() && spaced {
            next = self.pending.take();
        }
        let m = next?;
        self.current = m;
        self.last_change_s = Some(run_s);
        Some(m)
    }

    /// The shot on the topic now.
    pub fn current(&self) -> &shared_types::Shot {
        &self.current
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
        let back = planner::params::shot_from_message(&m, &p.framing.framing());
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

    const TIMELINE: &str = r#"
[[timeline]]
at_s = 20.0
[timeline.shot]
type = "dynamic"
params = { scale = "long", phi_rel_rad = 1.0, theta_rel_rad = 0.3 }
orbit_rate_rad_s = 0.1

[[timeline]]
at_s = 40.0
transition_s = 0.0
[timeline.shot]
type = "static"
params = { scale = "medium", phi_rel_rad = -1.0, theta_rel_rad = 0.3 }
"#;

    fn request(phi: f64) -> shared_types::ShotRequest {
        let mut r = <shared_types::ShotRequest as shared_types::Message>::zeroed();
        r.shot = params(SIDE).message().unwrap();
        r.shot.phi_rel_rad = phi;
        r.shot.actor_kind = ActorKind::Car as u8;
        r
    }

    #[test]
    fn the_timeline_s_shots_come_at_their_times_with_their_blends() {
        let p = params(&format!("{SIDE}{TIMELINE}"));
        let mut d = Direction::new(&p).unwrap();
        let side = params(SIDE).message().unwrap().phi_rel_rad;
        assert_eq!(d.start(0.0).phi_rel_rad, side);
        assert!(d.due(19.9).is_none());
        let orbit = d.due(20.0).unwrap();
        assert_eq!(
            (orbit.motion, orbit.transition_s),
            (ShotMotion::Orbit as u8, 3.0)
        );
        assert!(d.due(39.0).is_none());
        assert_eq!(d.due(45.0).unwrap().transition_s, 0.0);
        assert!(d.due(100.0).is_none(), "each entry once");
    }

    #[test]
    fn a_restarted_director_starts_on_the_shot_the_timeline_is_at() {
        let p = params(&format!("{SIDE}{TIMELINE}"));
        let mut d = Direction::new(&p).unwrap();
        assert_eq!(d.start(25.0).motion, ShotMotion::Orbit as u8);
        assert!(d.due(26.0).is_none(), "the orbit is not sent twice");
        assert_eq!(d.due(40.0).unwrap().phi_rel_rad, -1.0);
    }

    #[test]
    fn requests_closer_than_the_interval_wait_and_the_latest_wins() {
        let mut d = Direction::new(&params(SIDE)).unwrap();
        d.start(0.0);
        d.request(&request(0.5)).unwrap();
        d.request(&request(0.7)).unwrap();
        assert!(d.due(0.5).is_none(), "within a second of the start");
        let m = d.due(1.0).unwrap();
        assert_eq!(m.phi_rel_rad, 0.7);
        // The tracker's actor is the configuration's, whatever the request says.
        assert_eq!(m.actor_kind, ActorKind::Person as u8);
        assert!(d.due(5.0).is_none(), "taken once");
    }

    #[test]
    fn an_invalid_request_is_refused_and_the_shot_stays() {
        let mut d = Direction::new(&params(SIDE)).unwrap();
        d.start(0.0);
        let mut r = request(0.5);
        r.shot.sp_x = f64::NAN;
        assert!(d.request(&r).unwrap_err().0.starts_with("sp_x"));
        assert!(d.due(10.0).is_none());
        assert_eq!(
            d.current().phi_rel_rad,
            params(SIDE).message().unwrap().phi_rel_rad
        );
    }

    #[test]
    fn a_timeline_that_goes_back_in_time_is_refused_naming_the_entry() {
        let p = params(&format!(
            "{SIDE}{}",
            TIMELINE.replace("at_s = 40.0", "at_s = 10.0")
        ));
        let e = p.message().unwrap_err();
        assert_eq!(e.key, "timeline[1].at_s", "{e:?}");
    }
}

//! What `cinepilot sim` takes off the bus while the flight runs (ground truth, trajectories,
//! forecasts, detections, tracks, camera frames for the video), and the truth turned into the
//! scoring samples the report and the figures share.

use eval::metrics::PathSample;
use harness::{Bus, FrameSubscriber, Subscriber};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use planner::params::PlannerParams;
use shared_types::{ActorForecast, ActorSighting, Detections, Shot, SimTruth, Track, Trajectory};

use crate::flight_video::VideoRecorder;

/// [s] of flight between the forecasts kept for the figures.
const FORECAST_EVERY_S: f64 = 5.0;

/// A trajectory as received, reduced to what the report and the figures need.
#[derive(Debug, Clone)]
pub struct PlanRecord {
    /// [s] flight time it arrived.
    pub received_s: f64,
    pub hold: bool,
    /// Its points, every 0.5 s (for the figures).
    pub points: Vec<[f64; 3]>,
}

/// Everything recorded from the bus.
#[derive(Default)]
pub struct Recording {
    /// Flight time of each truth sample, with the message.
    pub truth: Vec<(f64, SimTruth)>,
    pub plans: Vec<PlanRecord>,
    /// Forecast positions every 1 s of forecast, one forecast every 5 s of flight.
    pub forecasts: Vec<Vec<[f64; 3]>>,
    /// Monotonic time of flight time 0, s.
    pub t0_mono_s: f64,
    /// Every `detections` message.
    pub detections: Vec<Detections>,
    /// Every `track` message's frame time and status.
    pub tracks: Vec<(u64, u8)>,
    /// Every trajectory in full, as it arrived (what the vehicle's setpoints may come from).
    pub trajectories: Vec<Box<Trajectory>>,
    /// [s] flight time of each `shot` message the director published, with the message.
    pub shots: Vec<(f64, Shot)>,
    /// Every forecast at its look-aheads, to score against truth.
    pub forecast_checks: Vec<ForecastCheck>,
    /// [s] flight time of each localiser sighting (the frame's capture), with its ground point.
    pub sightings: Vec<(f64, [f64; 3])>,
}

/// [s] the look-aheads a forecast is scored at.
pub const LOOK_AHEADS_S: [f64; 3] = [0.0, 2.0, 5.0];

/// One forecast, reduced to its positions at [`LOOK_AHEADS_S`].
#[derive(Debug, Clone, Copy)]
pub struct ForecastCheck {
    /// [s] flight time of its first sample.
    pub t0_s: f64,
    /// What it rested on (`shared_types::FORECAST_FROM_*`).
    pub sources: u8,
    /// Its positions at each look-ahead (None past its end).
    pub at: [Option<[f64; 3]>; 3],
}

/// The shot the planner flew from a moment on: the configured one, then each change that the
/// director published, blended in as the planner blends it.
#[derive(Debug, Clone)]
pub struct ShotChange {
    /// [s] flight time it arrived (0 for the configured shot).
    pub from_s: f64,
    /// [s] blend from the shot before.
    pub transition_s: f64,
    /// The message (None: the configured shot, before the director's first message).
    pub message: Option<Shot>,
    /// The planner's shot from then on (a transition while it blends).
    pub shot: planner::Shot,
}

impl Recording {
    /// The truth as scoring samples with the ideal shot position at each, as the planner
    /// defines it (on the planner's clock, from the actor's true centre and heading, with its
    /// altitude floor).
    /// `changes`: [`Recording::shot_changes`] of this recording.
    pub fn samples(&self, planner: &PlannerParams, changes: &[ShotChange]) -> Vec<PathSample> {
        let framing = &planner.planner.framing;
        self.truth
            .iter()
            .map(|(t, m)| {
                let actor = actor_centre(m);
                let mut ideal = shot_at(changes, *t)
                    .geometry_at(self.t0_mono_s + t, framing)
                    .camera_position(&actor, m.actor_yaw_enu_rad);
                if let Some(floor) = planner.planner.min_altitude_m {
                    ideal.z = ideal.z.max(floor);
                }
                PathSample {
                    t_s: *t,
                    drone_m: m.drone_pos_enu_m.into(),
                    drone_vel_m_s: m.drone_vel_enu_m_s.into(),
                    drone_acc_m_s2: m.drone_acc_enu_m_s2.into(),
                    actor_centre_m: actor,
                    ideal_m: ideal,
                }
            })
            .collect()
    }
}

impl Recording {
    /// The shot changes of the flight, first the configured shot. A message that repeats the
    /// shot being flown (a restarted director's) is not a change.
    pub fn shot_changes(&self, planner: &PlannerParams) -> Vec<ShotChange> {
        let framing = &planner.planner.framing;
        let mut changes = vec![ShotChange {
            from_s: 0.0,
            transition_s: 0.0,
            message: None,
            shot: planner.shot.clone(),
        }];
        for (t, m) in &self.shots {
            let last = changes.last().expect("the configured shot");
            let mut key = *m;
            key.stamp = Default::default();
            let repeats = last.message.is_some_and(|mut l| {
                l.stamp = Default::default();
                l == key
            });
            if repeats {
                continue;
            }
            let t_mono = self.t0_mono_s + t;
            let to = planner::params::shot_from_message(m, framing);
            let first_is_configured = last.message.is_none() && m.transition_s == 0.0 && {
                let (a, b) = (
                    last.shot.geometry_at(t_mono, framing),
                    to.geometry_at(t_mono, framing),
                );
                (a.distance_m - b.distance_m).abs() < 1e-6
                    && (a.phi_rel_rad - b.phi_rel_rad).abs() < 1e-9
                    && (a.theta_rel_rad - b.theta_rel_rad).abs() < 1e-9
            };
            let next = planner::params::transition(last.shot.clone(), to, t_mono, m.transition_s);
            if first_is_configured {
                // The director's first message is the configured shot: the same segment.
                let c = changes.last_mut().expect("the configured shot");
                c.message = Some(*m);
                c.shot = next;
                continue;
            }
            changes.push(ShotChange {
                from_s: *t,
                transition_s: m.transition_s,
                message: Some(*m),
                shot: next,
            });
        }
        changes
    }
}

/// The planner's shot at flight time `t_s`.
pub fn shot_at(changes: &[ShotChange], t_s: f64) -> &planner::Shot {
    let i = changes.partition_point(|c| c.from_s <= t_s).max(1) - 1;
    &changes[i].shot
}

/// The actor's centre: its ground point raised by half its height.
pub fn actor_centre(m: &SimTruth) -> Vector3<f64> {
    Vector3::from(m.actor_pos_enu_m) + Vector3::new(0.0, 0.0, 0.5 * m.actor_height_m)
}

/// The camera's true position and attitude (camera FLU -> ENU).
pub fn camera_pose(m: &SimTruth) -> (Vector3<f64>, UnitQuaternion<f64>) {
    let [w, x, y, z] = m.camera_q_enu_flu;
    (
        Vector3::from(m.drone_pos_enu_m),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

/// The bus ports the flight is recorded from, and what they delivered so far.
pub struct Recorder {
    truth: Subscriber<SimTruth>,
    trajectories: Subscriber<Trajectory>,
    forecasts: Subscriber<ActorForecast>,
    detections: Subscriber<Detections>,
    tracks: Subscriber<Track>,
    shots: Subscriber<Shot>,
    sightings: Subscriber<ActorSighting>,
    /// Only while a video is written.
    frames: Option<FrameSubscriber>,
    rec: Recording,
    next_forecast_s: f64,
    // Declared last: the ports above close before their node.
    _bus: Bus,
}

impl Recorder {
    /// Opens the ports in `domain`; flight time 0 is now.
    pub fn open(domain: &str, with_frames: bool) -> Result<Self, String> {
        let e = |e: harness::BusError| e.to_string();
        let bus = Bus::open(domain, "sim-recorder").map_err(e)?;
        Ok(Self {
            truth: bus
                .subscriber(shared_types::topics::SIM_TRUTH.max_queue)
                .map_err(e)?,
            trajectories: bus
                .subscriber(shared_types::topics::TRAJECTORY.max_queue)
                .map_err(e)?,
            forecasts: bus
                .subscriber(shared_types::topics::ACTOR_FORECAST.max_queue)
                .map_err(e)?,
            detections: bus
                .subscriber(shared_types::topics::DETECTIONS.max_queue)
                .map_err(e)?,
            tracks: bus
                .subscriber(shared_types::topics::TRACK.max_queue)
                .map_err(e)?,
            shots: bus
                .subscriber(shared_types::topics::SHOT.max_queue)
                .map_err(e)?,
            sightings: bus
                .subscriber(shared_types::topics::ACTOR_SIGHTING.max_queue)
                .map_err(e)?,
            frames: match with_frames {
                true => Some(bus.frame_subscriber(1).map_err(e)?),
                false => None,
            },
            rec: Recording {
                t0_mono_s: mono_s(shared_types::monotonic_ns()),
                ..Recording::default()
            },
            next_forecast_s: 0.0,
            _bus: bus,
        })
    }

    /// What has arrived so far.
    pub fn recording(&self) -> &Recording {
        &self.rec
    }

    pub fn finish(self) -> Recording {
        self.rec
    }

    /// Takes everything waiting, at flight time `now_s`, handing detections, tracks and the
    /// latest frame to `video`.
    pub fn take(&mut self, now_s: f64, mut video: Option<&mut VideoRecorder>) {
        let rec = &mut self.rec;
        let t0 = rec.t0_mono_s;
        self.truth
            .take_each(|t| rec.truth.push((mono_s(t.stamp.t_origin_ns) - t0, *t)));
        self.shots.take_each(|m| rec.shots.push((now_s, *m)));
        self.sightings.take_each(|m| {
            rec.sightings
                .push((mono_s(m.stamp.t_origin_ns) - t0, m.pos_enu_m))
        });
        self.detections.take_each(|d| {
            rec.detections.push(*d);
            if let Some(v) = video.as_deref_mut() {
                v.on_detections(d);
            }
        });
        self.tracks.take_each(|t| {
            rec.tracks.push((t.stamp.t_origin_ns, t.status));
            if let Some(v) = video.as_deref_mut() {
                v.on_track(t);
            }
        });
        if let (Some(f), Some(v)) = (&self.frames, video) {
            if let Some(frame) = f.take_latest() {
                v.on_frame(frame.header(), frame.pixels());
            }
        }
        self.trajectories.take_each(|t| {
            rec.trajectories.push(Box::new(*t));
            let n = (t.n as usize).min(t.pos_enu_m.len());
            let step = ((0.5 / t.dt_s).round() as usize).max(1);
            rec.plans.push(PlanRecord {
                received_s: now_s,
                hold: t.hold != 0,
                points: t.pos_enu_m[..n].iter().step_by(step).copied().collect(),
            });
        });
        let next_forecast_s = &mut self.next_forecast_s;
        self.forecasts.take_each(|f| {
            let t = mono_s(f.t0_ns) - t0;
            let n = (f.n as usize).min(f.pos_enu_m.len());
            rec.forecast_checks.push(ForecastCheck {
                t0_s: t,
                sources: f.sources,
                at: LOOK_AHEADS_S.map(|ahead| {
                    let i = (ahead / f.dt_s).round() as usize;
                    (i < n).then(|| f.pos_enu_m[i])
                }),
            });
            if t >= *next_forecast_s {
                *next_forecast_s = t + FORECAST_EVERY_S;
                let step = ((1.0 / f.dt_s).round() as usize).max(1);
                rec.forecasts
                    .push(f.pos_enu_m[..n].iter().step_by(step).copied().collect());
            }
        });
    }
}

/// [s] flight time of `at`, for a flight whose time 0 is `started` (negative before it).
pub fn flight_s(started: std::time::Instant, at: std::time::Instant) -> f64 {
    match at.checked_duration_since(started) {
        Some(d) => d.as_secs_f64(),
        None => -started.duration_since(at).as_secs_f64(),
    }
}

fn mono_s(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

//! The flight report of `cinepilot sim`: the flight scored from truth in exact geometry (the
//! same metrics as the Table-1 evaluation), the framing and the vision loop checked against
//! truth, every stage's latency and deadline misses, and the fault-injection outcomes; printed,
//! and written as `report.json` with `truth.csv` and the figures.

use std::path::{Path, PathBuf};

use eval::figures::flight::{FlightFigures, PlanLine};
use eval::metrics::{
    self, actor_visible, clearance_m, FlightScore, FramingScore, PathSample, Pinhole, ScoreConfig,
};
use nalgebra::Vector3;
use planner::params::PlannerParams;
use serde::Serialize;
use shared_types::stats::name_str;
use shared_types::{track_status, SimTruth};
use world::WorldMap;

use super::args::{Fault, FaultAction};
use super::record::{actor_centre, camera_pose, flight_s, shot_at, Recording, ShotChange};
pub use super::report_text::print;
use super::segments::{self, ShotSegment};
use super::vision_score;
use crate::flight_scenario::Loaded;
use crate::flight_video::VideoRecorder;
use supervisor::{EventKind, Outcome};

/// What the flight was set up with.
pub struct Setup<'a> {
    pub loaded: &'a Loaded,
    pub domain: &'a str,
    pub duration_s: f64,
    pub world: &'a WorldMap,
    pub planner: &'a PlannerParams,
    /// [s] the autopilot link's `max_trajectory_age_s`.
    pub max_trajectory_age_s: f64,
    /// The simulated camera, for the framing and vision scores.
    pub camera: Pinhole,
    pub faults: &'a [Fault],
    /// Where the mapper writes the learnt map, and its sensor's range (`--unknown-map`).
    pub learnt_map: Option<(PathBuf, f64)>,
}

/// What the flight left behind.
pub struct Flown<'a> {
    pub recording: &'a Recording,
    /// Flight time 0.
    pub started: std::time::Instant,
    /// [s] when each of `Setup::faults` was injected (None: the process was not running).
    pub injected_at_s: &'a [Option<f64>],
    pub outcome: &'a Outcome,
    pub video: Option<&'a VideoRecorder>,
}

/// What the fault did and how the flight loop coped.
#[derive(Debug, Clone, Serialize)]
pub struct FaultOutcome {
    pub fault: Fault,
    /// [s] when it was injected (None: the process was not running).
    pub injected_at_s: Option<f64>,
    /// [s] when the process ended: the SIGKILL, or the watchdog's kill of a process held
    /// stopped too long (None: a stop it survived).
    pub ended_s: Option<f64>,
    /// The watchdog killed it as hung.
    pub hung: bool,
    /// [s] the process was back: READY again after a restart, or resumed by SIGCONT.
    pub back_s: Option<f64>,
    /// [s] arrival of the last trajectory before the fault.
    pub last_trajectory_s: Option<f64>,
    /// [s] when the autopilot link stops flying it: arrival + `max_trajectory_age_s`.
    pub trajectory_expiry_s: Option<f64>,
    /// [s] the first trajectory after the process was back: plans resumed.
    pub resumed_s: Option<f64>,
    /// [s] the vehicle was out of OFFBOARD (the link not in control) in the 10 s after the
    /// fault.
    pub offboard_lost_s: f64,
    /// [s] the first moment after the process was back with the vehicle in OFFBOARD and new
    /// setpoints arriving: the link is in control again.
    pub control_regained_s: Option<f64>,
    /// [s] from the expiry until the drone is at rest (speed below 0.3 m/s).
    pub at_rest_after_expiry_s: Option<f64>,
    /// [m/s] largest drone speed from 1 s after the expiry until the resume.
    pub max_speed_while_holding_m_s: Option<f64>,
    /// [m/s] largest drone speed from coming to rest until the resume.
    pub max_speed_after_rest_m_s: Option<f64>,
    /// [m] largest distance from where it came to rest until the resume.
    pub drift_after_rest_m: Option<f64>,
    /// [m] how far the drone moved in the 5 s after the resume.
    pub moved_after_resume_m: Option<f64>,
}

/// One latency series of one stage.
#[derive(Debug, Clone, Serialize)]
pub struct StageLatency {
    pub process: String,
    /// Runs of the process this covers (restarts + 1): counts and misses add up over them,
    /// percentiles are the worst run's.
    pub runs: usize,
    pub series: String,
    pub count: u64,
    pub p50_us: u64,
    pub p99_us: u64,
    pub max_us: u64,
    pub deadline_misses: u64,
    pub invalid: u64,
}

/// The flight report (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct FlightReport {
    pub scenario: String,
    pub name: String,
    pub description: String,
    pub domain: String,
    pub duration_s: f64,
    /// [s] flight time the scores start (first plan + settle).
    pub scored_from_s: Option<f64>,
    /// Over the scored window.
    pub score: Option<FlightScore>,
    /// Over the whole flight (collisions count from the take-off).
    pub whole_flight: FlightScore,
    /// The camera's framing of the actor over the scored window, from truth (the actor's true
    /// centre projected with the camera's true pose against the shot's screen position).
    pub framing: Option<FramingScore>,
    pub camera: Pinhole,
    pub score_config: ScoreConfig,
    pub plans: usize,
    pub holds: usize,
    pub restarts: Vec<(String, u32)>,
    /// Times the watchdog killed a process as hung.
    pub hangs: Vec<(String, u32)>,
    /// [s] when the simulator (the vehicle) ended during the flight: the vehicle is lost.
    pub vehicle_lost_s: Option<f64>,
    pub faults: Vec<FaultOutcome>,
    pub latency: Vec<StageLatency>,
    /// Point clouds in the map are scored through the planner's distance map, not exactly.
    pub approximate_geometry: bool,
    pub files: Vec<PathBuf>,
    /// Each process's log, `<name>.log`.
    pub logs: PathBuf,
    /// The vision loop, from its messages checked against truth.
    pub vision: VisionScore,
    /// Frames written to the annotated video.
    pub video_frames: u64,
    /// The flight shot by shot (one segment for a flight that keeps its shot).
    pub shots: Vec<ShotSegment>,
    /// [m/s³] the planner's jerk limit, which the jerk across each transition is held to.
    pub jerk_limit_m_s3: f64,
    /// The forecast against truth over the scored window.
    pub forecast: Option<vision_score::ForecastScore>,
    /// The localiser's sightings against truth over the scored window.
    pub localisation: Option<vision_score::LocalisationScore>,
    /// The learnt map against the world (`--unknown-map`).
    pub map: Option<super::map_score::MapScore>,
}

/// The vision loop's record: detector rate, whether it found the actor where it could be seen,
/// and the tracker's losses.
#[derive(Debug, Clone, Serialize)]
pub struct VisionScore {
    pub detection_messages: usize,
    pub detections_per_s: f64,
    /// [px] the actor's projected height from which detection is scored.
    pub min_actor_height_px: f64,
    /// Detector frames in which the actor was in the image, unoccluded (its head, centre and
    /// feet in view of the camera) and at least `min_actor_height_px` tall.
    pub frames_actor_detectable: usize,
    /// Share of those with a detection box around the actor's projected centre.
    pub detected_when_detectable: f64,
    pub track_frames: usize,
    /// Share of tracked frames with a target (tracking or coasting).
    pub tracking_share: f64,
    /// Transitions from tracking or coasting to lost.
    pub track_losses: usize,
    /// Each loss, and how soon after the actor was back in sight it was tracked again.
    pub losses: super::losses::LossScore,
}

/// Scores the flight, writes the figures, `truth.csv` and `report.json` into `out`, and returns
/// the report.
pub fn write(out: &Path, setup: &Setup, flown: &Flown) -> Result<FlightReport, String> {
    let rec = flown.recording;
    let changes = rec.shot_changes(setup.planner);
    let samples = rec.samples(setup.planner, &changes);
    let mut report = score(setup, flown, &samples, &changes);
    report.shots = segments::score(
        setup,
        rec,
        &changes,
        &samples,
        report.scored_from_s,
        &report.score_config,
    );
    let shot_changes: Vec<(f64, f64)> = changes[1..]
        .iter()
        .map(|c| (c.from_s, c.transition_s))
        .collect();
    let plans: Vec<PlanLine> = rec
        .plans
        .iter()
        .filter(|p| !p.hold)
        .map(|p| PlanLine {
            received_s: p.received_s,
            points_enu_m: &p.points,
        })
        .collect();
    let actor_ground: Vec<Vector3<f64>> = rec
        .truth
        .iter()
        .map(|(_, m)| m.actor_pos_enu_m.into())
        .collect();
    let figures = FlightFigures {
        name: &setup.loaded.scenario.name,
        world: setup.world,
        samples: &samples,
        actor_ground_m: &actor_ground,
        actor_heading_rad: rec.truth.first().map_or(0.0, |(_, m)| m.actor_yaw_enu_rad),
        plans: &plans,
        forecasts: &rec.forecasts,
        drone_radius_m: setup.planner.planner.drone_radius_m,
        shot_changes: &shot_changes,
    };
    report.files = eval::figures::flight::write(out, &figures).map_err(|e| e.to_string())?;
    report
        .files
        .push(write_truth_csv(out, setup.world, &samples)?);
    if let Some(v) = flown.video {
        if v.frames > 0 {
            report.files.push(v.path().to_path_buf());
        }
        report.video_frames = v.frames;
    }
    report.logs = out.join("logs");
    let json_path = out.join("report.json");
    report.files.push(json_path.clone());
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    Ok(report)
}

/// The report's scores of the flight's truth `samples` (without the files).
fn score(
    setup: &Setup,
    flown: &Flown,
    samples: &[PathSample],
    changes: &[ShotChange],
) -> FlightReport {
    let (rec, planner) = (flown.recording, &setup.planner.planner);
    let config = ScoreConfig {
        drone_radius_m: planner.drone_radius_m,
        ..ScoreConfig::default()
    };
    let whole = metrics::score_flight(setup.world, samples, &config);
    let first_plan = rec.plans.iter().find(|p| !p.hold).map(|p| p.received_s);
    let scored_from = first_plan.map(|t| t + setup.loaded.scenario.settle_s);
    let scored = scored_from.and_then(|from| {
        let i = samples.iter().position(|s| s.t_s >= from)?;
        Some(metrics::score_flight(setup.world, &samples[i..], &config))
    });
    let framing = scored_from.map(|from| {
        let views: Vec<_> = rec
            .truth
            .iter()
            .filter(|(t, _)| *t >= from)
            .map(|(_, m)| {
                let (eye, q) = camera_pose(m);
                (eye, q, actor_centre(m))
            })
            .collect();
        let g = shot_at(changes, from).geometry_at(rec.t0_mono_s + from, &planner.framing);
        metrics::framing(&setup.camera, &views, (g.screen_x, g.screen_y))
    });
    let mut latency = Vec::new();
    for (process, st) in &flown.outcome.latest {
        for s in &st.series[..st.n_series as usize] {
            latency.push(StageLatency {
                process: process.clone(),
                runs: flown.outcome.runs.get(process).copied().unwrap_or(1),
                series: name_str(&s.name),
                count: s.count,
                p50_us: s.p50_us,
                p99_us: s.p99_us,
                max_us: s.max_us,
                deadline_misses: s.misses,
                invalid: s.invalid,
            });
        }
    }
    let scenario = &setup.loaded.scenario;
    FlightReport {
        scenario: setup.loaded.name.clone(),
        name: scenario.name.clone(),
        description: scenario.description.clone(),
        domain: setup.domain.to_string(),
        duration_s: setup.duration_s,
        scored_from_s: scored_from,
        score: scored,
        whole_flight: whole,
        framing,
        camera: setup.camera,
        score_config: config,
        plans: rec.plans.iter().filter(|p| !p.hold).count(),
        holds: rec.plans.iter().filter(|p| p.hold).count(),
        restarts: flown
            .outcome
            .restarts
            .iter()
            .map(|(n, r)| (n.to_string(), *r))
            .collect(),
        hangs: flown
            .outcome
            .hangs
            .iter()
            .map(|(n, r)| (n.to_string(), *r))
            .collect(),
        vehicle_lost_s: flown
            .outcome
            .events
            .iter()
            .find(|e| e.process == "sim" && matches!(e.kind, EventKind::Ended { .. }))
            .map(|e| flight_s(flown.started, e.at)),
        faults: fault_outcomes(
            rec,
            samples,
            setup.faults,
            flown,
            setup.max_trajectory_age_s,
        ),
        latency,
        approximate_geometry: setup.world.clouds.is_some(),
        files: Vec::new(),
        logs: PathBuf::new(),
        vision: vision_score(rec, setup.world, &setup.camera, setup.duration_s),
        video_frames: 0,
        shots: Vec::new(),
        jerk_limit_m_s3: planner.limits.max_jerk_m_s3,
        forecast: vision_score::forecast(rec, scored_from.unwrap_or(0.0)),
        localisation: vision_score::localisation(rec, scored_from.unwrap_or(0.0), setup.duration_s),
        map: setup.learnt_map.as_ref().and_then(|(dir, range_m)| {
            super::map_score::score(dir, setup.world, rec, *range_m)
                .map_err(|e| eprintln!("the learnt map is not scored: {e}"))
                .ok()
        }),
    }
}

/// Every truth sample with the ideal shot position, the clearance and the visibility, as CSV.
fn write_truth_csv(
    out: &Path,
    world: &WorldMap,
    samples: &[PathSample],
) -> Result<PathBuf, String> {
    use std::fmt::Write as _;
    let mut csv = String::from(
        "t_s,drone_x_m,drone_y_m,drone_z_m,drone_vx_m_s,drone_vy_m_s,drone_vz_m_s,actor_x_m,actor_y_m,actor_z_m,ideal_x_m,ideal_y_m,ideal_z_m,clearance_m,actor_visible\n",
    );
    for s in samples {
        let (d, v, a, g) = (s.drone_m, s.drone_vel_m_s, s.actor_centre_m, s.ideal_m);
        let c = clearance_m(world, &d);
        let _ =
            writeln!(
            csv,
            "{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{}",
            s.t_s,
            d.x,
            d.y,
            d.z,
            v.x,
            v.y,
            v.z,
            a.x,
            a.y,
            a.z,
            g.x,
            g.y,
            g.z,
            if c.is_finite() { format!("{c:.3}") } else { String::new() },
            actor_visible(world, &d, &a) as u8
        );
    }
    let path = out.join("truth.csv");
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

/// [px] the actor's projected height from which the detector is expected to find it.
const DETECTABLE_HEIGHT_PX: f64 = 60.0;

/// Scores the detector and the tracker against truth: each detections message is matched to the
/// truth it was rendered from (the sim view stamps frames with the truth's origin time).
fn vision_score(rec: &Recording, world: &WorldMap, camera: &Pinhole, duration: f64) -> VisionScore {
    let by_time: std::collections::HashMap<u64, &SimTruth> = rec
        .truth
        .iter()
        .map(|(_, m)| (m.stamp.t_origin_ns, m))
        .collect();
    let (mut detectable, mut detected) = (0usize, 0usize);
    for d in &rec.detections {
        let Some(m) = by_time.get(&d.stamp.t_origin_ns) else {
            continue;
        };
        let (eye, q) = camera_pose(m);
        let foot = Vector3::from(m.actor_pos_enu_m) + Vector3::new(0.0, 0.0, 0.05);
        let head = foot + Vector3::new(0.0, 0.0, m.actor_height_m - 0.1);
        let centre = actor_centre(m);
        let inside = |p: &(f64, f64)| {
            (0.0..camera.width_px).contains(&p.0) && (0.0..camera.height_px).contains(&p.1)
        };
        let (Some(pf), Some(ph), Some(pc)) = (
            camera.project(&eye, &q, &foot),
            camera.project(&eye, &q, &head),
            camera.project(&eye, &q, &centre),
        ) else {
            continue;
        };
        let clear = [foot, head, centre]
            .iter()
            .all(|p| actor_visible(world, &eye, p));
        if !(inside(&pf) && inside(&ph) && clear && (pf.1 - ph.1).abs() >= DETECTABLE_HEIGHT_PX) {
            continue;
        }
        detectable += 1;
        let hit = d.items[..(d.n as usize).min(d.items.len())]
            .iter()
            .any(|b| {
                let b = &b.bbox;
                let (u, v) = (pc.0 as f32, pc.1 as f32);
                u >= b.x - 5.0 && u <= b.x + b.w + 5.0 && v >= b.y - 5.0 && v <= b.y + b.h + 5.0
            });
        detected += hit as usize;
    }
    let with_target = rec
        .tracks
        .iter()
        .filter(|(_, s)| *s != track_status::LOST)
        .count();
    let losses = super::losses::score(rec, world);
    VisionScore {
        detection_messages: rec.detections.len(),
        detections_per_s: rec.detections.len() as f64 / duration.max(1e-9),
        min_actor_height_px: DETECTABLE_HEIGHT_PX,
        frames_actor_detectable: detectable,
        detected_when_detectable: if detectable == 0 {
            0.0
        } else {
            detected as f64 / detectable as f64
        },
        track_frames: rec.tracks.len(),
        tracking_share: if rec.tracks.is_empty() {
            0.0
        } else {
            with_target as f64 / rec.tracks.len() as f64
        },
        track_losses: losses.losses.len(),
        losses,
    }
}

/// How the flight loop coped with each injected fault, from the launcher's events, the plans
/// and the truth.
fn fault_outcomes(
    rec: &Recording,
    samples: &[PathSample],
    faults: &[Fault],
    flown: &Flown<'_>,
    max_age_s: f64,
) -> Vec<FaultOutcome> {
    let events: Vec<(f64, &supervisor::Event)> = flown
        .outcome
        .events
        .iter()
        .map(|e| (flight_s(flown.started, e.at), e))
        .collect();
    faults
        .iter()
        .zip(flown.injected_at_s)
        .map(|(fault, &injected_at)| {
            let mut f = FaultOutcome {
                fault: fault.clone(),
                injected_at_s: injected_at,
                ended_s: None,
                hung: false,
                back_s: None,
                last_trajectory_s: None,
                trajectory_expiry_s: None,
                resumed_s: None,
                offboard_lost_s: 0.0,
                control_regained_s: None,
                at_rest_after_expiry_s: None,
                max_speed_while_holding_m_s: None,
                max_speed_after_rest_m_s: None,
                drift_after_rest_m: None,
                moved_after_resume_m: None,
            };
            let Some(at) = injected_at else { return f };
            let of_process = || {
                events
                    .iter()
                    .filter(|(t, e)| *t >= at - 1e-3 && e.process == fault.process)
            };
            let ended = of_process().find_map(|(t, e)| match &e.kind {
                EventKind::Ended { hung, .. } => Some((*t, *hung)),
                _ => None,
            });
            let resumed = of_process().find_map(|(t, e)| {
                (e.kind == EventKind::Injected { signal: "SIGCONT" }).then_some(*t)
            });
            // A stop it survived (resumed before any death): back when it was resumed.
            let survived_stop = matches!(fault.action, FaultAction::Sigstop { .. })
                && resumed.is_some_and(|r| ended.is_none_or(|(t, _)| r < t));
            if survived_stop {
                f.back_s = resumed;
            } else if let Some((t, hung)) = ended {
                f.ended_s = Some(t);
                f.hung = hung;
                f.back_s = of_process()
                    .find(|(tr, e)| *tr >= t && e.kind == EventKind::Ready)
                    .map(|(tr, _)| *tr);
            }
            f.last_trajectory_s = rec
                .plans
                .iter()
                .rev()
                .find(|p| !p.hold && p.received_s <= at)
                .map(|p| p.received_s);
            f.trajectory_expiry_s = f.last_trajectory_s.map(|t| t + max_age_s);
            let back = f.back_s.unwrap_or(f64::INFINITY);
            f.resumed_s = rec
                .plans
                .iter()
                .find(|p| !p.hold && p.received_s > at.max(back))
                .map(|p| p.received_s);
            let truth_at = |t: f64| rec.truth.iter().find(|(tt, _)| *tt >= t);
            let sent_before = truth_at(at).map_or(0, |(_, m)| m.setpoint.count);
            let mut prev_t = at;
            for (t, m) in rec
                .truth
                .iter()
                .filter(|(t, _)| *t >= at && *t <= at + 10.0)
            {
                if m.offboard == 0 {
                    f.offboard_lost_s += t - prev_t;
                }
                prev_t = *t;
            }
            f.control_regained_s = rec
                .truth
                .iter()
                .find(|(t, m)| *t >= back && m.offboard == 1 && m.setpoint.count > sent_before)
                .map(|(t, _)| *t);
            let end = f.resumed_s.unwrap_or(f64::INFINITY);
            if let Some(expiry) = f.trajectory_expiry_s {
                let window = |from: f64| {
                    samples
                        .iter()
                        .filter(move |s| s.t_s >= from && s.t_s <= end)
                };
                f.max_speed_while_holding_m_s = window(expiry + 1.0)
                    .map(|s| s.drone_vel_m_s.norm())
                    .reduce(f64::max);
                if let Some(rest) = window(expiry).find(|s| s.drone_vel_m_s.norm() < 0.3) {
                    f.at_rest_after_expiry_s = Some(rest.t_s - expiry);
                    f.max_speed_after_rest_m_s = window(rest.t_s)
                        .map(|s| s.drone_vel_m_s.norm())
                        .reduce(f64::max);
                    f.drift_after_rest_m = window(rest.t_s)
                        .map(|s| (s.drone_m - rest.drone_m).norm())
                        .reduce(f64::max);
                }
            }
            if let Some(resumed) = f.resumed_s {
                let at_resume = samples.iter().find(|s| s.t_s >= resumed);
                let later = samples.iter().find(|s| s.t_s >= resumed + 5.0);
                if let (Some(a), Some(b)) = (at_resume, later) {
                    f.moved_after_resume_m = Some((b.drone_m - a.drone_m).norm());
                }
            }
            f
        })
        .collect()
}

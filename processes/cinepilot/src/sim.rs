//! `cinepilot sim`: flies a scenario in simulation with the whole process set, each process its
//! own OS process under the launcher in a domain of its own, records the ground truth and the
//! plans from the bus, and at the end prints and writes the flight report (scores from truth in
//! exact geometry, every stage's latency and deadline misses, fault-injection outcomes) as JSON
//! and PNG views.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use cinepilot_planner::{Framing, PlannerConfig, Shot};
use cinepilot_sim::score::{self, FlightScore, FramingScore, Pinhole, ScoreConfig, TruthSample};
use world::WorldMap;
use harness::process::ProcessArgs;
use harness::Bus;
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;
use serde::Serialize;
use shared_types::stats::name_str;
use shared_types::{track_status, ActorForecast, Detections, SimTruth, Track, Trajectory};

use crate::flight_scenario::{self, Placement};
use crate::launcher::Launcher;

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scenario file (TOML; examples in processes/sim/examples/). Default: the built-in walker
    /// filmed from the side among trees and a building.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Flight length in seconds (default: the scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Where the report, the plots, the configuration and the latency histograms go.
    #[arg(long, default_value = "sim-out")]
    pub out: PathBuf,
    /// The system configuration the scenario is injected into (default: the embedded sim
    /// profile).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not write the annotated camera video (`camera.avi`).
    #[arg(long)]
    pub no_video: bool,
    /// Fault injection, repeatable: `NAME@T` kills process NAME with SIGKILL T seconds into the
    /// flight; `NAME@T+D` also keeps it down D seconds before the launcher restarts it.
    #[arg(long, value_parser = parse_kill)]
    pub kill: Vec<Kill>,
}

/// One fault to inject.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Kill {
    pub process: String,
    pub at_s: f64,
    pub down_s: f64,
}

fn parse_kill(s: &str) -> Result<Kill, String> {
    let (process, rest) = s
        .split_once('@')
        .ok_or_else(|| format!("'{s}': expected NAME@SECONDS[+DOWN_SECONDS]"))?;
    let (at, down) = rest.split_once('+').unwrap_or((rest, "0"));
    let num = |v: &str, what: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("'{s}': {what} '{v}' is not a number of seconds >= 0"))
    };
    Ok(Kill {
        process: process.to_string(),
        at_s: num(at, "time")?,
        down_s: num(down, "down time")?,
    })
}

/// A trajectory as received, reduced to what the report and the plots need.
#[derive(Debug, Clone, Serialize)]
pub struct PlanRecord {
    /// [s] flight time it arrived.
    pub received_s: f64,
    /// [s] flight time of its first point.
    pub t_start_s: f64,
    pub hold: bool,
    /// Its points, every 0.5 s (for the plots).
    pub points: Vec<[f64; 3]>,
}

/// What the fault did and how the flight loop coped.
#[derive(Debug, Clone, Serialize)]
pub struct FaultOutcome {
    pub kill: Kill,
    /// [s] when the kill was sent (None: the process was not running).
    pub killed_at_s: Option<f64>,
    /// [s] arrival of the last trajectory before the kill.
    pub last_trajectory_s: Option<f64>,
    /// [s] when the autopilot link stops flying it: arrival + `max_trajectory_age_s`.
    pub trajectory_expiry_s: Option<f64>,
    /// [s] first trajectory after the kill (the process is back).
    pub resumed_s: Option<f64>,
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
}

pub fn run(args: SimArgs) -> Result<ExitCode, String> {
    let loaded = flight_scenario::load(args.scenario.as_deref())?;
    let s = &loaded.scenario;
    let duration = args.duration.unwrap_or(s.duration_s);
    if !(duration.is_finite() && duration > 0.0) {
        return Err(format!(
            "--duration {duration}: must be a positive number of seconds"
        ));
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("--out '{}': {e}", args.out.display()))?;
    let out = std::fs::canonicalize(&args.out).unwrap_or(args.out.clone());
    let base = match &args.config {
        Some(p) => {
            std::fs::read_to_string(p).map_err(|e| format!("--config '{}': {e}", p.display()))?
        }
        None => rt_config::profile("sim").expect("embedded").to_string(),
    };
    let domain = format!("cinepilot_sim_{}", std::process::id());
    let (sim_port, link_port) = (free_udp_port()?, free_udp_port()?);
    let table = flight_scenario::system_config(
        &base,
        &loaded,
        &Placement {
            domain: &domain,
            out_dir: &out,
            sim_port,
            link_port,
        },
    )?;
    let config_path = out.join("config.toml");
    let text = toml::to_string(&table).map_err(|e| format!("configuration: {e}"))?;
    std::fs::write(
        &config_path,
        format!(
            "# The system configuration of this flight: the base configuration with scenario\n# '{}' injected. Run it again with `cinepilot up --config {}`.\n{text}",
            loaded.name,
            config_path.display()
        ),
    )
    .map_err(|e| format!("{}: {e}", config_path.display()))?;
    let cfg = rt_config::load(&config_path).map_err(|e| e.to_string())?;
    crate::params::check(&cfg)?;
    for k in &args.kill {
        if cfg.common(&k.process).is_none_or(|c| !c.enabled) {
            return Err(format!(
                "--kill {}: no enabled process of that name",
                k.process
            ));
        }
    }
    harness::process::init_logging(&cfg.system.log);
    let world = match &s.map {
        Some(spec) => {
            // Relative map paths start from the scenario's directory.
            let scenario_file = loaded.base.join("scenario.toml");
            WorldMap::from_spec(spec, &scenario_file).map_err(|e| format!("scenario map: {e}"))?
        }
        None => WorldMap::default(),
    };
    let planner: cinepilot_planner::process::PlannerParams = cfg
        .params("planner", &cfg.planner.params)
        .map_err(|e| e.to_string())?;
    let autopilot: autopilot::AutopilotParams = cfg
        .params("autopilot", &cfg.autopilot.params)
        .map_err(|e| e.to_string())?;

    println!(
        "cinepilot sim: '{}' ({}), {duration:.0} s, domain '{domain}', output in {}",
        s.name,
        loaded.name,
        out.display()
    );
    let bar = ProgressBar::new((duration * 10.0) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {elapsed:>4} of {len}ds  {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    let printer_bar = bar.clone();
    let process_args = ProcessArgs {
        config: Some(config_path.clone()),
        profile: "sim".into(),
        domain: None,
    };
    let stop = crate::launcher::stop_flag()?;
    let mut launcher = Launcher::start(
        &process_args,
        &cfg,
        // Above the bar on a terminal; plain lines when the output is piped (the bar is
        // hidden then, and so would be anything printed through it).
        Box::new(move |l| {
            if printer_bar.is_hidden() {
                println!("{l}");
            } else {
                printer_bar.println(l);
            }
        }),
        Some(out.join("logs")),
    )?;
    let desired = {
        let g = planner.shot.geometry_at(0.0, &planner.planner.framing);
        (g.screen_x, g.screen_y)
    };
    let mut video = (!args.no_video)
        .then(|| crate::flight_video::VideoRecorder::new(&out.join("camera.avi"), 30.0, desired));
    let (recording, kills) = fly(
        &mut launcher,
        &cfg,
        duration,
        &args.kill,
        &bar,
        &stop,
        video.as_mut(),
    )?;
    if let Some(v) = video.as_mut() {
        v.finish();
    }
    bar.finish_and_clear();
    let outcome = launcher.stop();

    let flown = Flown::of(&recording, &planner);
    let report = report(
        &loaded,
        &domain,
        &world,
        &recording,
        &flown,
        &planner.shot,
        &planner.planner,
        autopilot.max_trajectory_age_s,
        &args.kill,
        &kills,
        &outcome,
        duration,
        (cfg.frames.width, cfg.frames.height),
    );
    let mut report = report;
    report.files = crate::flight_plots::write(
        &out,
        &world,
        &recording,
        &flown,
        planner.planner.drone_radius_m,
        s,
    )?;
    report.files.push(write_truth_csv(&out, &world, &flown)?);
    if let Some(v) = &video {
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
    print_report(&report);
    Ok(ExitCode::SUCCESS)
}

/// Every truth sample with the ideal shot position, the clearance and the visibility, as CSV.
fn write_truth_csv(
    out: &std::path::Path,
    world: &WorldMap,
    flown: &Flown,
) -> Result<PathBuf, String> {
    use std::fmt::Write as _;
    let mut csv = String::from(
        "t_s,drone_x_m,drone_y_m,drone_z_m,drone_vx_m_s,drone_vy_m_s,drone_vz_m_s,actor_x_m,actor_y_m,actor_z_m,ideal_x_m,ideal_y_m,ideal_z_m,clearance_m,actor_visible\n",
    );
    for (s, g) in flown.samples.iter().zip(&flown.ideal) {
        let c = world.obstacle_distance(&s.drone_m);
        let _ =
            writeln!(
            csv,
            "{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{},{}",
            s.t_s,
            s.drone_m.x,
            s.drone_m.y,
            s.drone_m.z,
            s.drone_vel_m_s.x,
            s.drone_vel_m_s.y,
            s.drone_vel_m_s.z,
            s.actor_centre_m.x,
            s.actor_centre_m.y,
            s.actor_centre_m.z,
            g.x,
            g.y,
            g.z,
            if c.is_finite() { format!("{c:.3}") } else { String::new() },
            world.segment_is_clear(&s.drone_m, &s.actor_centre_m) as u8
        );
    }
    let path = out.join("truth.csv");
    std::fs::write(&path, csv).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

fn free_udp_port() -> Result<u16, String> {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("cannot find a free UDP port: {e}"))
}

/// Runs the flight: polls the launcher, records the bus, injects the faults, shows progress.
fn fly(
    launcher: &mut Launcher,
    cfg: &rt_config::SystemConfig,
    duration: f64,
    kills: &[Kill],
    bar: &ProgressBar,
    stop: &std::sync::atomic::AtomicBool,
    mut video: Option<&mut crate::flight_video::VideoRecorder>,
) -> Result<(Recording, Vec<Option<f64>>), String> {
    let bus = Bus::open(&cfg.system.domain, "sim-recorder").map_err(|e| e.to_string())?;
    let truth = bus
        .subscriber::<SimTruth>(shared_types::topics::SIM_TRUTH.max_queue)
        .map_err(|e| e.to_string())?;
    let trajectories = bus
        .subscriber::<Trajectory>(shared_types::topics::TRAJECTORY.max_queue)
        .map_err(|e| e.to_string())?;
    let forecasts = bus
        .subscriber::<ActorForecast>(shared_types::topics::ACTOR_FORECAST.max_queue)
        .map_err(|e| e.to_string())?;
    let detections = bus
        .subscriber::<Detections>(shared_types::topics::DETECTIONS.max_queue)
        .map_err(|e| e.to_string())?;
    let tracks = bus
        .subscriber::<Track>(shared_types::topics::TRACK.max_queue)
        .map_err(|e| e.to_string())?;
    let frames = match video {
        Some(_) => Some(bus.frame_subscriber(1).map_err(|e| e.to_string())?),
        None => None,
    };
    let started = Instant::now();
    let mono = |ns: u64| ns as f64 * 1e-9;
    let mut rec = Recording {
        t0_mono_s: mono(shared_types::monotonic_ns()),
        ..Recording::default()
    };
    let t0 = rec.t0_mono_s;
    let mut killed: Vec<Option<f64>> = vec![None; kills.len()];
    let mut pending: Vec<bool> = vec![true; kills.len()];
    let mut next_forecast_s = 0.0;
    while started.elapsed().as_secs_f64() < duration && !stop.load(Ordering::Relaxed) {
        launcher.poll();
        let now_s = started.elapsed().as_secs_f64();
        for (i, k) in kills.iter().enumerate() {
            if pending[i] && now_s >= k.at_s {
                pending[i] = false;
                killed[i] = launcher
                    .kill(&k.process, Duration::from_secs_f64(k.down_s))
                    .map(|_| now_s);
            }
        }
        truth.take_each(|t| rec.truth.push((mono(t.stamp.t_origin_ns) - t0, *t)));
        detections.take_each(|d| {
            rec.detections.push(*d);
            if let Some(v) = video.as_deref_mut() {
                v.on_detections(d);
            }
        });
        tracks.take_each(|t| {
            rec.tracks.push((t.stamp.t_origin_ns, t.status));
            if let Some(v) = video.as_deref_mut() {
                v.on_track(t);
            }
        });
        if let (Some(f), Some(v)) = (&frames, video.as_deref_mut()) {
            if let Some(frame) = f.take_latest() {
                v.on_frame(frame.header(), frame.pixels());
            }
        }
        trajectories.take_each(|t| {
            let n = (t.n as usize).min(t.pos_enu_m.len());
            let step = ((0.5 / t.dt_s).round() as usize).max(1);
            rec.plans.push(PlanRecord {
                received_s: now_s,
                t_start_s: mono(t.t_start_ns) - t0,
                hold: t.hold != 0,
                points: t.pos_enu_m[..n].iter().step_by(step).copied().collect(),
            });
        });
        forecasts.take_each(|f| {
            let t = mono(f.t0_ns) - t0;
            if t >= next_forecast_s {
                next_forecast_s = t + 5.0;
                let n = (f.n as usize).min(f.pos_enu_m.len());
                let step = ((1.0 / f.dt_s).round() as usize).max(1);
                rec.forecasts
                    .push(f.pos_enu_m[..n].iter().step_by(step).copied().collect());
            }
        });
        if let Some((_, t)) = rec.truth.last() {
            let d: f64 = (0..3)
                .map(|i| (t.drone_pos_enu_m[i] - t.actor_pos_enu_m[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            bar.set_message(format!(
                "drone {:5.1} m from the actor, {:3.1} m up; {} plans",
                d,
                t.drone_pos_enu_m[2],
                rec.plans.len()
            ));
        }
        bar.set_position((now_s * 10.0) as u64);
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok((rec, killed))
}

#[allow(clippy::too_many_arguments)]
fn report(
    loaded: &flight_scenario::Loaded,
    domain: &str,
    world: &WorldMap,
    rec: &Recording,
    flown: &Flown,
    shot: &Shot,
    planner: &PlannerConfig,
    max_trajectory_age_s: f64,
    kill_specs: &[Kill],
    kills: &[Option<f64>],
    outcome: &crate::launcher::Outcome,
    duration: f64,
    frames: (u32, u32),
) -> FlightReport {
    let (samples, ideal) = (&flown.samples, &flown.ideal);
    let config = ScoreConfig {
        drone_radius_m: planner.drone_radius_m,
        ..ScoreConfig::default()
    };
    let whole = score::score(world, samples, ideal, &config);
    let first_plan = rec.plans.iter().find(|p| !p.hold).map(|p| p.received_s);
    let scored_from = first_plan.map(|t| t + loaded.scenario.settle_s);
    let scored = scored_from.and_then(|from| {
        let i = samples.iter().position(|s| s.t_s >= from)?;
        Some(score::score(world, &samples[i..], &ideal[i..], &config))
    });
    let camera = Pinhole {
        width_px: frames.0 as f64,
        height_px: frames.1 as f64,
        vertical_fov_rad: planner.framing.vertical_fov_rad,
    };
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
        let g = shot.geometry_at(rec.t0_mono_s + from, &planner.framing);
        score::framing(&camera, &views, (g.screen_x, g.screen_y))
    });
    let faults = fault_outcomes(rec, samples, kill_specs, kills, max_trajectory_age_s);
    let mut latency = Vec::new();
    for (process, st) in &outcome.latest {
        for s in &st.series[..st.n_series as usize] {
            latency.push(StageLatency {
                process: process.clone(),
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
    FlightReport {
        scenario: loaded.name.clone(),
        name: loaded.scenario.name.clone(),
        description: loaded.scenario.description.clone(),
        domain: domain.to_string(),
        duration_s: duration,
        scored_from_s: scored_from,
        score: scored,
        whole_flight: whole,
        framing,
        camera,
        score_config: config,
        plans: rec.plans.iter().filter(|p| !p.hold).count(),
        holds: rec.plans.iter().filter(|p| p.hold).count(),
        restarts: outcome
            .restarts
            .iter()
            .map(|(n, r)| (n.to_string(), *r))
            .collect(),
        faults,
        latency,
        approximate_geometry: world.clouds.is_some(),
        files: Vec::new(),
        logs: PathBuf::new(),
        vision: vision_score(rec, world, &camera, duration),
        video_frames: 0,
    }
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
            .all(|p| world.segment_is_clear(&eye, p));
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
    let losses = rec
        .tracks
        .windows(2)
        .filter(|w| w[0].1 != track_status::LOST && w[1].1 == track_status::LOST)
        .count();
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
        track_losses: losses,
    }
}

/// The flight's truth as scoring samples and the ideal shot position at each, computed once
/// for the report, the plots and `truth.csv`.
pub struct Flown {
    pub samples: Vec<TruthSample>,
    pub ideal: Vec<Vector3<f64>>,
}

impl Flown {
    pub fn of(rec: &Recording, planner: &cinepilot_planner::process::PlannerParams) -> Self {
        Self {
            samples: truth_samples(rec),
            ideal: ideal_positions(
                rec,
                &planner.shot,
                &planner.planner.framing,
                planner.planner.min_altitude_m,
            ),
        }
    }
}

/// The camera's true position and attitude (camera FLU -> ENU).
fn camera_pose(m: &SimTruth) -> (Vector3<f64>, nalgebra::UnitQuaternion<f64>) {
    let [w, x, y, z] = m.camera_q_enu_flu;
    (
        Vector3::from(m.drone_pos_enu_m),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
    )
}

/// Truth as scoring samples; the actor's centre is its ground point raised by half its height.
fn truth_samples(rec: &Recording) -> Vec<TruthSample> {
    rec.truth
        .iter()
        .map(|(t, m)| TruthSample {
            t_s: *t,
            drone_m: m.drone_pos_enu_m.into(),
            drone_vel_m_s: m.drone_vel_enu_m_s.into(),
            drone_acc_m_s2: m.drone_acc_enu_m_s2.into(),
            actor_centre_m: actor_centre(m),
        })
        .collect()
}

pub fn actor_centre(m: &SimTruth) -> Vector3<f64> {
    Vector3::from(m.actor_pos_enu_m) + Vector3::new(0.0, 0.0, 0.5 * m.actor_height_m)
}

/// The ideal shot position at each truth sample, as the planner defines it (on the planner's
/// clock, from the actor's true centre and heading, with its altitude floor).
fn ideal_positions(
    rec: &Recording,
    shot: &Shot,
    framing: &Framing,
    min_altitude_m: Option<f64>,
) -> Vec<Vector3<f64>> {
    rec.truth
        .iter()
        .map(|(t, m)| {
            let mut p = shot
                .geometry_at(rec.t0_mono_s + t, framing)
                .camera_position(&actor_centre(m), m.actor_yaw_enu_rad);
            if let Some(floor) = min_altitude_m {
                p.z = p.z.max(floor);
            }
            p
        })
        .collect()
}

/// How the flight loop coped with each injected fault, from the plans and the truth.
fn fault_outcomes(
    rec: &Recording,
    samples: &[TruthSample],
    specs: &[Kill],
    killed: &[Option<f64>],
    max_age_s: f64,
) -> Vec<FaultOutcome> {
    specs
        .iter()
        .zip(killed)
        .map(|(kill, &killed_at)| {
            let mut f = FaultOutcome {
                kill: kill.clone(),
                killed_at_s: killed_at,
                last_trajectory_s: None,
                trajectory_expiry_s: None,
                resumed_s: None,
                at_rest_after_expiry_s: None,
                max_speed_while_holding_m_s: None,
                max_speed_after_rest_m_s: None,
                drift_after_rest_m: None,
                moved_after_resume_m: None,
            };
            let Some(at) = killed_at else { return f };
            f.last_trajectory_s = rec
                .plans
                .iter()
                .rev()
                .find(|p| !p.hold && p.received_s <= at)
                .map(|p| p.received_s);
            f.trajectory_expiry_s = f.last_trajectory_s.map(|t| t + max_age_s);
            f.resumed_s = rec
                .plans
                .iter()
                .find(|p| !p.hold && p.received_s > at)
                .map(|p| p.received_s);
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

fn print_report(r: &FlightReport) {
    println!();
    println!("Flight report: {} ({})", r.name, r.scenario);
    let line = |label: &str, s: &FlightScore| {
        println!(
            "  {label}: {:.0} s, collisions {} (min clearance {}), actor visible {:.1} %, \
             distance to the ideal shot median {:.2} m / p90 {:.2} m (where the shot is free: median {:.2} m, {:.0} % of the time), \
             on the shot (< {:.0} m) {:.0} %",
            s.duration_s,
            s.collisions,
            s.min_clearance_m
                .map_or("none: no obstacle".to_string(), |c| format!("{c:.2} m")),
            100.0 * s.visibility,
            s.distance_to_shot_m.median,
            s.distance_to_shot_m.p90,
            s.distance_to_free_shot_m.median,
            100.0 * s.shot_free,
            r.score_config.on_shot_m,
            100.0 * s.on_shot,
        );
        println!(
            "      speed mean {:.2} / max {:.2} m/s, acceleration p90 {:.2} / max {:.2} m/s², jerk p90 {:.1} / max {:.1} m/s³",
            s.speed_m_s.mean,
            s.speed_m_s.max,
            s.acceleration_m_s2.p90,
            s.acceleration_m_s2.max,
            s.jerk_m_s3.p90,
            s.jerk_m_s3.max
        );
    };
    match (&r.score, r.scored_from_s) {
        (Some(s), Some(from)) => line(&format!("filming (from {from:.1} s)"), s),
        _ => println!("  filming: no plan arrived, nothing to score"),
    }
    line("whole flight", &r.whole_flight);
    if let Some(f) = &r.framing {
        println!(
            "  framing (truth): actor in the image {:.1} % of {} samples; error from the shot's screen position median {:.1} % / p90 {:.1} % of the image width",
            100.0 * f.in_image,
            f.frames,
            100.0 * f.error_of_width.median,
            100.0 * f.error_of_width.p90
        );
    }
    let v = &r.vision;
    println!(
        "  vision: {:.1} detections/s; actor detected in {:.1} % of {} frames where it was unoccluded and >= {:.0} px tall; a target in {:.1} % of {} tracker frames, {} track losses; {} video frames",
        v.detections_per_s,
        100.0 * v.detected_when_detectable,
        v.frames_actor_detectable,
        v.min_actor_height_px,
        100.0 * v.tracking_share,
        v.track_frames,
        v.track_losses,
        r.video_frames
    );
    println!(
        "  plans {}, hold trajectories {}, restarts: {}",
        r.plans,
        r.holds,
        r.restarts
            .iter()
            .map(|(n, k)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for f in &r.faults {
        println!(
            "  fault {}@{:.1}+{:.1}: {f:?}",
            f.kill.process, f.kill.at_s, f.kill.down_s
        );
    }
    println!();
    println!(
        "  {:<12} {:<22} {:>8} {:>9} {:>9} {:>9} {:>7} {:>7}",
        "stage", "series", "count", "p50 us", "p99 us", "max us", "misses", "invalid"
    );
    for l in &r.latency {
        println!(
            "  {:<12} {:<22} {:>8} {:>9} {:>9} {:>9} {:>7} {:>7}",
            l.process,
            l.series,
            l.count,
            l.p50_us,
            l.p99_us,
            l.max_us,
            l.deadline_misses,
            l.invalid
        );
    }
    println!();
    for f in &r.files {
        println!("  wrote {}", f.display());
    }
    println!("  process logs in {}", r.logs.display());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kill_specs_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_kill("planner@20+3").unwrap(),
            Kill {
                process: "planner".into(),
                at_s: 20.0,
                down_s: 3.0
            }
        );
        assert_eq!(parse_kill("camera@5").unwrap().down_s, 0.0);
        assert!(parse_kill("planner").unwrap_err().contains("NAME@SECONDS"));
        assert!(parse_kill("planner@soon").unwrap_err().contains("soon"));
    }
}

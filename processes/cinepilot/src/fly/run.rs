//! Runs one simulated flight: loads the scenario into the system configuration, starts the
//! process set under the launcher, flies for the duration while recording the bus and injecting
//! the faults, stops, and hands what it recorded to the report.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use eval::metrics::Pinhole;
use harness::process::ProcessArgs;
use indicatif::{ProgressBar, ProgressStyle};
use world::WorldMap;

use super::args::{Fault, FaultAction, LiveArgs, SimArgs};
use super::record::{Recorder, Recording};
use super::report::{self, FlightReport, Setup};
use crate::flight_scenario::{self, Placement};
use crate::flight_video::VideoRecorder;
use supervisor::{Launcher, Outcome};

/// `cinepilot sim`.
pub fn run(args: SimArgs) -> Result<ExitCode, String> {
    let faults = args.faults();
    let flight = fly_scenario(&args, &faults)?;
    report::print(&flight.report);
    Ok(ExitCode::SUCCESS)
}

/// One flown scenario, with everything a check of it needs.
pub struct Flight {
    pub report: FlightReport,
    pub recording: Recording,
    pub outcome: Outcome,
    /// The output directory (absolute).
    pub out: std::path::PathBuf,
    /// [s] the autopilot link's `max_trajectory_age_s`.
    pub max_trajectory_age_s: f64,
    /// Flight time 0.
    pub started: Instant,
    /// [s] when each fault was injected (None: its process was not running).
    pub injected_at_s: Vec<Option<f64>>,
    /// The domain's shared-memory files (count, bytes) just before each fault was injected.
    pub shm_before_fault: Vec<(usize, u64)>,
    /// ... and once every process has ended and the launcher has cleaned up.
    pub shm_after: (usize, u64),
}

/// Flies the scenario of `args` with `faults` injected, writes the report's files, and returns
/// the flight (the report is not printed).
pub fn fly_scenario(args: &SimArgs, faults: &[Fault]) -> Result<Flight, String> {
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
    let base = flight_scenario::base_config(args.config.as_deref())?;
    let domain = format!("cinepilot_sim_{}", std::process::id());
    let (sim_port, link_port) = (free_udp_port()?, free_udp_port()?);
    // Both links signed and checked, with keys that exist only for this flight.
    let keys = (!args.no_signing)
        .then(|| flight_scenario::FlightKeys::make(&out))
        .transpose()?;
    let layers = flight_scenario::system_config(
        &base,
        &loaded,
        &Placement {
            domain: &domain,
            out_dir: &out,
            sim_port,
            link_port,
            keys: keys.as_ref(),
        },
        &args.variants(),
    )?;
    // The configuration is checked with every layer's origin before it is written out flat.
    let checked = layers.config().map_err(|e| e.to_string())?;
    crate::params::check(&checked)?;
    let learnt_map = match super::online_map::range_m(&layers)? {
        Some(range_m) => {
            let dir = out.join(super::online_map::MAP_DIR);
            // A map from an earlier flight into the same folder is not this flight's.
            let _ = std::fs::remove_dir_all(&dir);
            Some((dir, range_m))
        }
        None => None,
    };
    let config_path = out.join("config.toml");
    let text = toml::to_string(layers.table()).map_err(|e| format!("configuration: {e}"))?;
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
    for k in faults {
        if cfg.common(&k.process).is_none_or(|c| !c.enabled) {
            return Err(format!(
                "fault '{}': no enabled process of that name",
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
    let planner: planner::params::PlannerParams = cfg
        .params("planner", &cfg.planner.params)
        .map_err(|e| e.to_string())?;
    let autopilot: autopilot::AutopilotParams = cfg
        .params("autopilot", &cfg.autopilot.params)
        .map_err(|e| e.to_string())?;
    let setup = Setup {
        loaded: &loaded,
        domain: &domain,
        duration_s: duration,
        world: &world,
        planner: &planner,
        max_trajectory_age_s: autopilot.max_trajectory_age_s,
        camera: Pinhole {
            width_px: cfg.frames.width as f64,
            height_px: cfg.frames.height as f64,
            vertical_fov_rad: planner.planner.framing.vertical_fov_rad,
        },
        faults,
        learnt_map,
    };

    println!(
        "cinepilot sim: '{}' ({}), {duration:.0} s, domain '{domain}', output in {}",
        s.name,
        loaded.name,
        out.display()
    );
    let live = Live::start(&args.live, &domain, &out)?;
    // Whole seconds: the bar's length and position are the flight's seconds.
    let bar = ProgressBar::new(duration.ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {prefix}  {msg}")
            .expect("template")
            .progress_chars("=> "),
    );
    let printer_bar = bar.clone();
    let process_args = ProcessArgs {
        config: Some(config_path.clone()),
        profile: "sim".into(),
        domain: None,
    };
    let stop = supervisor::stop_flag()?;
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
    let mut video =
        (!args.no_video).then(|| VideoRecorder::new(&out.join("camera.avi"), 30.0, desired));
    let recorder = Recorder::open(&cfg.system.domain, video.is_some())?;
    let flown = fly(&mut launcher, recorder, &setup, &bar, &stop, video.as_mut());
    if let Some(v) = video.as_mut() {
        v.finish();
    }
    bar.finish_and_clear();
    // Closed before the launcher stops, which removes the domain once no port is left in it.
    if let Some(live) = live {
        println!("{}", live.finish()?);
    }
    let outcome = launcher.stop();
    let shm_after = harness::clean::domain_files(&domain);
    let report = report::write(
        &out,
        &setup,
        &report::Flown {
            recording: &flown.recording,
            started: flown.started,
            injected_at_s: &flown.injected_at_s,
            outcome: &outcome,
            video: video.as_ref(),
        },
    )?;
    Ok(Flight {
        report,
        recording: flown.recording,
        outcome,
        out,
        max_trajectory_age_s: autopilot.max_trajectory_age_s,
        started: flown.started,
        injected_at_s: flown.injected_at_s,
        shm_before_fault: flown.shm_before_fault,
        shm_after,
    })
}

/// What [`fly`] brings back.
struct Flew {
    recording: Recording,
    started: Instant,
    injected_at_s: Vec<Option<f64>>,
    shm_before_fault: Vec<(usize, u64)>,
}

fn free_udp_port() -> Result<u16, String> {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("cannot find a free UDP port: {e}"))
}

/// [s] between the plain progress lines printed when stdout is not a terminal.
const PLAIN_PROGRESS_EVERY_S: f64 = 5.0;

/// The flight's recording (`<out>/flight.mcap`) and live Foxglove view, relayed from the bus
/// on a thread of their own (the bus ports are made and used on that thread).
struct Live {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Result<recorder::Summary, String>>,
}

impl Live {
    /// Starts what `live` asks for (nothing: `None`); returns once the file is open and the
    /// bridge listens, or with the reason it could not.
    fn start(live: &LiveArgs, domain: &str, out: &std::path::Path) -> Result<Option<Self>, String> {
        if live.no_record && !live.view {
            return Ok(None);
        }
        let path = (!live.no_record).then(|| out.join("flight.mcap"));
        let port = live.view.then_some(live.view_port);
        let (thread_domain, stop) = (domain.to_string(), Arc::new(AtomicBool::new(false)));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let topics = recorder::parse_topics(None)?;
            let opened = (|| {
                let mut relay = recorder::Relay::open(
                    &thread_domain,
                    "recorder",
                    &topics,
                    recorder::ViewOptions::default(),
                )?;
                if let Some(p) = &path {
                    relay.record_to(p)?;
                }
                let port = port.map(|p| relay.serve("127.0.0.1", p)).transpose()?;
                Ok::<_, String>((relay, port))
            })();
            let mut relay = match opened {
                Ok((relay, port)) => {
                    let _ = ready_tx.send(Ok(port));
                    relay
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.clone()));
                    return Err(e);
                }
            };
            relay.run(
                iceoryx2::prelude::SignalHandlingMode::Disabled,
                &flag,
                None,
                &mut |_| {},
            )?;
            relay.finish()
        });
        match ready_rx.recv() {
            Ok(Ok(port)) => {
                if let Some(port) = port {
                    println!(
                        "cinepilot sim: {}",
                        crate::view::serving_line("127.0.0.1", port, domain)
                    );
                }
                Ok(Some(Self { stop, thread }))
            }
            Ok(Err(e)) => Err(format!("recording: {e}")),
            Err(_) => Err("recording: its thread ended at start".into()),
        }
    }

    /// Stops relaying, closes the file, and says what it holds.
    fn finish(self) -> Result<recorder::Summary, String> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .map_err(|_| "recording: its thread panicked".to_string())?
    }
}

/// Runs the flight: polls the launcher, records the bus, injects the faults, shows progress.
fn fly(
    launcher: &mut Launcher,
    mut recorder: Recorder,
    setup: &Setup,
    bar: &ProgressBar,
    stop: &AtomicBool,
    mut video: Option<&mut VideoRecorder>,
) -> Flew {
    let faults: &[Fault] = setup.faults;
    let started = Instant::now();
    let mut injected: Vec<Option<f64>> = vec![None; faults.len()];
    let mut shm_before_fault = vec![(0, 0); faults.len()];
    let mut pending: Vec<bool> = vec![true; faults.len()];
    let mut next_line_s = PLAIN_PROGRESS_EVERY_S;
    while started.elapsed().as_secs_f64() < setup.duration_s && !stop.load(Ordering::Relaxed) {
        launcher.poll();
        let now_s = started.elapsed().as_secs_f64();
        for (i, k) in faults.iter().enumerate() {
            if pending[i] && now_s >= k.at_s {
                pending[i] = false;
                shm_before_fault[i] = harness::clean::domain_files(setup.domain);
                let pid = match k.action {
                    FaultAction::Sigkill { down_s } => {
                        launcher.kill(&k.process, Duration::from_secs_f64(down_s))
                    }
                    FaultAction::Sigstop { held_s } => {
                        launcher.suspend(&k.process, Duration::from_secs_f64(held_s))
                    }
                };
                injected[i] = pid.map(|_| now_s);
            }
        }
        recorder.take(now_s, video.as_deref_mut());
        let rec = recorder.recording();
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
        bar.set_position(now_s as u64);
        bar.set_prefix(format!("{now_s:5.1} s of {:.0} s", setup.duration_s));
        // Piped, the bar is hidden: a plain line every 5 s instead.
        if bar.is_hidden() && now_s >= next_line_s {
            next_line_s += PLAIN_PROGRESS_EVERY_S;
            println!(
                "{now_s:5.1} s of {:.0} s: {}",
                setup.duration_s,
                bar.message()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Flew {
        recording: recorder.finish(),
        started,
        injected_at_s: injected,
        shm_before_fault,
    }
}

//! Runs one simulated flight: loads the scenario into the system configuration, starts the
//! process set under the launcher, flies for the duration while recording the bus and injecting
//! the faults, stops, and hands what it recorded to the report.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use cinepilot_eval::metrics::Pinhole;
use harness::process::ProcessArgs;
use indicatif::{ProgressBar, ProgressStyle};
use world::WorldMap;

use super::args::{Kill, SimArgs};
use super::record::{Recorder, Recording};
use super::report::{self, Flown, Setup};
use crate::flight_scenario::{self, Placement};
use crate::flight_video::VideoRecorder;
use crate::launcher::Launcher;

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
    // Both links signed and checked, with keys that exist only for this flight.
    let keys = (!args.no_signing)
        .then(|| flight_scenario::FlightKeys::make(&out))
        .transpose()?;
    let table = flight_scenario::system_config(
        &base,
        &loaded,
        &Placement {
            domain: &domain,
            out_dir: &out,
            sim_port,
            link_port,
            keys: keys.as_ref(),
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
    let planner: cinepilot_planner::params::PlannerParams = cfg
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
        kills: &args.kill,
    };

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
    let mut video =
        (!args.no_video).then(|| VideoRecorder::new(&out.join("camera.avi"), 30.0, desired));
    let recorder = Recorder::open(&cfg.system.domain, video.is_some())?;
    let (recording, killed_at_s) =
        fly(&mut launcher, recorder, &setup, &bar, &stop, video.as_mut());
    if let Some(v) = video.as_mut() {
        v.finish();
    }
    bar.finish_and_clear();
    let outcome = launcher.stop();

    let flown = Flown {
        recording: &recording,
        killed_at_s: &killed_at_s,
        outcome: &outcome,
        video: video.as_ref(),
    };
    let report = report::write(&out, &setup, &flown)?;
    report::print(&report);
    Ok(ExitCode::SUCCESS)
}

fn free_udp_port() -> Result<u16, String> {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("cannot find a free UDP port: {e}"))
}

/// Runs the flight: polls the launcher, records the bus, injects the faults, shows progress.
/// Returns the recording and, for each of `setup.kills`, the flight time it was sent (None:
/// the process was not running).
fn fly(
    launcher: &mut Launcher,
    mut recorder: Recorder,
    setup: &Setup,
    bar: &ProgressBar,
    stop: &AtomicBool,
    mut video: Option<&mut VideoRecorder>,
) -> (Recording, Vec<Option<f64>>) {
    let kills: &[Kill] = setup.kills;
    let started = Instant::now();
    let mut killed: Vec<Option<f64>> = vec![None; kills.len()];
    let mut pending: Vec<bool> = vec![true; kills.len()];
    while started.elapsed().as_secs_f64() < setup.duration_s && !stop.load(Ordering::Relaxed) {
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
        bar.set_position((now_s * 10.0) as u64);
        std::thread::sleep(Duration::from_millis(20));
    }
    (recorder.finish(), killed)
}

//! `cinepilot loadtest`: does the process set keep its deadlines when the computer is busy? It
//! flies the default scenario twice in one run, first quiet, then with a CPU and memory hog on
//! N cores ([`hog`]), and prints both side by side with a verdict per stage ([`verdict`]),
//! written to `loadtest.json` and drawn as `loadtest.png` ([`chart`]); exit 1 on any FAIL.
//!
//! Each run is one `cinepilot sim` flight ([`fly_scenario`]) of one process set in which the
//! flight loop (simulator, autopilot link, forecaster, planner) and the vision loop on real
//! footage (the file camera on vtest.avi, detector, tracker + gimbal PD, the probe timing capture
//! -> gimbal command) run at the same time, each process once, as they do on the drone ([`config`]
//! builds it from the sim profile and `vision_latency.toml`; with `--profile drone` every process
//! gets the drone profile's SCHED_FIFO priority, pinned CPUs and mlockall). Running the two loops
//! together rather than one after the other is the point: on the drone the detector and the
//! planner share the same two cores, and a test of each alone would hide that contention; and a
//! second vision loop beside the flight's would be load the drone never sees. The runs share the
//! test's own iceoryx2 domain one after the other; the launcher removes it at the end of each run
//! and the verdict checks that nothing was left.

pub mod chart;
pub mod config;
pub mod hog;
pub mod verdict;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

use serde::Serialize;

use crate::fly::args::SimArgs;
use crate::fly::run::{fly_scenario, Flight};
use config::Profile;
use verdict::{Phase, Rule};

#[derive(Debug, clap::Args)]
pub struct LoadtestArgs {
    /// Real-time settings: `drone` (SCHED_FIFO, pinned CPUs, mlockall; needs root or
    /// CAP_SYS_NICE and RLIMIT_MEMLOCK) or `sim` (none).
    #[arg(long, value_enum, default_value_t = Profile::Sim)]
    pub profile: Profile,
    /// Cores the hog loads in the second run.
    #[arg(long, default_value_t = 2)]
    pub cores: usize,
    /// Length of each of the two runs, s.
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Buffer each hog worker streams through, MiB (far beyond the caches).
    #[arg(long, default_value_t = 256)]
    pub hog_mb: usize,
    /// With `--profile drone`: the system configuration to take the real-time settings from
    /// instead of the embedded drone profile, to try candidate settings before they fly.
    #[arg(long)]
    pub rt_from: Option<PathBuf>,
    /// Scenario file (default: the built-in walker).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Where `loadtest.json`, `loadtest.png`, the configuration and each run's flight report go.
    #[arg(long, default_value = "loadtest-out")]
    pub out: PathBuf,
    /// Lay a variant over the load test's configuration too (repeatable), as `cinepilot sim
    /// --variant`.
    #[arg(long = "variant", value_name = "NAME")]
    pub variant: Vec<String>,
}

/// `loadtest.json`.
#[derive(Debug, Serialize)]
struct LoadtestReport<'a> {
    profile: Profile,
    /// What the profile's real-time settings are, in words.
    rt: &'a str,
    machine_cores: usize,
    hog_cores: usize,
    hog_mb_per_core: usize,
    hog_passes: u64,
    pass: bool,
    rules: &'a [Rule],
    quiet: &'a Phase,
    loaded: &'a Phase,
    config: PathBuf,
    chart: PathBuf,
}

pub fn run(args: LoadtestArgs) -> Result<ExitCode, String> {
    if !(args.duration.is_finite() && args.duration >= 5.0) {
        return Err(format!(
            "--duration {}: at least 5 s per run",
            args.duration
        ));
    }
    if args.cores == 0 || args.hog_mb == 0 {
        return Err("--cores and --hog-mb: at least 1".into());
    }
    let machine_cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::fs::create_dir_all(&args.out)
        .map_err(|e| format!("--out '{}': {e}", args.out.display()))?;
    let out = std::fs::canonicalize(&args.out).unwrap_or(args.out.clone());
    let config_path = out.join("base.toml");
    config::write(
        args.profile,
        machine_cores,
        args.rt_from.as_deref(),
        &config_path,
    )?;
    let rt = match (args.profile, &args.rt_from) {
        (Profile::Sim, _) => "the sim profile has no real-time settings: normal scheduling, no pinned CPUs, no locked memory".to_string(),
        (Profile::Drone, None) => "the drone profile's real-time settings: SCHED_FIFO priorities, pinned CPUs, mlockall".to_string(),
        (Profile::Drone, Some(f)) => format!("the real-time settings of {} (SCHED_FIFO priorities, pinned CPUs, mlockall) instead of the drone profile's", f.display()),
    };
    if args.rt_from.is_some() && args.profile == Profile::Sim {
        return Err(
            "--rt-from: only with --profile drone (the sim profile has no real-time settings)"
                .into(),
        );
    }
    println!(
        "cinepilot loadtest: profile {} ({rt}); 2 runs of {:.0} s, the second with a hog on {} of {machine_cores} cores ({} MiB each); output in {}",
        args.profile.name(),
        args.duration,
        args.cores,
        args.hog_mb,
        out.display()
    );
    let stop = supervisor::stop_flag()?;
    let fly = |name: &'static str, hog_cores: usize| -> Result<Phase, String> {
        println!("--- run {name} ---");
        let sim = SimArgs {
            scenario: args.scenario.clone(),
            duration: Some(args.duration),
            out: out.join(name),
            config: Some(config_path.clone()),
            // The recorder's video would be load of the test's own making.
            no_video: true,
            no_signing: false,
            no_actor_gps: false,
            fuse_vision: false,
            unknown_map: false,
            variant: args.variant.clone(),
            kill: Vec::new(),
            stop: Vec::new(),
            // Nor the recording.
            live: crate::fly::args::LiveArgs {
                no_record: true,
                ..Default::default()
            },
        };
        let before = Before {
            loadavg: verdict::loadavg(),
            cpu_ticks: verdict::cpu_ticks(),
            memory_stalls: verdict::memory_stalls(),
        };
        let flight = fly_scenario(&sim, &[])?;
        Ok(phase(name, hog_cores, &flight, before))
    };
    let quiet = fly("quiet", 0)?;
    if stop.load(Ordering::Relaxed) {
        return Err("stopped before the loaded run".into());
    }
    let hog = hog::Hog::start(args.cores, args.hog_mb, machine_cores);
    let loaded = fly("loaded", args.cores);
    let hog_passes = hog.stop();
    let loaded = loaded?;
    let rules = verdict::judge(&quiet, &loaded);
    let pass = rules.iter().all(|r| r.pass);
    println!();
    print!("{}", verdict::table(&quiet, &loaded, &rules, &rt));
    let chart_path = out.join("loadtest.png");
    chart::draw(&quiet, &loaded, &chart_path)?;
    let json_path = out.join("loadtest.json");
    let report = LoadtestReport {
        profile: args.profile,
        rt: &rt,
        machine_cores,
        hog_cores: args.cores,
        hog_mb_per_core: args.hog_mb,
        hog_passes,
        pass,
        rules: &rules,
        quiet: &quiet,
        loaded: &loaded,
        config: config_path,
        chart: chart_path.clone(),
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(&json_path, json).map_err(|e| format!("{}: {e}", json_path.display()))?;
    println!(
        "{}; wrote {} and {}",
        if pass { "PASS" } else { "FAIL" },
        json_path.display(),
        chart_path.display()
    );
    Ok(if pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The machine's counters when a run started.
struct Before {
    loadavg: [f64; 3],
    cpu_ticks: (u64, u64),
    memory_stalls: u64,
}

/// The run's figures.
fn phase(name: &'static str, hog_cores: usize, flight: &Flight, before: Before) -> Phase {
    let r = &flight.report;
    let (all, steal) = verdict::cpu_ticks();
    let (all, steal) = (
        all.saturating_sub(before.cpu_ticks.0),
        steal.saturating_sub(before.cpu_ticks.1),
    );
    Phase {
        name,
        hog_cores,
        duration_s: r.duration_s,
        loadavg: verdict::loadavg(),
        loadavg_before: before.loadavg,
        memory_stalls: verdict::memory_stalls().saturating_sub(before.memory_stalls),
        cpu_steal_pct: if all == 0 {
            0.0
        } else {
            100.0 * steal as f64 / all as f64
        },
        detections_per_s: r.vision.detections_per_s,
        track_losses: r.vision.track_losses,
        restarts: r.restarts.clone(),
        latency: r.latency.clone(),
        report_dir: flight.out.clone(),
        domain: r.domain.clone(),
        shm_after: flight.shm_after,
    }
}

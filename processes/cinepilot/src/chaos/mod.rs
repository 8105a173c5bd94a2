//! `cinepilot chaos`: flies a scenario while a random process is SIGKILLed (or SIGSTOPped, to
//! exercise the watchdog) every few seconds, then judges the flight by the rules a drone must
//! keep whatever dies: no collision; the vehicle never flew an expired trajectory (checked at
//! the simulated flight controller, [`setpoints`]); every killed process back within 1 s;
//! OFFBOARD control regained within 2 s of the autopilot link's return; plans within 1 s of the
//! planner's; no shared-memory growth, and nothing left once the flight ends. The verdict is
//! printed rule by rule, written to `chaos.json` with a timeline (`chaos.png`, [`timeline`]);
//! the exit code is 0 only when every rule holds. The simulator is not a default target:
//! killing it is reported as the vehicle lost.

pub mod setpoints;
pub mod timeline;

use std::path::PathBuf;
use std::process::ExitCode;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::fly::args::{Fault, FaultAction, SimArgs};
use crate::fly::report::FaultOutcome;
use crate::fly::run::{fly_scenario, Flight};

/// [s] a killed process must be up again (READY) within this of being allowed to restart.
const BACK_WITHIN_S: f64 = 1.0;
/// [s] OFFBOARD control must be back within this of the autopilot link's return.
const CONTROL_WITHIN_S: f64 = 2.0;
/// [s] plans must flow again within this of the planner's return.
const PLANS_WITHIN_S: f64 = 1.0;
/// [s] no fault in the first seconds: the vehicle takes off and the loop settles.
const QUIET_START_S: f64 = 8.0;

#[derive(Debug, clap::Args)]
pub struct ChaosArgs {
    /// Scenario file (default: the built-in walker).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Flight length, s.
    #[arg(long, default_value_t = 120.0)]
    pub duration: f64,
    /// A fault every this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub every: f64,
    /// The processes faults may hit (default: every enabled process but the simulator).
    #[arg(long, value_delimiter = ',')]
    pub targets: Vec<String>,
    /// Seed of the fault schedule (the same seed, the same schedule).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Share of the faults that are SIGSTOPs instead of SIGKILLs; half of the stops are held
    /// past the watchdog (the process must be killed as hung and restarted), half are short
    /// (200 ms: the process must live on).
    #[arg(long, default_value_t = 0.3)]
    pub stop_share: f64,
    /// How long a killed process is kept down before the launcher may restart it, s.
    #[arg(long, default_value_t = 0.0)]
    pub down: f64,
    /// The age limit the vehicle's setpoints are checked against, s (default: the autopilot
    /// link's `max_trajectory_age_s`).
    #[arg(long)]
    pub max_trajectory_age: Option<f64>,
    /// Where the flight report, `chaos.json` and `chaos.png` go.
    #[arg(long, default_value = "chaos-out")]
    pub out: PathBuf,
    /// The system configuration the scenario is injected into (default: the sim profile).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Lay a variant over the configuration (repeatable), as `cinepilot sim --variant`.
    #[arg(long = "variant", value_name = "NAME")]
    pub variant: Vec<String>,
}

/// One rule of the verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Rule {
    pub rule: String,
    pub pass: bool,
    pub detail: String,
}

/// `chaos.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ChaosReport {
    pub scenario: String,
    pub seed: u64,
    pub duration_s: f64,
    pub every_s: f64,
    pub targets: Vec<String>,
    pub pass: bool,
    pub rules: Vec<Rule>,
    pub faults: Vec<FaultOutcome>,
    pub setpoints: setpoints::SetpointCheck,
    /// The domain's shared-memory files (count, bytes) before each fault, and after the run.
    pub shm_before_fault: Vec<(usize, u64)>,
    pub shm_after: (usize, u64),
    pub flight_report: PathBuf,
    pub timeline: PathBuf,
}

/// The fault schedule: one every `every` s from [`QUIET_START_S`], each on a random target.
pub fn schedule(args: &ChaosArgs, targets: &[String], watchdog_s: f64) -> Vec<Fault> {
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut out = Vec::new();
    let mut at = QUIET_START_S.max(args.every);
    // Leave the last seconds for the recovery to be seen.
    while at <= args.duration - 5.0 && !targets.is_empty() {
        let process = targets[rng.random_range(0..targets.len())].clone();
        let action = if rng.random_bool(args.stop_share.clamp(0.0, 1.0)) {
            let held_s = if rng.random_bool(0.5) {
                0.2
            } else {
                watchdog_s + 1.0
            };
            FaultAction::Sigstop { held_s }
        } else {
            FaultAction::Sigkill { down_s: args.down }
        };
        out.push(Fault {
            process,
            at_s: at,
            action,
        });
        at += args.every;
    }
    out
}

pub fn run(args: ChaosArgs) -> Result<ExitCode, String> {
    if !(args.duration.is_finite() && args.duration > 10.0) {
        return Err(format!(
            "--duration {}: needs more than 10 s",
            args.duration
        ));
    }
    if !(args.every.is_finite() && args.every >= 1.0) {
        return Err(format!(
            "--every {}: at least 1 s between faults",
            args.every
        ));
    }
    if !(args.down.is_finite() && (0.0..=60.0).contains(&args.down)) {
        return Err(format!("--down {}: 0 to 60 s", args.down));
    }
    let mut base = crate::flight_scenario::base_config(args.config.as_deref())?;
    for v in &args.variant {
        base.add_variant(v).map_err(|e| e.to_string())?;
    }
    let cfg = base.config().map_err(|e| e.to_string())?;
    let enabled: Vec<String> = cfg.graph().enabled().map(|n| n.name.to_string()).collect();
    let targets = if args.targets.is_empty() {
        enabled.iter().filter(|n| *n != "sim").cloned().collect()
    } else {
        for t in &args.targets {
            if !enabled.contains(t) {
                return Err(format!(
                    "--targets {t}: not an enabled process (enabled: {})",
                    enabled.join(", ")
                ));
            }
        }
        args.targets.clone()
    };
    let faults = schedule(&args, &targets, cfg.watchdog().as_secs_f64());
    println!(
        "cinepilot chaos: {} faults on {} over {:.0} s (seed {})",
        faults.len(),
        targets.join(", "),
        args.duration,
        args.seed
    );
    let sim_args = SimArgs {
        scenario: args.scenario.clone(),
        duration: Some(args.duration),
        out: args.out.clone(),
        config: args.config.clone(),
        no_video: true,
        no_signing: false,
        no_actor_gps: false,
        fuse_vision: false,
        unknown_map: false,
        variant: args.variant.clone(),
        kill: Vec::new(),
        stop: Vec::new(),
        live: crate::fly::args::LiveArgs::default(),
    };
    let flight = fly_scenario(&sim_args, &faults)?;
    crate::fly::report::print(&flight.report);
    let max_age_s = args
        .max_trajectory_age
        .unwrap_or(flight.max_trajectory_age_s);
    let check = setpoints::check(
        &flight.recording.truth,
        &flight.recording.trajectories,
        max_age_s,
        flight.recording.t0_mono_s,
    );
    let rules = judge(&flight, &check, max_age_s);
    let pass = rules.iter().all(|r| r.pass);
    let png = flight.out.join("chaos.png");
    if let Err(e) = timeline::draw(&flight, &png) {
        eprintln!("cinepilot chaos: no timeline: {e}");
    }
    let report = ChaosReport {
        scenario: flight.report.scenario.clone(),
        seed: args.seed,
        duration_s: args.duration,
        every_s: args.every,
        targets,
        pass,
        rules,
        faults: flight.report.faults.clone(),
        setpoints: check,
        shm_before_fault: flight.shm_before_fault.clone(),
        shm_after: flight.shm_after,
        flight_report: flight.out.join("report.json"),
        timeline: png,
    };
    let path = flight.out.join("chaos.json");
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    println!();
    println!("Chaos verdict ({} faults):", report.faults.len());
    for r in &report.rules {
        println!(
            "  {} {}: {}",
            if r.pass { "PASS" } else { "FAIL" },
            r.rule,
            r.detail
        );
    }
    println!(
        "  wrote {} and {}",
        path.display(),
        report.timeline.display()
    );
    println!("{}", if pass { "PASS" } else { "FAIL" });
    Ok(if pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The rules, judged on the flight.
fn judge(flight: &Flight, check: &setpoints::SetpointCheck, max_age_s: f64) -> Vec<Rule> {
    let r = &flight.report;
    let mut rules = Vec::new();
    let mut rule = |name: &str, pass: bool, detail: String| {
        rules.push(Rule {
            rule: name.into(),
            pass,
            detail,
        })
    };
    rule(
        "vehicle",
        r.vehicle_lost_s.is_none(),
        match r.vehicle_lost_s {
            Some(t) => format!("vehicle lost: the simulator ended at {t:.1} s"),
            None => "the simulator flew the whole flight".into(),
        },
    );
    let collisions = r.whole_flight.collisions;
    rule(
        "no collision",
        collisions == 0,
        format!(
            "{collisions} collisions, min clearance {}",
            r.whole_flight
                .min_clearance_m
                .map_or("n/a".into(), |c| format!("{c:.2} m"))
        ),
    );
    let expired = &check.from_expired_trajectory;
    rule(
        "no expired trajectory flown",
        expired.is_empty() && check.checked > 0,
        match expired.first() {
            Some(e) => format!(
                "{} of {} checked setpoints came from an expired trajectory (first at {:.2} s, {:.2} s old, limit {max_age_s:.2} s)",
                expired.len(),
                check.checked,
                e.t_s,
                e.age_s
            ),
            None => format!(
                "{} of {} accepted setpoints checked: {} from fresh trajectories, {} holds",
                check.checked, check.accepted, check.from_fresh_trajectory, check.holds
            ),
        },
    );
    // Each timing rule: the delays it measured, per fault (None: it never happened).
    let mut back = Delays::new("processes back within 1 s", BACK_WITHIN_S);
    let mut control = Delays::new(
        "OFFBOARD regained within 2 s of the autopilot's return",
        CONTROL_WITHIN_S,
    );
    let mut plans = Delays::new("plans within 1 s of the planner's return", PLANS_WITHIN_S);
    for f in &r.faults {
        let Some(at) = f.injected_at_s else { continue };
        // A killed process may restart once its hold-down is over.
        let allowed = match f.fault.action {
            FaultAction::Sigkill { down_s } => f.ended_s.unwrap_or(at).max(at + down_s),
            FaultAction::Sigstop { held_s } => f.ended_s.unwrap_or(at + held_s),
        };
        back.add(f, f.back_s.map(|b| b - allowed));
        let Some(b) = f.back_s else { continue };
        match f.fault.process.as_str() {
            "autopilot" => control.add(f, f.control_regained_s.map(|c| c - b)),
            "planner" => plans.add(f, f.resumed_s.map(|p| p - b)),
            _ => {}
        }
    }
    for d in [back, control, plans] {
        let (pass, detail) = d.verdict();
        rule(d.rule, pass, detail);
    }
    let before = &flight.shm_before_fault;
    let baseline = before.first().map_or(0, |b| b.0);
    let grew: Vec<usize> = before
        .iter()
        .map(|b| b.0)
        .filter(|&n| n > baseline)
        .collect();
    rule(
        "no shared-memory growth",
        grew.is_empty() && flight.shm_after.0 == 0,
        format!(
            "{baseline} files before the first fault, at most {} before any later one; {} left after the flight",
            before.iter().map(|b| b.0).max().unwrap_or(0),
            flight.shm_after.0
        ),
    );
    rules
}

/// One timing rule over the faults: the slowest delay within its limit, or the faults over it.
struct Delays {
    rule: &'static str,
    limit_s: f64,
    slowest_s: f64,
    late: Vec<String>,
}

impl Delays {
    fn new(rule: &'static str, limit_s: f64) -> Self {
        Self {
            rule,
            limit_s,
            slowest_s: 0.0,
            late: Vec::new(),
        }
    }

    fn add(&mut self, f: &FaultOutcome, delay_s: Option<f64>) {
        match delay_s {
            Some(d) if d <= self.limit_s => self.slowest_s = self.slowest_s.max(d),
            Some(d) => self.late.push(format!("{} ({d:.2} s)", f.fault)),
            None => self.late.push(format!("{} (never)", f.fault)),
        }
    }

    fn verdict(&self) -> (bool, String) {
        if self.late.is_empty() {
            (true, format!("slowest {:.2} s", self.slowest_s))
        } else {
            (false, format!("late or never: {}", self.late.join("; ")))
        }
    }
}

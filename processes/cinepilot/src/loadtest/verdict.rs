//! What a load test measured in each of its two runs, the rules it is judged by, and the side by
//! side table. The rules are the drone's: the planner misses no deadline of its own (cycle and
//! plan; its inputs' misses are the upstream stages' and are in the table), the tracker misses at
//! most 1 % of its cycles (all its series' misses counted), capture -> gimbal command stays
//! within 15 ms at p99, the detector keeps 15 detections a second; and the run leaves no shared
//! memory behind. Each rule holds only when it holds in both runs, quiet and loaded.
//!
//! Capture -> gimbal command is timed where the command leaves for the gimbal, at the autopilot
//! link (a real-time stage on the drone). The probe times the same command too, but the probe is
//! an observer at normal priority that the drone does not run: its figure adds its own wake-up
//! delay under load, so it is shown in the table and not judged.

use std::fmt::Write;
use std::path::PathBuf;

use serde::Serialize;

use crate::fly::report::StageLatency;

/// [ms] capture -> gimbal command, p99.
pub const GIMBAL_P99_MS: f64 = 15.0;
/// [%] tracker deadline misses per tracker cycle.
pub const TRACKER_MISSES_PCT: f64 = 1.0;
/// [Hz] detections published per second.
pub const DETECTOR_MIN_HZ: f64 = 15.0;
/// The series for capture -> gimbal command: at the stage that sends it to the gimbal.
pub const GIMBAL_SERIES: (&str, &str) = ("autopilot", "e2e.gimbal_cmd");
/// The planner's own deadlines.
const PLANNER_OWN: [&str; 2] = ["cycle", "plan"];

/// One of the two runs.
#[derive(Debug, Clone, Serialize)]
pub struct Phase {
    /// `quiet` or `loaded`.
    pub name: &'static str,
    /// Cores the hog loaded (0 when quiet).
    pub hog_cores: usize,
    /// [s] flight time.
    pub duration_s: f64,
    /// 1, 5 and 15 minute load averages at the end of the run (`/proc/loadavg`).
    pub loadavg: [f64; 3],
    /// ... and just before it started: what else the machine was running.
    pub loadavg_before: [f64; 3],
    /// [%] of the CPU time during the run that the hypervisor gave to others (steal): on a
    /// virtual machine no priority protects a stage from it.
    pub cpu_steal_pct: f64,
    /// Times during the run a task had to reclaim or compact memory itself before it got a
    /// page (`allocstall_*` + `compact_stall` of `/proc/vmstat`): each stalls that task,
    /// whatever its priority, so a machine short of free memory shows here.
    pub memory_stalls: u64,
    pub detections_per_s: f64,
    pub track_losses: usize,
    pub restarts: Vec<(String, u32)>,
    pub latency: Vec<StageLatency>,
    /// The run's flight report and logs.
    pub report_dir: PathBuf,
    /// The run's iceoryx2 domain.
    pub domain: String,
    /// The run's shared-memory files (count, bytes) once it had ended.
    pub shm_after: (usize, u64),
}

impl Phase {
    fn series(&self, process: &str, series: &str) -> Option<&StageLatency> {
        self.latency
            .iter()
            .find(|l| l.process == process && l.series == series)
    }

    /// Deadline misses of every series of `process`.
    pub fn misses(&self, process: &str) -> u64 {
        self.latency
            .iter()
            .filter(|l| l.process == process)
            .map(|l| l.deadline_misses)
            .sum()
    }

    /// [%] the tracker's deadline misses (all its series) per tracker cycle.
    fn tracker_miss_pct(&self) -> Option<f64> {
        let cycles = self.series("tracker", "cycle")?.count;
        (cycles > 0).then(|| 100.0 * self.misses("tracker") as f64 / cycles as f64)
    }

    /// [ms] capture -> gimbal command p99.
    fn gimbal_p99_ms(&self) -> Option<f64> {
        let s = self.series(GIMBAL_SERIES.0, GIMBAL_SERIES.1)?;
        (s.count > 0).then(|| s.p99_us as f64 / 1e3)
    }
}

/// One rule of the verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Rule {
    pub stage: &'static str,
    pub rule: String,
    /// The figure in the quiet and in the loaded run (None: nothing measured, a FAIL).
    pub quiet: Option<f64>,
    pub loaded: Option<f64>,
    pub unit: &'static str,
    pub pass: bool,
}

/// The rules, judged on both runs.
pub fn judge(quiet: &Phase, loaded: &Phase) -> Vec<Rule> {
    let rule =
        |stage, rule: String, unit, f: &dyn Fn(&Phase) -> Option<f64>, ok: &dyn Fn(f64) -> bool| {
            let (q, l) = (f(quiet), f(loaded));
            Rule {
                stage,
                rule,
                quiet: q,
                loaded: l,
                unit,
                pass: q.is_some_and(ok) && l.is_some_and(ok),
            }
        };
    vec![
        rule(
            "planner",
            "own deadline misses (cycle, plan) = 0".into(),
            "",
            &|p| {
                p.series("planner", "cycle")?;
                let own = PLANNER_OWN.iter().filter_map(|s| p.series("planner", s));
                Some(own.map(|s| s.deadline_misses).sum::<u64>() as f64)
            },
            &|v| v == 0.0,
        ),
        rule(
            "tracker",
            format!("deadline misses <= {TRACKER_MISSES_PCT} % of its cycles"),
            "%",
            &|p| p.tracker_miss_pct(),
            &|v| v <= TRACKER_MISSES_PCT,
        ),
        rule(
            "capture -> gimbal",
            format!("p99 <= {GIMBAL_P99_MS} ms at the {}", GIMBAL_SERIES.0),
            "ms",
            &|p| p.gimbal_p99_ms(),
            &|v| v <= GIMBAL_P99_MS,
        ),
        rule(
            "detector",
            format!(">= {DETECTOR_MIN_HZ} detections/s"),
            "/s",
            &|p| Some(p.detections_per_s),
            &|v| v >= DETECTOR_MIN_HZ,
        ),
        rule(
            "shared memory",
            "0 files left once a run ends".into(),
            "files",
            &|p| Some(p.shm_after.0 as f64),
            &|v| v == 0.0,
        ),
    ]
}

/// Every stage's series, quiet beside loaded, and the verdict lines.
pub fn table(quiet: &Phase, loaded: &Phase, rules: &[Rule], note: &str) -> String {
    let mut out = String::new();
    let head = |p: &Phase| {
        format!(
            "{} (load {:.1}->{:.1}, steal {:.1} %, {} mem stalls)",
            if p.hog_cores == 0 {
                "quiet".to_string()
            } else {
                format!("loaded, {} hog cores", p.hog_cores)
            },
            p.loadavg_before[0],
            p.loadavg[0],
            p.cpu_steal_pct,
            p.memory_stalls
        )
    };
    let _ = writeln!(
        out,
        "{:<11} {:<20} | {:^46} | {:^46}",
        "",
        "",
        head(quiet),
        head(loaded)
    );
    let cols = "             count  p99 [ms]  max [ms]     misses";
    let _ = writeln!(out, "{:<11} {:<20} | {cols} | {cols}", "process", "series");
    let mut keys: Vec<(&str, &str)> = Vec::new();
    for l in quiet.latency.iter().chain(&loaded.latency) {
        if !keys.contains(&(&l.process, &l.series)) {
            keys.push((&l.process, &l.series));
        }
    }
    keys.sort();
    let cell = |p: &Phase, k: (&str, &str)| match p.series(k.0, k.1) {
        Some(s) => format!(
            "{:>18} {:>9.2} {:>9.2} {:>10}",
            s.count,
            s.p99_us as f64 / 1e3,
            s.max_us as f64 / 1e3,
            s.deadline_misses
        ),
        None => format!("{:>46}", "-"),
    };
    let mut last = "";
    for k in keys {
        let process = if k.0 == last { "" } else { k.0 };
        last = k.0;
        let _ = writeln!(
            out,
            "{process:<11} {:<20} | {} | {}",
            k.1,
            cell(quiet, k),
            cell(loaded, k)
        );
    }
    let _ = writeln!(
        out,
        "{:<32} | {:>46} | {:>46}",
        "detections/s, track losses",
        format!("{:.1}, {}", quiet.detections_per_s, quiet.track_losses),
        format!("{:.1}, {}", loaded.detections_per_s, loaded.track_losses)
    );
    let _ = writeln!(out);
    let _ = writeln!(out, "verdict ({note}):");
    let fig = |v: Option<f64>, unit: &str| match v {
        Some(v) => format!("{v:.2}{}{unit}", if unit.is_empty() { "" } else { " " }),
        None => "not measured".into(),
    };
    for r in rules {
        let _ = writeln!(
            out,
            "{} {:<18} {:<40} quiet {:>14}, loaded {:>14}",
            if r.pass { "PASS" } else { "FAIL" },
            r.stage,
            r.rule,
            fig(r.quiet, r.unit),
            fig(r.loaded, r.unit)
        );
    }
    out
}

/// `/proc/loadavg`'s three averages (zeros where it cannot be read).
pub fn loadavg() -> [f64; 3] {
    let text = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut out = [0.0; 3];
    for (o, v) in out.iter_mut().zip(text.split_whitespace()) {
        *o = v.parse().unwrap_or(0.0);
    }
    out
}

/// The machine's CPU time so far, in clock ticks: (all, stolen by the hypervisor), from the
/// `cpu` line of `/proc/stat` (zeros where it cannot be read).
pub fn cpu_ticks() -> (u64, u64) {
    let text = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let fields: Vec<u64> = text
        .lines()
        .next()
        .unwrap_or_default()
        .split_whitespace()
        .skip(1)
        .filter_map(|v| v.parse().ok())
        .collect();
    // user nice system idle iowait irq softirq steal [guest guest_nice, already in user]
    let all = fields.iter().take(8).sum();
    (all, fields.get(7).copied().unwrap_or(0))
}

/// Direct reclaim and compaction stalls so far (see [`Phase::memory_stalls`]).
pub fn memory_stalls() -> u64 {
    let text = std::fs::read_to_string("/proc/vmstat").unwrap_or_default();
    text.lines()
        .filter_map(|l| l.split_once(' '))
        .filter(|(k, _)| k.starts_with("allocstall_") || *k == "compact_stall")
        .filter_map(|(_, v)| v.trim().parse::<u64>().ok())
        .sum()
}

//! `cinepilot up`: a thin development launcher. It starts every enabled process as its own OS
//! process, restarts any that dies (exponential backoff, reset once a process has run for
//! `stable_after_ms`), stops them all on SIGTERM/SIGINT, and prints one status line per change.
//! On the drone systemd does the restarting; this stays small on purpose.

use harness::process::ProcessArgs;
use harness::Bus;
use rt_config::SystemConfig;
use shared_types::stats::{name_str, StageStats};
use std::collections::BTreeMap;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

struct Managed {
    name: &'static str,
    child: Option<Child>,
    started: Instant,
    restarts: u32,
    backoff: Duration,
    restart_at: Option<Instant>,
}

/// The directory the process binaries live in: beside this executable.
pub fn bin_dir() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.to_path_buf()))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// The arguments that hand a child the same configuration as ours.
pub fn child_args(args: &ProcessArgs) -> Vec<String> {
    let mut out = Vec::new();
    match &args.config {
        Some(p) => {
            let abs = std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
            out.extend(["--config".to_string(), abs.display().to_string()]);
        }
        None => out.extend(["--profile".to_string(), args.profile.clone()]),
    }
    if let Some(d) = &args.domain {
        out.extend(["--domain".to_string(), d.clone()]);
    }
    out
}

/// Where status lines go: stdout, or above a progress bar.
pub type Printer = Box<dyn Fn(&str)>;

/// Stamps status lines with the time since the launcher started.
pub struct Clock {
    t0: Instant,
    print: Printer,
}

impl Clock {
    pub fn new(print: Printer) -> Self {
        Self {
            t0: Instant::now(),
            print,
        }
    }

    pub fn line(&self, msg: std::fmt::Arguments<'_>) {
        (self.print)(&format!(
            "[{:8.2} s] {msg}",
            self.t0.elapsed().as_secs_f64()
        ));
    }
}

fn spawn(m: &mut Managed, args: &[String], clock: &Clock, log_dir: Option<&std::path::Path>) {
    let exe = bin_dir().join(format!("cinepilot-{}", m.name));
    let mut cmd = Command::new(&exe);
    cmd.args(args).stdin(Stdio::null());
    if let Some(dir) = log_dir {
        // Appended, so a restarted process's lines follow those of the one that died.
        let path = dir.join(format!("{}.log", m.name));
        let open = || {
            std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(&path)
        };
        match (open(), open()) {
            (Ok(out), Ok(err)) => {
                cmd.stdout(out).stderr(err);
            }
            (Err(e), _) | (_, Err(e)) => clock.line(format_args!(
                "{}: cannot open its log {}: {e}; it logs to the terminal",
                m.name,
                path.display()
            )),
        }
    }
    // Own process group: a Ctrl-C in the terminal reaches the launcher only, which then stops
    // the children in order instead of racing their deaths with restarts.
    cmd.process_group(0);
    // SAFETY: the closure runs in the forked child before exec and only calls prctl, which is
    // async-signal-safe. If the launcher dies, the children get SIGTERM instead of living on.
    unsafe {
        cmd.pre_exec(|| {
            nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM)
                .map_err(std::io::Error::from)
        });
    }
    match cmd.spawn() {
        Ok(child) => {
            let restart = if m.restarts > 0 {
                format!(" (restart {})", m.restarts)
            } else {
                String::new()
            };
            clock.line(format_args!(
                "{}: started, pid {}{restart}",
                m.name,
                child.id()
            ));
            m.child = Some(child);
            m.started = Instant::now();
        }
        Err(e) => {
            clock.line(format_args!(
                "{}: cannot start {}: {e}",
                m.name,
                exe.display()
            ));
            m.restart_at = Some(Instant::now() + m.backoff);
        }
    }
}

fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(0), _) => "exited normally".into(),
        (Some(c), _) => format!("exited with code {c}"),
        (_, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".into(),
    }
}

/// The process set of one configuration under supervision.
pub struct Launcher {
    clock: Clock,
    managed: Vec<Managed>,
    child_args: Vec<String>,
    initial: Duration,
    max: Duration,
    stable: Duration,
    stop_timeout: Duration,
    stats: harness::Subscriber<StageStats>,
    log_dir: Option<PathBuf>,
    /// The latest latency summary of every process, by name.
    pub latest: BTreeMap<String, StageStats>,
    _bus: Bus,
}

/// What the launcher saw, for the report at the end.
pub struct Outcome {
    /// Restarts per process.
    pub restarts: Vec<(&'static str, u32)>,
    pub latest: BTreeMap<String, StageStats>,
}

impl Launcher {
    /// Starts every enabled process of `cfg` (at the first [`Launcher::poll`]).
    /// With `log_dir`, each process's output goes to `<log_dir>/<name>.log` instead of the
    /// terminal.
    pub fn start(
        args: &ProcessArgs,
        cfg: &SystemConfig,
        print: Printer,
        log_dir: Option<PathBuf>,
    ) -> Result<Self, String> {
        if let Some(dir) = &log_dir {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let clock = Clock::new(print);
        let l = &cfg.launcher;
        let initial = Duration::from_millis(l.restart_initial_ms);
        let bus = Bus::open(&cfg.system.domain, "launcher").map_err(|e| e.to_string())?;
        let stats = bus
            .subscriber::<StageStats>(shared_types::topics::STATS.max_queue)
            .map_err(|e| e.to_string())?;
        let managed: Vec<Managed> = cfg
            .graph()
            .enabled()
            .map(|node| Managed {
                name: node.name,
                child: None,
                started: Instant::now(),
                restarts: 0,
                backoff: initial,
                restart_at: Some(Instant::now()),
            })
            .collect();
        if managed.is_empty() {
            return Err("the configuration enables no process".into());
        }
        clock.line(format_args!(
            "cinepilot up: domain '{}', {} processes",
            cfg.system.domain,
            managed.len()
        ));
        Ok(Self {
            clock,
            managed,
            child_args: child_args(args),
            initial,
            max: Duration::from_millis(l.restart_max_ms),
            stable: Duration::from_millis(l.stable_after_ms),
            stop_timeout: Duration::from_millis(l.stop_timeout_ms),
            stats,
            log_dir,
            latest: BTreeMap::new(),
            _bus: bus,
        })
    }

    /// One round: reaps processes that died, restarts those due, collects latency summaries.
    pub fn poll(&mut self) {
        let clock = &self.clock;
        for m in self.managed.iter_mut() {
            if let Some(child) = m.child.as_mut() {
                if let Ok(Some(status)) = child.try_wait() {
                    let ran = m.started.elapsed();
                    m.child = None;
                    if status.code() == Some(rt_config::EXIT_CONFIG) {
                        // A configuration error does not fix itself: restarting would only spin.
                        clock.line(format_args!(
                            "{}: refused its configuration (exit code 2, see its message); not restarting",
                            m.name
                        ));
                        m.restart_at = None;
                        continue;
                    }
                    m.backoff = if ran >= self.stable {
                        self.initial
                    } else {
                        (m.backoff * 2).min(self.max)
                    };
                    m.restarts += 1;
                    let at = Instant::now() + m.backoff;
                    // A process held down by fault injection restarts when the hold ends.
                    m.restart_at = Some(m.restart_at.map_or(at, |held| held.max(at)));
                    clock.line(format_args!(
                        "{}: {} after {:.2} s; restart {} in {} ms",
                        m.name,
                        describe(status),
                        ran.as_secs_f64(),
                        m.restarts,
                        m.restart_at.map_or(0, |t| t
                            .saturating_duration_since(Instant::now())
                            .as_millis())
                    ));
                }
            }
            if m.child.is_none() && m.restart_at.is_some_and(|t| Instant::now() >= t) {
                m.restart_at = None;
                spawn(m, &self.child_args, clock, self.log_dir.as_deref());
            }
        }
        let latest = &mut self.latest;
        self.stats.take_each(|st| {
            latest.insert(name_str(&st.process), *st);
        });
    }

    /// Fault injection: SIGKILLs the process `name` and keeps it down for at least `down`
    /// (then the normal restart follows). Returns its pid, or None if it was not running.
    pub fn kill(&mut self, name: &str, down: Duration) -> Option<u32> {
        let m = self.managed.iter_mut().find(|m| m.name == name)?;
        let child = m.child.as_mut()?;
        let pid = child.id();
        let _ = child.kill();
        m.restart_at = Some(Instant::now() + down);
        self.clock.line(format_args!(
            "{name}: fault injection: SIGKILL to pid {pid}, held down {} ms",
            down.as_millis()
        ));
        Some(pid)
    }

    /// Stops every process in order (SIGTERM, then SIGKILL after the stop timeout).
    pub fn stop(mut self) -> Outcome {
        let clock = &self.clock;
        clock.line(format_args!("stopping"));
        for m in &self.managed {
            if let Some(child) = &m.child {
                let _ = nix::sys::signal::kill(
                    nix::unistd::Pid::from_raw(child.id() as i32),
                    nix::sys::signal::Signal::SIGTERM,
                );
            }
        }
        let t0 = Instant::now();
        for m in self.managed.iter_mut() {
            if let Some(mut child) = m.child.take() {
                loop {
                    if let Ok(Some(status)) = child.try_wait() {
                        clock.line(format_args!("{}: {}", m.name, describe(status)));
                        break;
                    }
                    if t0.elapsed() > self.stop_timeout {
                        let _ = child.kill();
                        let _ = child.wait();
                        clock.line(format_args!(
                            "{}: killed after {} ms stop timeout",
                            m.name,
                            self.stop_timeout.as_millis()
                        ));
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
        }
        // The last summaries the processes published on their way out.
        let latest = &mut self.latest;
        self.stats.take_each(|st| {
            latest.insert(name_str(&st.process), *st);
        });
        Outcome {
            restarts: self.managed.iter().map(|m| (m.name, m.restarts)).collect(),
            latest: std::mem::take(&mut self.latest),
        }
    }
}

/// Signals that ask the launcher to stop (SIGTERM, SIGINT), as a flag.
pub fn stop_flag() -> Result<Arc<AtomicBool>, String> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| format!("cannot handle signals: {e}"))?;
    }
    Ok(stop)
}

/// `cinepilot up`.
pub fn run(
    args: &ProcessArgs,
    cfg: SystemConfig,
    duration: Option<f64>,
) -> Result<ExitCode, String> {
    let stop = stop_flag()?;
    let mut launcher = Launcher::start(args, &cfg, Box::new(|l| println!("{l}")), None)?;
    let deadline = duration.map(|s| Instant::now() + Duration::from_secs_f64(s));
    while !stop.load(Ordering::Relaxed) && deadline.is_none_or(|d| Instant::now() < d) {
        launcher.poll();
        std::thread::sleep(Duration::from_millis(20));
    }
    let outcome = launcher.stop();
    println!();
    println!(
        "restarts: {}",
        outcome
            .restarts
            .iter()
            .map(|(name, n)| format!("{name} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!("{}", crate::top::table(&outcome.latest));
    Ok(ExitCode::SUCCESS)
}

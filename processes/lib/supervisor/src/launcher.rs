//! The development launcher behind `cinepilot up`: it starts every enabled process as its own
//! OS process, restarts any that dies (exponential backoff, reset once a process has run for
//! `stable_after_ms`) except after an exit that says "fix something first" (2, 3), kills and
//! restarts a process whose loop stopped for longer than its watchdog (the same notify
//! protocol systemd uses, see [`crate::watchdog`]), stops them all in order, and prints one
//! status line per change. On the drone systemd does the restarting; this stays small on
//! purpose.

use crate::runs::RunHistory;
use crate::watchdog::{self, Hang, Liveness, NotifySocket, SocketDir};
use harness::process::{ProcessArgs, EXIT_NO_RESTART};
use harness::Bus;
use rt_config::SystemConfig;
use shared_types::stats::StageStats;
use std::collections::BTreeMap;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

struct Managed {
    name: &'static str,
    child: Option<Child>,
    started: Instant,
    restarts: u32,
    backoff: Duration,
    restart_at: Option<Instant>,
    /// Where the child's notify messages arrive (None: the socket could not be made, so the
    /// child runs without a watchdog, which the launcher said when it started).
    notify: Option<NotifySocket>,
    live: Liveness,
    hangs: u32,
    /// Set when the launcher killed the child as hung, so its death is told as a hang.
    hung: Option<Hang>,
    /// Fault injection: when a SIGSTOPped child gets its SIGCONT.
    cont_at: Option<Instant>,
}

/// What happened to a process, with the time it happened (for fault reports).
#[derive(Debug, Clone, PartialEq)]
pub enum EventKind {
    Started {
        pid: u32,
    },
    /// It said READY (its ports are up).
    Ready,
    /// It ended; `hung` when the launcher killed it for a silent watchdog.
    Ended {
        how: String,
        hung: bool,
    },
    /// It will not be restarted (exit 2 or 3).
    GivenUp {
        code: i32,
    },
    /// Fault injection: SIGKILL, SIGSTOP, SIGCONT.
    Injected {
        signal: &'static str,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub at: Instant,
    pub process: &'static str,
    pub kind: EventKind,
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
    /// [ns, CLOCK_MONOTONIC] the same instant, for the children (`CINEPILOT_RUN_START_NS`).
    t0_ns: u64,
    print: Printer,
}

impl Clock {
    pub fn new(print: Printer) -> Self {
        Self {
            t0: Instant::now(),
            t0_ns: shared_types::monotonic_ns(),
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

fn spawn(
    m: &mut Managed,
    args: &[String],
    clock: &Clock,
    log_dir: Option<&std::path::Path>,
    events: &mut Vec<Event>,
) {
    let exe = bin_dir().join(format!("cinepilot-{}", m.name));
    let mut cmd = Command::new(&exe);
    cmd.args(args).stdin(Stdio::null());
    // The run's clock, so that a restarted process (the director's shot timeline) keeps to it.
    cmd.env("CINEPILOT_RUN_START_NS", clock.t0_ns.to_string());
    if let Some(n) = &m.notify {
        // What the last run said is not this run's news.
        n.drain();
        cmd.env("NOTIFY_SOCKET", n.path());
    }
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
            events.push(Event {
                at: Instant::now(),
                process: m.name,
                kind: EventKind::Started { pid: child.id() },
            });
            m.child = Some(child);
            m.started = Instant::now();
            m.live = Liveness::new(m.started);
            m.hung = None;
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
    watchdog: Duration,
    domain: String,
    history: RunHistory,
    /// Everything that happened to the processes, in order.
    pub events: Vec<Event>,
    _bus: Bus,
    // Last: the sockets close before their directory goes.
    _sockets: Option<SocketDir>,
}

/// What the launcher saw, for the report at the end.
pub struct Outcome {
    /// Restarts per process.
    pub restarts: Vec<(&'static str, u32)>,
    /// Times a process was killed as hung, per process.
    pub hangs: Vec<(&'static str, u32)>,
    /// Every process's latency summary, its runs merged ([`crate::runs`]).
    pub latest: BTreeMap<String, StageStats>,
    /// Runs per process that published a summary.
    pub runs: BTreeMap<String, usize>,
    pub events: Vec<Event>,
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
        // What killed runs left behind (this domain's included) goes before anything starts.
        for c in harness::clean::clean_all() {
            clock.line(format_args!("cleaned up {c}"));
        }
        let l = &cfg.launcher;
        let initial = Duration::from_millis(l.restart_initial_ms);
        let bus = Bus::open(&cfg.system.domain, "launcher").map_err(|e| e.to_string())?;
        let stats = bus
            .subscriber::<StageStats>(shared_types::topics::STATS.max_queue)
            .map_err(|e| e.to_string())?;
        let sockets = SocketDir::create(&cfg.system.domain)
            .map_err(|e| clock.line(format_args!("no watchdog (cannot make its sockets): {e}")))
            .ok();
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
                notify: sockets.as_ref().and_then(|dir| {
                    NotifySocket::bind(dir, node.name)
                        .map_err(|e| {
                            clock.line(format_args!("{}: no watchdog socket: {e}", node.name))
                        })
                        .ok()
                }),
                live: Liveness::new(Instant::now()),
                hangs: 0,
                hung: None,
                cont_at: None,
            })
            .collect();
        if managed.is_empty() {
            return Err("the configuration enables no process".into());
        }
        clock.line(format_args!(
            "cinepilot up: domain '{}', {} processes, watchdog {:.1} s",
            cfg.system.domain,
            managed.len(),
            cfg.watchdog().as_secs_f64()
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
            watchdog: cfg.watchdog(),
            domain: cfg.system.domain.clone(),
            history: RunHistory::default(),
            events: Vec::new(),
            _bus: bus,
            _sockets: sockets,
        })
    }

    /// One round: hears the children's notify messages, kills the hung, reaps processes that
    /// died, restarts those due, ends fault-injection stops, collects latency summaries.
    pub fn poll(&mut self) {
        let clock = &self.clock;
        let events = &mut self.events;
        let now = Instant::now();
        for m in self.managed.iter_mut() {
            if let Some(n) = &m.notify {
                for notice in n.drain() {
                    if notice == watchdog::Notice::Ready && !m.live.ready() && m.child.is_some() {
                        events.push(Event {
                            at: now,
                            process: m.name,
                            kind: EventKind::Ready,
                        });
                    }
                    m.live.hear(notice, now);
                }
            }
            if m.cont_at.is_some_and(|t| now >= t) {
                m.cont_at = None;
                if let Some(child) = &m.child {
                    signal(child, nix::sys::signal::Signal::SIGCONT);
                    events.push(Event {
                        at: now,
                        process: m.name,
                        kind: EventKind::Injected { signal: "SIGCONT" },
                    });
                }
            }
            if let Some(child) = m.child.as_mut() {
                if m.hung.is_none() && m.notify.is_some() {
                    if let Some(hang) = m.live.hang(now, self.watchdog) {
                        clock.line(format_args!(
                            "{}: {hang}; SIGKILL to pid {}",
                            m.name,
                            child.id()
                        ));
                        let _ = child.kill();
                        m.hung = Some(hang);
                        m.hangs += 1;
                    }
                }
                if let Ok(Some(status)) = child.try_wait() {
                    let ran = m.started.elapsed();
                    m.child = None;
                    m.cont_at = None;
                    let how = match m.hung {
                        Some(hang) => hang.to_string(),
                        None => describe(status),
                    };
                    events.push(Event {
                        at: now,
                        process: m.name,
                        kind: EventKind::Ended {
                            how: how.clone(),
                            hung: m.hung.is_some(),
                        },
                    });
                    if let Some(code) = status.code().filter(|c| EXIT_NO_RESTART.contains(c)) {
                        // A configuration, file, device or real-time refusal does not fix
                        // itself: restarting would only spin.
                        clock.line(format_args!(
                            "{}: exited with code {code} at start-up (see its message: fix it, \
                             then start again); not restarting",
                            m.name
                        ));
                        events.push(Event {
                            at: now,
                            process: m.name,
                            kind: EventKind::GivenUp { code },
                        });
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
                        "{}: {how} after {:.2} s; restart {} in {} ms",
                        m.name,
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
                spawn(m, &self.child_args, clock, self.log_dir.as_deref(), events);
            }
        }
        let history = &mut self.history;
        self.stats.take_each(|st| history.take(st));
    }

    /// The names of the managed processes, in start order.
    pub fn names(&self) -> Vec<&'static str> {
        self.managed.iter().map(|m| m.name).collect()
    }

    /// Fault injection: SIGSTOPs the process `name` and SIGCONTs it after `held` (unless the
    /// watchdog kills it first, when `held` is longer than the watchdog). Returns its pid.
    pub fn suspend(&mut self, name: &str, held: Duration) -> Option<u32> {
        let m = self.managed.iter_mut().find(|m| m.name == name)?;
        let child = m.child.as_ref()?;
        let pid = child.id();
        signal(child, nix::sys::signal::Signal::SIGSTOP);
        m.cont_at = Some(Instant::now() + held);
        self.events.push(Event {
            at: Instant::now(),
            process: m.name,
            kind: EventKind::Injected { signal: "SIGSTOP" },
        });
        self.clock.line(format_args!(
            "{name}: fault injection: SIGSTOP to pid {pid} for {} ms",
            held.as_millis()
        ));
        Some(pid)
    }

    /// Fault injection: SIGKILLs the process `name` and keeps it down for at least `down`
    /// (then the normal restart follows). Returns its pid, or None if it was not running.
    pub fn kill(&mut self, name: &str, down: Duration) -> Option<u32> {
        let m = self.managed.iter_mut().find(|m| m.name == name)?;
        let child = m.child.as_mut()?;
        let pid = child.id();
        let _ = child.kill();
        m.restart_at = Some(Instant::now() + down);
        self.events.push(Event {
            at: Instant::now(),
            process: m.name,
            kind: EventKind::Injected { signal: "SIGKILL" },
        });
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
                signal(child, nix::sys::signal::Signal::SIGTERM);
                // A child held by fault injection must run to hear the SIGTERM.
                signal(child, nix::sys::signal::Signal::SIGCONT);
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
        let history = &mut self.history;
        self.stats.take_each(|st| history.take(st));
        let names: Vec<&'static str> = self.names();
        let outcome = Outcome {
            restarts: self.managed.iter().map(|m| (m.name, m.restarts)).collect(),
            hangs: self.managed.iter().map(|m| (m.name, m.hangs)).collect(),
            latest: self.history.merged(),
            runs: names
                .iter()
                .map(|n| (n.to_string(), self.history.runs(n)))
                .collect(),
            events: std::mem::take(&mut self.events),
        };
        // Every process has ended; with the launcher's own ports closed, nothing of the
        // domain is left in use, and its last file (the node counter) can go.
        let domain = self.domain.clone();
        drop(self.stats);
        drop(self._bus);
        let cleaned = harness::clean::clean_domain(&domain);
        if !cleaned.domain_removed {
            self.clock
                .line(format_args!("shared memory not fully removed: {cleaned}"));
        }
        outcome
    }
}

fn signal(child: &Child, sig: nix::sys::signal::Signal) {
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(child.id() as i32), sig);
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

//! Helpers for whole-system tests: find the built binaries, give each test its own iceoryx2
//! domain and config, run processes that are always killed when the test ends, read what the
//! probe recorded.
//!
//! The binaries must be built first, with the same profile as the tests:
//! `cargo build --release --workspace && cargo test --release --workspace`.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A built binary of the workspace, next to the test executable's profile directory.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps");
    let path = profile_dir.join(name);
    assert!(
        path.is_file(),
        "{} is not built: run `cargo build --release --workspace` before the tests",
        path.display()
    );
    path
}

/// A UDP port on loopback that was free a moment ago (for MAVLink peers in tests).
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free loopback UDP port")
        .port()
}

/// A domain name no other test (or run) uses.
pub fn unique_domain(test: &str) -> String {
    static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    format!("cpt_{}_{}_{n}", test, std::process::id())
}

/// A temporary directory with a config file in it.
pub struct TestConfig {
    pub dir: tempfile::TempDir,
    pub path: PathBuf,
    pub domain: String,
}

impl TestConfig {
    /// Writes `[system]` with a fresh domain and the stats dir in the temp dir, then `body`, in
    /// which `{dir}` stands for the temp dir.
    pub fn new(test: &str, body: &str) -> Self {
        let dir = tempfile::tempdir().expect("tempdir");
        let body = body.replace("{dir}", &dir.path().display().to_string());
        let domain = unique_domain(test);
        let text = format!(
            "[system]\ndomain = \"{domain}\"\nstats_dir = \"{}\"\nstats_period_ms = 200\n\n{body}",
            dir.path().join("stats").display()
        );
        let path = dir.path().join("cinepilot.toml");
        std::fs::write(&path, text).expect("write config");
        Self { dir, path, domain }
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

/// A test's domain goes with it: what its processes left (a SIGKILLed launcher, a test that
/// failed half-way) is removed once none of them is alive, so the suite leaves /dev/shm and
/// /tmp/iceoryx2 as it found them.
impl Drop for TestConfig {
    fn drop(&mut self) {
        // Children of a killed launcher get SIGTERM and need a moment to end.
        for _ in 0..50 {
            if harness::clean::clean_domain(&self.domain).alive_nodes == 0 {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// A child process killed (SIGKILL) and reaped when dropped, with its stdout lines on a channel.
pub struct Proc {
    pub child: Child,
    pub lines: mpsc::Receiver<String>,
    /// Every stdout line so far, including those `wait_line` consumed.
    pub seen: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl Proc {
    pub fn spawn(exe: &Path, args: &[&str]) -> Self {
        let mut child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {}: {e}", exe.display()));
        let out = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let log = std::sync::Arc::clone(&seen);
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                log.lock().expect("log lock").push(line.clone());
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self { child, lines, seen }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Waits up to `timeout` for a stdout line for which `f` returns Some.
    pub fn wait_line<T>(
        &self,
        timeout: Duration,
        mut f: impl FnMut(&str) -> Option<T>,
    ) -> Option<T> {
        let end = Instant::now() + timeout;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    if let Some(v) = f(&line) {
                        return Some(v);
                    }
                }
                Err(_) => return None,
            }
        }
        None
    }

    /// Sends SIGTERM and waits up to `timeout` for the exit; SIGKILL after that.
    pub fn terminate(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.pid()),
            nix::sys::signal::Signal::SIGTERM,
        );
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// One line of a probe record file: a message (`kind` = "message") or a missed deadline
/// (`kind` = "deadline_missed", only `topic` and `t_rx_ns` set).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub kind: String,
    pub topic: String,
    pub seq: u64,
    pub t_origin_ns: u64,
    pub t_publish_ns: u64,
    pub t_rx_ns: u64,
    pub checksum: u64,
}

/// The messages the probe recorded so far (a partially written last line is skipped).
pub fn read_records(path: &Path) -> Vec<Record> {
    read_all_records(path)
        .into_iter()
        .filter(|r| r.kind == "message")
        .collect()
}

/// Every line the probe recorded so far, messages and missed deadlines.
pub fn read_all_records(path: &Path) -> Vec<Record> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .map(|v| Record {
            kind: v["kind"].as_str().unwrap_or_default().to_string(),
            topic: v["topic"].as_str().unwrap_or_default().to_string(),
            seq: v["seq"].as_u64().unwrap_or_default(),
            t_origin_ns: v["t_origin_ns"].as_u64().unwrap_or_default(),
            t_publish_ns: v["t_publish_ns"].as_u64().unwrap_or_default(),
            t_rx_ns: v["t_rx_ns"].as_u64().unwrap_or_default(),
            checksum: v["checksum"].as_u64().unwrap_or_default(),
        })
        .collect()
}

/// Polls `f` every 10 ms until it returns Some or `timeout` passes.
pub fn eventually<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return Some(v);
        }
        if Instant::now() > end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Files of `domain` under /dev/shm and the iceoryx2 root directory.
pub fn ipc_files(domain: &str) -> usize {
    harness::clean::domain_files(domain).0
}

/// Fails (does not skip) when python3 cannot import `module`: the reference peers are part of
/// the set-up (`bash .ci/setup`).
pub fn require_python_module(module: &str) {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "python3 with {module} is required (`bash .ci/setup`)");
}

/// A Python peer script (pymavlink speaking MAVLink 2: `MAVLINK20=1`) whose stdout is read
/// in the background, since its report may be larger than a pipe buffer.
pub struct PythonPeer {
    pub child: Child,
    stdout: Option<std::thread::JoinHandle<std::io::Result<String>>>,
}

impl PythonPeer {
    pub fn spawn(script: &str, args: &[&str]) -> Self {
        let mut child = Command::new("python3")
            .arg(script)
            .args(args)
            .env("MAVLINK20", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("python3 starts");
        let mut out = child.stdout.take().expect("piped stdout");
        let stdout = std::thread::spawn(move || {
            let mut s = String::new();
            std::io::Read::read_to_string(&mut out, &mut s).map(|_| s)
        });
        Self {
            child,
            stdout: Some(stdout),
        }
    }

    /// Everything the script printed (after it exited).
    pub fn output(&mut self) -> String {
        let reader = self.stdout.take().expect("output read once");
        reader
            .join()
            .expect("reader thread")
            .expect("stdout readable")
    }
}

impl Drop for PythonPeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The number at a dotted `path` of a JSON report (`score.distance_to_shot_m.median`); panics
/// naming the path when it is missing or not a number.
pub fn report_number(v: &serde_json::Value, path: &str) -> f64 {
    path.split('.')
        .fold(v, |v, k| &v[k])
        .as_f64()
        .unwrap_or_else(|| panic!("report field {path} is not a number: {v:#}"))
}

/// Runs `cinepilot sim` with `args` into `out` (the whole flight, up to `timeout`) and returns
/// the parsed `report.json` and every stdout line.
pub fn fly_sim(out: &Path, args: &[&str], timeout: Duration) -> (serde_json::Value, Vec<String>) {
    let out_s = out.display().to_string();
    let mut all = vec!["sim", "--out", out_s.as_str()];
    all.extend_from_slice(args);
    let mut sim = Proc::spawn(&bin("cinepilot"), &all);
    let lines = sim.finish(timeout);
    (read_report(out, &lines), lines)
}

/// `out/report.json`, parsed (`lines`: the flight's output, for the message when it is missing).
pub fn read_report(out: &Path, lines: &[String]) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join("report.json"))
        .unwrap_or_else(|e| panic!("report.json not written ({e}): {lines:#?}"));
    serde_json::from_str(&text).expect("report.json is JSON")
}

impl Proc {
    /// Waits up to `timeout` for the process to end successfully; returns every stdout line.
    pub fn finish(&mut self, timeout: Duration) -> Vec<String> {
        let start = Instant::now();
        let status = loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                break status;
            }
            assert!(
                start.elapsed() < timeout,
                "the process did not finish within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        // Let the reader thread drain the last lines.
        std::thread::sleep(Duration::from_millis(200));
        let lines = self.seen.lock().unwrap().clone();
        assert!(status.success(), "it failed ({status}): {lines:#?}");
        lines
    }
}

/// The value of counter `key` in the harness's `counters` log line (`key=N` or, when it changed
/// since the last line, `key=N(+d)`); `None` when the line does not hold it.
pub fn counter_in_line(line: &str, key: &str) -> Option<u64> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
        .and_then(|v| v.split('(').next())
        .and_then(|v| v.parse().ok())
}

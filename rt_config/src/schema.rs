//! The configuration's types. Every struct denies unknown keys, so a typo is an error, not a
//! silently ignored setting.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The whole system.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SystemConfig {
    pub system: System,
    #[serde(default)]
    pub launcher: Launcher,
    #[serde(default)]
    pub frames: Frames,
    /// The camera's params are typed by `camera::CameraParams` (the source: file, V4L2,
    /// GStreamer or the simulator's view).
    #[serde(default = "Process::disabled")]
    pub camera: Process<toml::Table>,
    #[serde(default = "Process::disabled")]
    pub probe: Process<ProbeParams>,
    /// The detector's params are typed by `cinepilot_detector` (model, thresholds, classes).
    #[serde(default = "Process::disabled")]
    pub detector: Process<toml::Table>,
    /// The tracker + gimbal PD's params are typed by `cinepilot_tracker`.
    #[serde(default = "Process::disabled")]
    pub tracker: Process<toml::Table>,
    /// The forecaster's params are its library's `ForecasterConfig`, typed by the process (see
    /// [`SystemConfig::params`]): this crate does not depend on the algorithm crates.
    #[serde(default = "Process::disabled")]
    pub forecaster: Process<toml::Table>,
    /// The planner's params are `cinepilot_planner::process::PlannerParams`.
    #[serde(default = "Process::disabled")]
    pub planner: Process<toml::Table>,
    /// The autopilot link's params are `autopilot::AutopilotParams`.
    #[serde(default = "Process::disabled")]
    pub autopilot: Process<toml::Table>,
    /// The simulator's params are `cinepilot_sim::process::SimParams`.
    #[serde(default = "Process::disabled")]
    pub sim: Process<toml::Table>,
    /// The file this configuration was read from, for error messages.
    #[serde(skip)]
    pub source: PathBuf,
}

impl SystemConfig {
    /// The params table of `section` as the process's own type `P`, with errors that name the
    /// file and the key (`forecaster.params.filter.gate_chi2`).
    pub fn params<P: serde::de::DeserializeOwned>(
        &self,
        section: &str,
        table: &toml::Table,
    ) -> Result<P, crate::ConfigError> {
        crate::load::typed_params(&self.source, section, table)
    }

    /// Every process section, by name, for the launcher.
    pub fn processes(&self) -> Vec<(&'static str, Common<'_>)> {
        vec![
            ("camera", self.camera.common()),
            ("probe", self.probe.common()),
            ("detector", self.detector.common()),
            ("tracker", self.tracker.common()),
            ("forecaster", self.forecaster.common()),
            ("planner", self.planner.common()),
            ("autopilot", self.autopilot.common()),
            ("sim", self.sim.common()),
        ]
    }

    /// The common settings of the process named `name`.
    pub fn common(&self, name: &str) -> Option<Common<'_>> {
        self.processes()
            .into_iter()
            .find(|(n, _)| *n == name)
            .map(|(_, c)| c)
    }
}

/// System-wide settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct System {
    /// The iceoryx2 domain: the prefix of every shared-memory resource. Processes of different
    /// domains never see each other (the simulator, a flight and each test use their own).
    pub domain: String,
    /// Where every process writes its full latency histograms at shutdown.
    #[serde(default = "default_stats_dir")]
    pub stats_dir: PathBuf,
    /// [ms] how often each process publishes its latency summary.
    #[serde(default = "default_stats_period_ms")]
    pub stats_period_ms: f64,
    /// Make a refused real-time setting (priority, affinity, memory lock) a hard error.
    #[serde(default)]
    pub rt_required: bool,
    /// `tracing` filter (`info`, `cinepilot_camera=debug`, ...); `RUST_LOG` overrides it.
    #[serde(default = "default_log")]
    pub log: String,
    /// The origin of the local ENU frame: geodetic positions (GPS fixes) are converted about it,
    /// once, at the boundary.
    #[serde(default)]
    pub origin: Origin,
}

/// A WGS-84 position: the local frame's origin.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Origin {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// [m] above the WGS-84 ellipsoid.
    pub alt_m: f64,
}

impl Default for Origin {
    /// PX4 SITL's default home, so the simulator and PX4 tools agree out of the box.
    fn default() -> Self {
        Self {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 488.0,
        }
    }
}

fn default_stats_dir() -> PathBuf {
    PathBuf::from("/tmp/cinepilot/stats")
}
fn default_stats_period_ms() -> f64 {
    1000.0
}
fn default_log() -> String {
    "info".into()
}

/// How `cinepilot up` restarts processes that die.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Launcher {
    /// [ms] first restart delay.
    pub restart_initial_ms: u64,
    /// [ms] the delay doubles on each quick death up to this.
    pub restart_max_ms: u64,
    /// [ms] a process that ran this long before dying restarts after the initial delay again.
    pub stable_after_ms: u64,
    /// [ms] on shutdown, SIGTERM then SIGKILL after this.
    pub stop_timeout_ms: u64,
}

impl Default for Launcher {
    fn default() -> Self {
        Self {
            restart_initial_ms: 100,
            restart_max_ms: 5000,
            stable_after_ms: 1000,
            stop_timeout_ms: 3000,
        }
    }
}

/// The image format on the `frames` topic.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Frames {
    /// [px]
    pub width: u32,
    /// [px]
    pub height: u32,
    /// `bgr8` or `mono8`.
    pub pixel_format: String,
}

impl Default for Frames {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            pixel_format: "bgr8".into(),
        }
    }
}

impl Frames {
    /// Bytes of one frame (rows are packed: stride = width * bytes per pixel).
    pub fn frame_bytes(&self) -> usize {
        let bpp = shared_types::PixelFormat::parse(&self.pixel_format)
            .map(|f| f.bytes_per_pixel())
            .unwrap_or(3);
        self.width as usize * self.height as usize * bpp
    }
}

/// A process section: the settings every process has, plus its own `params` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Process<P> {
    /// Whether `cinepilot up` starts it.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// [Hz] the loop rate of interval-driven processes (camera, planner); event-driven ones
    /// leave it out.
    pub rate_hz: Option<f64>,
    /// [ms] compute time of one cycle above which the cycle counts as a deadline miss.
    pub cycle_deadline_ms: Option<f64>,
    /// Real-time settings.
    #[serde(default)]
    pub rt: Rt,
    /// Per-input settings, keyed by topic name (`frames`, `actor_forecast`, ...).
    #[serde(default)]
    pub inputs: BTreeMap<String, Input>,
    /// The process's own settings.
    #[serde(default)]
    pub params: P,
}

fn yes() -> bool {
    true
}

impl<P: Default> Process<P> {
    /// A section that was left out of the file: the process does not run.
    pub fn disabled() -> Self {
        Self {
            enabled: false,
            rate_hz: None,
            cycle_deadline_ms: None,
            rt: Rt::default(),
            inputs: BTreeMap::new(),
            params: P::default(),
        }
    }
}

impl<P> Process<P> {
    /// The settings every process has, without its own params.
    pub fn common(&self) -> Common<'_> {
        Common {
            enabled: self.enabled,
            rate_hz: self.rate_hz,
            cycle_deadline_ms: self.cycle_deadline_ms,
            rt: &self.rt,
            inputs: &self.inputs,
        }
    }
}

/// A borrowed view of a process section's common settings.
#[derive(Debug, Clone, Copy)]
pub struct Common<'a> {
    pub enabled: bool,
    pub rate_hz: Option<f64>,
    pub cycle_deadline_ms: Option<f64>,
    pub rt: &'a Rt,
    pub inputs: &'a BTreeMap<String, Input>,
}

/// Real-time settings of one process.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rt {
    /// SCHED_FIFO priority 1..=99; 0 keeps the normal scheduler.
    pub priority: u8,
    /// CPUs to pin the process to; empty lets the kernel choose.
    pub cpus: Vec<usize>,
    /// Lock all memory (mlockall) once set-up has allocated everything.
    pub lock_memory: bool,
}

/// One input of a process.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Input {
    /// [ms] no message for this long is a deadline miss, reported to the process.
    pub deadline_ms: f64,
    /// Receive queue length; 1 means latest value only (older messages are overwritten).
    #[serde(default = "one")]
    pub queue: usize,
}

fn one() -> usize {
    1
}

/// OpenCV's sample pedestrian footage, from Debian's `opencv-doc`.
pub const VTEST_AVI: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

/// The latency probe: a consumer that subscribes to topics and records what arrives.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProbeParams {
    /// Append one JSON line per received message (topic, seq, times, a checksum) to this file.
    pub record: Option<PathBuf>,
}

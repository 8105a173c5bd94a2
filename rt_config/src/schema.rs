//! The configuration's types. Every struct denies unknown keys, so a typo is an error, not a
//! silently ignored setting.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Declares the process sections once: the [`SystemConfig`] fields, [`PROCESS_NAMES`] and
/// [`SystemConfig::processes`] all come from this one list (a process is added here, nowhere
/// else in this crate).
macro_rules! system_config {
    ($($(#[$doc:meta])* $name:ident: $params:ty,)*) => {
        /// The whole system.
        #[derive(Debug, Clone, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct SystemConfig {
            pub system: System,
            #[serde(default)]
            pub launcher: Launcher,
            #[serde(default)]
            pub frames: Frames,
            /// Topics published from outside the process set (a test driver, a ground-station
            /// bridge), so that the graph check accepts inputs that read them.
            #[serde(default)]
            pub external: External,
            $(
                $(#[$doc])*
                #[serde(default = "Process::disabled")]
                pub $name: Process<$params>,
            )*
            /// The file this configuration was read from, for error messages.
            #[serde(skip)]
            pub source: PathBuf,
            /// The file and line each key was set in (its layer), for error messages.
            #[serde(skip)]
            pub origins: crate::layer::Origins,
        }

        /// Every process section's name, in the order of the configuration's schema (the
        /// binary of process `x` is `cinepilot-x`).
        pub const PROCESS_NAMES: &[&str] = &[$(stringify!($name)),*];

        impl SystemConfig {
            /// Every process section, by name, for the launcher, the graph and the units.
            pub fn processes(&self) -> Vec<(&'static str, Common<'_>)> {
                vec![$((stringify!($name), self.$name.common())),*]
            }

            /// The `params` of the process named `name` as a TOML table, for the process's
            /// own type to parse ([`SystemConfig::checked_params`]).
            pub fn params_table(&self, name: &str) -> Option<toml::Table> {
                match name {
                    $(stringify!($name) => toml::Table::try_from(&self.$name.params).ok(),)*
                    _ => None,
                }
            }
        }
    };
}

system_config! {
    /// The camera's params are typed by `camera::CameraParams` (the source: file, V4L2,
    /// GStreamer or the simulator's view).
    camera: toml::Table,
    /// The depth camera's params are typed by `depth_camera::DepthCameraParams` (a V4L2 depth
    /// node, a GStreamer pipeline or a PNG sequence, with the sensor's intrinsics and mount).
    depth_camera: toml::Table,
    /// The latency probe: subscribes to its inputs and records what arrives.
    probe: ProbeParams,
    /// The detector's params are typed by `detector` (model, thresholds, classes).
    detector: toml::Table,
    /// The tracker + gimbal PD's params are typed by `tracker`.
    tracker: toml::Table,
    /// The forecaster's params are its library's `ForecasterConfig`, typed by the process (see
    /// [`SystemConfig::params`]): this crate does not depend on the algorithm crates.
    forecaster: toml::Table,
    /// The vision localiser's params are `localiser::LocaliserParams`: the actor's
    /// ground point from the tracker's box, for the forecaster.
    localiser: toml::Table,
    /// The online mapper's params are `mapper::params::MapperParams`: the range sensor's sweeps
    /// integrated into the distance fields the planner flies in (`cinepilot sim --unknown-map`).
    mapper: toml::Table,
    /// The director publishes the shot to film (`director::DirectorParams`).
    director: toml::Table,
    /// The planner's params are `planner::params::PlannerParams`.
    planner: toml::Table,
    /// The autopilot link's params are `autopilot::AutopilotParams`.
    autopilot: toml::Table,
    /// The simulator's params are `sim::params::SimParams`.
    sim: toml::Table,
}

impl SystemConfig {
    /// The params table of `section` as the process's own type `P`, with errors that name the
    /// file and the key (`forecaster.params.filter.gate_chi2`).
    pub fn params<P: serde::de::DeserializeOwned>(
        &self,
        section: &str,
        table: &toml::Table,
    ) -> Result<P, crate::ConfigError> {
        crate::load::typed_params(self, section, table)
    }

    /// The common settings of the process named `name`.
    pub fn common(&self, name: &str) -> Option<Common<'_>> {
        self.processes()
            .into_iter()
            .find(|(n, _)| *n == name)
            .map(|(_, c)| c)
    }

    /// The directory relative paths in this configuration are resolved from: the config file's.
    pub fn dir(&self) -> &std::path::Path {
        self.source.parent().unwrap_or(std::path::Path::new("."))
    }

    /// How long a process's loop may stop before it counts as hung (`system.watchdog_ms`).
    pub fn watchdog(&self) -> std::time::Duration {
        let ms = self
            .system
            .watchdog_ms
            .unwrap_or((3.0 * self.system.stats_period_ms).max(3000.0));
        std::time::Duration::from_secs_f64(ms / 1000.0)
    }

    /// The dataflow this configuration declares: who publishes and who reads each topic.
    pub fn graph(&self) -> crate::graph::Graph<'_> {
        crate::graph::Graph::of(self)
    }
}

/// `[external]`: topics that programs outside the process set publish.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct External {
    /// Topic names (`vehicle_state`, ...).
    pub outputs: Vec<String>,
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
    /// [ms] a process whose loop has not cycled for this long is hung: `cinepilot up` and
    /// systemd (`WatchdogSec`) kill and restart it. The loop pings once per stats period, so
    /// this must be at least twice `stats_period_ms`. Default: three stats periods, at least 3 s.
    #[serde(default)]
    pub watchdog_ms: Option<f64>,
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
    /// The topics this process publishes (besides its `stats`, which every process publishes).
    #[serde(default)]
    pub outputs: Vec<String>,
    /// The topics this process reads, with their queue and deadline, keyed by topic name
    /// (`frames`, `actor_forecast`, ...).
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
            outputs: Vec::new(),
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
            outputs: &self.outputs,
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
    pub outputs: &'a [String],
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
    /// Nice level -20..=19 on the normal scheduler (with `priority` 0): above 0 the process
    /// yields the CPU to the others, below 0 it takes precedence (needs CAP_SYS_NICE or
    /// RLIMIT_NICE). Raising it needs no privilege, so a development machine can give a
    /// frame-paced stage precedence over a CPU-bound one. Threads started later inherit it.
    pub nice: i8,
    /// Lock all memory (mlockall) once set-up has allocated everything.
    pub lock_memory: bool,
    /// [us] hold the CPUs' wake-up latency at most this (Linux PM QoS, `/dev/cpu_dma_latency`)
    /// while the process runs: 0 keeps idle cores out of deep sleep states, whose exits
    /// otherwise add to the latency of a loop that idles between frames (on a VM with
    /// `haltpoll` a quiet machine was slower than a loaded one). Costs idle power.
    pub cpu_dma_latency_us: Option<u32>,
}

/// One input of a process.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Input {
    /// [ms] no message for this long is a deadline miss, reported to the process; absent: the
    /// input has no deadline (the last value holds, as for a shot).
    #[serde(default)]
    pub deadline_ms: Option<f64>,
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
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProbeParams {
    /// Append one JSON line per received message (topic, seq, times, a checksum) to this file.
    pub record: Option<PathBuf>,
}

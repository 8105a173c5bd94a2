//! What every process does before its loop: parse its arguments, load and validate the system
//! configuration (exit code 2 on error), start logging, join the bus, and apply its real-time
//! settings once its memory is allocated.
//!
//! The exit codes are a contract with whatever restarts the process (`cinepilot up`, systemd):
//! 0 a requested stop; [`EXIT_CONFIG`] (2) a start-up failure that a restart cannot fix (the
//! configuration, a missing file, device or model, an address that cannot be bound), never
//! restarted; [`EXIT_RT_REFUSED`] (3) a required real-time setting refused, never restarted
//! either; [`EXIT_RUNTIME`] (1) a failure that may pass (the shared-memory bus could not be
//! opened, the loop failed), restarted with backoff, as are crashes and hangs.

use crate::bus::Bus;
use crate::run::Loop;
use clap::Parser;
use rt_config::{Common, SystemConfig, EXIT_CONFIG};
use std::path::PathBuf;
use std::time::Duration;

/// Exit code when `system.rt_required` is set and the OS refused a real-time setting.
pub const EXIT_RT_REFUSED: i32 = 3;
/// Exit code for a failure that a restart may cure: the bus could not be opened, the loop
/// failed while running.
pub const EXIT_RUNTIME: i32 = 1;
/// The exit codes that mean "fix something first": the launcher and systemd never restart them.
pub const EXIT_NO_RESTART: [i32; 2] = [EXIT_CONFIG, EXIT_RT_REFUSED];

/// The command line every CinePilot process accepts.
#[derive(Debug, Parser)]
pub struct ProcessArgs {
    /// System configuration file (TOML). Without it, the embedded profile is used.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Embedded profile to use when no --config is given: `sim` or `drone`.
    #[arg(long, default_value = "sim")]
    pub profile: String,
    /// Override the iceoryx2 domain of the configuration.
    #[arg(long)]
    pub domain: Option<String>,
}

/// A process's configuration, bus connection and identity.
pub struct ProcessContext {
    pub name: &'static str,
    pub config: SystemConfig,
    pub bus: Bus,
}

impl ProcessContext {
    /// Parses the command line and starts the process `name`; on a configuration or bus error
    /// prints it and exits (code 2 for configuration).
    pub fn init(name: &'static str) -> Self {
        let args = ProcessArgs::parse();
        let mut config = load_config(&args).unwrap_or_else(|e| {
            eprintln!("cinepilot-{name}: {e}");
            std::process::exit(EXIT_CONFIG);
        });
        if let Some(domain) = args.domain {
            config.system.domain = domain;
        }
        init_logging(&config.system.log);
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
        let bus = Bus::open(&config.system.domain, name).unwrap_or_else(|e| {
            tracing::error!("{e}");
            eprintln!("cinepilot-{name}: {e}");
            std::process::exit(EXIT_RUNTIME);
        });
        tracing::info!(domain = %config.system.domain, pid = std::process::id(), "{name} started");
        Self { name, config, bus }
    }

    /// This process's common settings.
    pub fn common(&self) -> Common<'_> {
        self.config
            .common(self.name)
            .expect("every process has a section in the schema")
    }

    /// The loop's interval from `rate_hz`, if the process has one.
    pub fn interval(&self) -> Option<Duration> {
        self.common()
            .rate_hz
            .map(|hz| Duration::from_secs_f64(1.0 / hz))
    }

    /// Applies the real-time settings; call after creating ports and buffers. Refused (the
    /// caller exits with [`EXIT_RT_REFUSED`]) when a setting is refused and
    /// `system.rt_required` is set.
    pub fn apply_rt(&self) -> Result<(), String> {
        let outcome = rt_config::apply_rt(self.common().rt, self.config.system.rt_required)
            .map_err(|e| e.to_string())?;
        if !outcome.applied.is_empty() {
            tracing::info!(applied = ?outcome.applied, "real-time settings in effect")
        }
        Ok(())
    }

    /// The event loop of this process, with its cycle deadline and stats settings.
    pub fn new_loop(&self) -> Result<Loop<'_>, crate::BusError> {
        let common = self.common();
        Loop::new(
            &self.bus,
            self.name,
            common
                .cycle_deadline_ms
                .map(|ms| Duration::from_secs_f64(ms / 1000.0)),
            Duration::from_secs_f64(self.config.system.stats_period_ms / 1000.0),
            Some(self.config.system.stats_dir.clone()),
        )
    }
}

/// The configuration named by the arguments: the file, or else the embedded profile.
pub fn load_config(args: &ProcessArgs) -> Result<SystemConfig, rt_config::ConfigError> {
    match &args.config {
        Some(path) => rt_config::load(path),
        None => {
            let origin = PathBuf::from(format!("<embedded profile '{}'>", args.profile));
            let text = rt_config::profile(&args.profile).ok_or_else(|| rt_config::ConfigError {
                file: origin.clone(),
                key: None,
                line: None,
                message: "no such profile; known: sim, drone".into(),
            })?;
            rt_config::load_str(text, &origin)
        }
    }
}

/// Logs to stderr with the configured filter; `RUST_LOG` overrides it.
pub fn init_logging(filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(filter));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

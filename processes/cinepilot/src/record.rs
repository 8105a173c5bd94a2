//! `cinepilot record`: every topic of a running system (`cinepilot up`, a drone) or a
//! `--topics` subset written to an MCAP file that Foxglove opens and `cinepilot replay` reads;
//! stops on Ctrl-C / SIGTERM or after `--duration` and closes the file, then prints what each
//! channel got and what was dropped.

use harness::process::ProcessArgs;
use iceoryx2::prelude::SignalHandlingMode;
use recorder::{Relay, ViewOptions};
use rt_config::SystemConfig;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// What is relayed, shared by `record` and `view`.
#[derive(Debug, clap::Args)]
pub struct RelayArgs {
    /// Topics, comma-separated (default: every topic but the bulky `point_scan` and `map_update`).
    #[arg(long, value_name = "A,B")]
    pub topics: Option<String>,
    /// Camera frames written as JPEG per second (0: none).
    #[arg(long, default_value_t = 10.0)]
    pub jpeg_hz: f64,
}

impl RelayArgs {
    pub fn topics(&self) -> Result<Vec<&'static str>, String> {
        recorder::parse_topics(self.topics.as_deref())
    }
    pub fn views(&self) -> Result<ViewOptions, String> {
        if !(self.jpeg_hz.is_finite() && (0.0..=120.0).contains(&self.jpeg_hz)) {
            return Err(format!(
                "--jpeg-hz {}: must be within 0..=120",
                self.jpeg_hz
            ));
        }
        Ok(ViewOptions {
            jpeg_hz: self.jpeg_hz,
            ..ViewOptions::default()
        })
    }
}

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub args: ProcessArgs,
    #[command(flatten)]
    pub relay: RelayArgs,
    /// The MCAP file to write (replaced if it exists).
    #[arg(long, value_name = "F.mcap")]
    pub out: PathBuf,
    /// Stop by itself after this many seconds (default: at Ctrl-C / SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// `Some(duration)` of `--duration`, refused unless a positive number of seconds.
pub fn duration_arg(d: Option<f64>) -> Result<Option<Duration>, String> {
    d.map(|s| {
        (s.is_finite() && s > 0.0 && s < 1e7)
            .then(|| Duration::from_secs_f64(s))
            .ok_or_else(|| format!("--duration {s}: must be a positive number of seconds"))
    })
    .transpose()
}

pub fn run(cfg: &SystemConfig, a: &RecordArgs) -> Result<ExitCode, String> {
    let duration = duration_arg(a.duration)?;
    let topics = a.relay.topics()?;
    let domain = &cfg.system.domain;
    let mut relay = Relay::open(domain, "record", &topics, a.relay.views()?)?;
    relay.record_to(&a.out)?;
    println!(
        "cinepilot record: {} topics of domain '{domain}' -> {} (Ctrl-C to stop)",
        topics.len(),
        a.out.display()
    );
    let started = Instant::now();
    let mut next_line_s = 5;
    relay.run(
        SignalHandlingMode::HandleTerminationRequests,
        &AtomicBool::new(false),
        duration,
        &mut |n| {
            let s = started.elapsed().as_secs();
            if s >= next_line_s {
                next_line_s = s + 5;
                println!("  {s} s: {n} messages");
            }
        },
    )?;
    println!("{}", relay.finish()?);
    Ok(ExitCode::SUCCESS)
}

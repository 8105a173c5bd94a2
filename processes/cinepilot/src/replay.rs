//! `cinepilot replay F.mcap`: the recorded raw channels published again on a domain with their
//! recorded timing, so a planner, forecaster or tracker can be run on recorded inputs
//! (`--topics actor_forecast,vehicle_state,shot` and a fresh planner). Messages that do not
//! decode or validate are skipped and counted, never published.

use harness::process::ProcessArgs;
use rt_config::SystemConfig;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The recording (written by `cinepilot record` or `cinepilot sim`).
    pub file: PathBuf,
    #[command(flatten)]
    pub args: ProcessArgs,
    /// Playback speed (2.0: twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Topics to publish, comma-separated (default: every recorded topic).
    #[arg(long, value_name = "A,B")]
    pub topics: Option<String>,
}

pub fn run(cfg: &SystemConfig, a: &ReplayArgs) -> Result<ExitCode, String> {
    let topics = recorder::parse_topics(a.topics.as_deref())?;
    let domain = &cfg.system.domain;
    println!(
        "cinepilot replay: {} onto domain '{domain}' at {}x",
        a.file.display(),
        a.speed
    );
    let done = recorder::replay::replay(domain, &a.file, &topics, a.speed)?;
    println!("{done}");
    Ok(if done.published.is_empty() {
        eprintln!(
            "cinepilot replay: nothing published (no raw channel of the chosen topics decoded)"
        );
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

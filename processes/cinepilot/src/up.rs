//! `cinepilot up`: the process set under the [`supervisor::Launcher`] until SIGTERM/SIGINT
//! or `--duration`, then the restarts, hangs and latency table.

use harness::process::ProcessArgs;
use rt_config::SystemConfig;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use supervisor::{stop_flag, Launcher};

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
    let per = |list: &[(&str, u32)]| {
        list.iter()
            .map(|(name, n)| format!("{name} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!("restarts: {}", per(&outcome.restarts));
    println!("hangs (killed by the watchdog): {}", per(&outcome.hangs));
    println!("{}", crate::top::table(&outcome.latest));
    Ok(ExitCode::SUCCESS)
}

//! `cinepilot eval table1`: the paper's Table 1 on randomized worlds, with the planner that
//! flies; a progress bar while it runs, the table at the end, all results and figures in `--out`.

use eval::{report, run_table1, Mode, Progress, Table1Options};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, clap::Args)]
pub struct Table1Args {
    /// Random configurations per obstacle level (1, 20 and 40 spheres).
    #[arg(long, default_value_t = 100)]
    pub configs: usize,
    /// Seed of the world generator (the same seed gives the same worlds and table).
    #[arg(long, default_value_t = 2018)]
    pub seed: u64,
    /// Output directory for the table (Markdown), the runs (CSV, JSON) and the figures (PNG).
    #[arg(long, default_value = "eval-out")]
    pub out: PathBuf,
    /// `single`: one plan per world, as in the paper; `receding`: 5 Hz replanning along a 20 s
    /// path with a noisy Kalman forecast.
    #[arg(long, default_value = "single")]
    pub mode: String,
}

pub fn table1(args: Table1Args) -> Result<ExitCode, String> {
    let options = Table1Options {
        configs: args.configs,
        seed: args.seed,
        mode: args
            .mode
            .parse::<Mode>()
            .map_err(|e| format!("--mode: {e}"))?,
        ..Table1Options::default()
    };
    let bar = ProgressBar::new((options.configs * options.levels.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} worlds, {elapsed} elapsed, eta {eta}")
            .expect("valid template"),
    );
    let outcome = run_table1(&options, &|p: Progress| bar.set_position(p.done as u64));
    bar.finish_and_clear();
    let outcome = outcome.map_err(|e| e.to_string())?;
    let files = report::write_outputs(&outcome, &args.out).map_err(|e| e.to_string())?;
    println!("{}", report::markdown(&outcome));
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

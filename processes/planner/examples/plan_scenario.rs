//! Plans a scenario file and prints the report as JSON:
//! `cargo run --release -p cinepilot-planner --example plan_scenario -- examples/orbit.json`.

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let Some(path) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: plan_scenario SCENARIO.json");
        return ExitCode::FAILURE;
    };
    match planner::plan_scenario(&path) {
        Ok(report) => {
            println!(
                "{}",
                serde_json::to_string_pretty(&report).expect("report serialises")
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

//! The command line of `cinepilot sim`, and the fault-injection specs it takes.

use std::path::PathBuf;

use serde::Serialize;

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scenario file (TOML; examples in processes/sim/examples/). Default: the built-in walker
    /// filmed from the side among trees and a building.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Flight length in seconds (default: the scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Where the report, the plots, the configuration and the latency histograms go.
    #[arg(long, default_value = "sim-out")]
    pub out: PathBuf,
    /// The system configuration the scenario is injected into (default: the embedded sim
    /// profile).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not write the annotated camera video (`camera.avi`).
    #[arg(long)]
    pub no_video: bool,
    /// Fly with unsigned MAVLink links. By default both links (the flight controller's and
    /// the actor's GPS module's) are signed and unsigned traffic is refused, with keys made
    /// for the flight in `<out>/keys/`.
    #[arg(long)]
    pub no_signing: bool,
    /// Fault injection, repeatable: `NAME@T` kills process NAME with SIGKILL T seconds into the
    /// flight; `NAME@T+D` also keeps it down D seconds before the launcher restarts it.
    #[arg(long, value_parser = parse_kill)]
    pub kill: Vec<Kill>,
}

/// One fault to inject.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Kill {
    pub process: String,
    pub at_s: f64,
    pub down_s: f64,
}

fn parse_kill(s: &str) -> Result<Kill, String> {
    let (process, rest) = s
        .split_once('@')
        .ok_or_else(|| format!("'{s}': expected NAME@SECONDS[+DOWN_SECONDS]"))?;
    let (at, down) = rest.split_once('+').unwrap_or((rest, "0"));
    let num = |v: &str, what: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| format!("'{s}': {what} '{v}' is not a number of seconds >= 0"))
    };
    Ok(Kill {
        process: process.to_string(),
        at_s: num(at, "time")?,
        down_s: num(down, "down time")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kill_specs_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_kill("planner@20+3").unwrap(),
            Kill {
                process: "planner".into(),
                at_s: 20.0,
                down_s: 3.0
            }
        );
        assert_eq!(parse_kill("camera@5").unwrap().down_s, 0.0);
        assert!(parse_kill("planner").unwrap_err().contains("NAME@SECONDS"));
        assert!(parse_kill("planner@soon").unwrap_err().contains("soon"));
    }
}

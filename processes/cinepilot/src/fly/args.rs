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
    /// Film without GPS (variant `vision-only`): the actor wears no GPS module, and the
    /// forecaster follows it by the camera alone (the localiser's sightings: the tracker's box,
    /// the gimbal's attitude and the drone's pose).
    #[arg(long)]
    pub no_actor_gps: bool,
    /// Fuse the localiser's sightings with the actor's GPS in the forecaster (variant `fused`).
    #[arg(long)]
    pub fuse_vision: bool,
    /// Fly a world the planner is not given (variant `online-map`): the drone's LiDAR sweeps
    /// it, the mapper learns it in flight and the planner flies only what the mapper has seen
    /// (unknown space is solid). The learnt map is written to `<out>/map/` and scored against
    /// the world in the report.
    #[arg(long)]
    pub unknown_map: bool,
    /// Lay a variant over the configuration, repeatable, in order: a name from
    /// `rt_config/profiles/variants/` (`online-map`, `vision-only`, `fused`, `loadtest`, ...) or
    /// a variant file (`F.toml`). The flags above are shorthands for their variants.
    #[arg(long = "variant", value_name = "NAME")]
    pub variant: Vec<String>,
    /// Fly with unsigned MAVLink links. By default both links (the flight controller's and
    /// the actor's GPS module's) are signed and unsigned traffic is refused, with keys made
    /// for the flight in `<out>/keys/`.
    #[arg(long)]
    pub no_signing: bool,
    /// Fault injection, repeatable: `NAME@T` kills process NAME with SIGKILL T seconds into the
    /// flight; `NAME@T+D` also keeps it down D seconds before the launcher restarts it.
    #[arg(long, value_parser = parse_kill)]
    pub kill: Vec<Fault>,
    /// Fault injection, repeatable: `NAME@T+H` stops process NAME with SIGSTOP T seconds into
    /// the flight and resumes it (SIGCONT) H seconds later; a hold longer than the watchdog
    /// (`system.watchdog_ms`) gets it killed and restarted as hung.
    #[arg(long, value_parser = parse_stop)]
    pub stop: Vec<Fault>,
    #[command(flatten)]
    pub live: LiveArgs,
}

/// The flight's recording and its live view.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LiveArgs {
    /// Do not write the flight's recording, `flight.mcap` (every topic as a channel, the camera
    /// as JPEG at 10 Hz; Foxglove opens it, `cinepilot replay` publishes it again).
    #[arg(long)]
    pub no_record: bool,
    /// Serve the flight live to Foxglove (WebSocket on 127.0.0.1:`--view-port`) while it flies.
    #[arg(long)]
    pub view: bool,
    /// The port of `--view` (0: any free one, printed).
    #[arg(long, default_value_t = 8765)]
    pub view_port: u16,
}

impl SimArgs {
    /// The variants this flight lays over its base configuration, shorthands first.
    pub fn variants(&self) -> Vec<String> {
        crate::flight_scenario::variants(
            self.no_actor_gps,
            self.fuse_vision,
            self.unknown_map,
            &self.variant,
        )
    }

    /// Every fault to inject, in the order given.
    pub fn faults(&self) -> Vec<Fault> {
        self.kill.iter().chain(&self.stop).cloned().collect()
    }
}

/// What a fault does to its process.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "signal", rename_all = "SCREAMING_SNAKE_CASE")]
pub enum FaultAction {
    /// SIGKILL, then the process stays down at least `down_s`.
    Sigkill { down_s: f64 },
    /// SIGSTOP, SIGCONT `held_s` later.
    Sigstop { held_s: f64 },
}

/// One fault to inject.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fault {
    pub process: String,
    pub at_s: f64,
    pub action: FaultAction,
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.action {
            FaultAction::Sigkill { down_s } => write!(
                f,
                "SIGKILL {} at {:.1} s (down {:.1} s)",
                self.process, self.at_s, down_s
            ),
            FaultAction::Sigstop { held_s } => write!(
                f,
                "SIGSTOP {} at {:.1} s for {:.1} s",
                self.process, self.at_s, held_s
            ),
        }
    }
}

fn parse_spec(s: &str, what: &str) -> Result<(String, f64, f64), String> {
    let (process, rest) = s
        .split_once('@')
        .ok_or_else(|| format!("'{s}': expected NAME@SECONDS[+{what}]"))?;
    let (at, extra) = rest.split_once('+').unwrap_or((rest, "0"));
    let num = |v: &str, what: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0 && *x < 1e6)
            .ok_or_else(|| format!("'{s}': {what} '{v}' is not a number of seconds >= 0"))
    };
    Ok((process.to_string(), num(at, "time")?, num(extra, what)?))
}

fn parse_kill(s: &str) -> Result<Fault, String> {
    let (process, at_s, down_s) = parse_spec(s, "DOWN_SECONDS")?;
    Ok(Fault {
        process,
        at_s,
        action: FaultAction::Sigkill { down_s },
    })
}

fn parse_stop(s: &str) -> Result<Fault, String> {
    let (process, at_s, held_s) = parse_spec(s, "HELD_SECONDS")?;
    if held_s <= 0.0 {
        return Err(format!("'{s}': a stop needs +HELD_SECONDS > 0"));
    }
    Ok(Fault {
        process,
        at_s,
        action: FaultAction::Sigstop { held_s },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_kill("planner@20+3").unwrap(),
            Fault {
                process: "planner".into(),
                at_s: 20.0,
                action: FaultAction::Sigkill { down_s: 3.0 }
            }
        );
        assert_eq!(
            parse_kill("camera@5").unwrap().action,
            FaultAction::Sigkill { down_s: 0.0 }
        );
        assert_eq!(
            parse_stop("tracker@5+0.2").unwrap().action,
            FaultAction::Sigstop { held_s: 0.2 }
        );
        assert!(parse_kill("planner").unwrap_err().contains("NAME@SECONDS"));
        assert!(parse_kill("planner@soon").unwrap_err().contains("soon"));
        assert!(parse_stop("planner@4")
            .unwrap_err()
            .contains("HELD_SECONDS"));
        assert!(parse_kill("planner@inf").is_err());
    }
}

//! `cinepilot`: the user's entry point to the process set.

mod bench_ipc;
mod chaos;
mod echo;
mod flight_layers;
mod flight_scenario;
mod flight_video;
mod fly;
mod graph;
mod keys;
mod loadtest;
mod params;
mod record;
mod replay;
mod shot;
mod table1;
mod top;
mod up;
mod view;

use clap::{Parser, Subcommand};
use harness::process::{load_config, ProcessArgs};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "cinepilot",
    version,
    about = "CinePilot, the autonomous drone cinematographer"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Start every enabled process of the configuration, restart any that dies, stop all on
    /// SIGTERM/SIGINT; print one status line per change and a latency report at the end.
    Up {
        #[command(flatten)]
        args: ProcessArgs,
        /// Stop by itself after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Fly a filming scenario in simulation: the simulator and every flight process, each its
    /// own OS process in a domain of its own; progress while it flies; a flight report (scores
    /// from ground truth, every stage's latency and deadline misses) printed and written as
    /// JSON with PNG views.
    Sim(fly::SimArgs),
    /// Fly a scenario while a random process is SIGKILLed (or SIGSTOPped) every few seconds,
    /// then judge the flight: no collision, no expired trajectory flown, every process back
    /// within 1 s, OFFBOARD within 2 s of the autopilot's return, plans within 1 s of the
    /// planner's, no shared-memory growth. Exit 0 only when every rule holds.
    Chaos(chaos::ChaosArgs),
    /// Fly the flight loop and the vision loop on real footage twice, quiet and with a CPU and
    /// memory hog on N cores; both side by side with a PASS/FAIL per stage (exit 1 on a FAIL).
    Loadtest(loadtest::LoadtestArgs),
    /// Prints the process graph the configuration declares (processes, topics, rates,
    /// deadlines, who publishes what); `--check` only checks it, `--dot F` writes Graphviz.
    Graph(graph::GraphArgs),
    /// A live table of every stage's latency summary.
    Top {
        #[command(flatten)]
        args: ProcessArgs,
        /// Print this many tables, then exit (default: until Ctrl-C).
        #[arg(long)]
        count: Option<u64>,
    },
    /// Print the messages of one topic as they arrive.
    Echo {
        /// Topic short name (frames, vehicle_state, trajectory, stats, ...).
        topic: String,
        #[command(flatten)]
        args: ProcessArgs,
        /// Exit after this many messages.
        #[arg(long)]
        count: Option<u64>,
        /// Exit after this many seconds without a message (exit code 1 when nothing arrived).
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
        /// One JSON object a line (only the valid slots), as MCAP recordings hold them.
        #[arg(long)]
        json: bool,
    },
    /// Direct a running flight: ask the director for another shot (published on
    /// `shot_request`, checked by the director, blended into by the planner, framed by the
    /// tracker). Exit 0 once the director has put it on `shot`; 1 when none did within
    /// --timeout; 2 when the request is refused here (the message names the option).
    Shot(shot::ShotArgs),
    /// Record every topic of a running system (or `--topics`) into an MCAP file for Foxglove
    /// and `cinepilot replay`; Ctrl-C closes the file.
    Record(record::RecordArgs),
    /// Publish a recording's messages again with their recorded timing (`--speed`, `--topics`).
    Replay(replay::ReplayArgs),
    /// Serve a domain live to Foxglove (WebSocket) and take shot requests from its publish panel.
    View(view::ViewArgs),
    /// Plan one trajectory offline from a scenario file (JSON; see processes/planner/README.md)
    /// and write the timed trajectory, ideal shot path, costs, iterations and plan time.
    ///
    /// Exit codes: 0 the plan is valid (collision-free, within the vehicle's limits);
    /// 1 what was written must not be flown as a plan (a braking stop because no valid plan was
    /// found, or a plan that collides or breaks the limits; the report and stderr say why); 2 the
    /// scenario was refused (the message names the file and the field to fix).
    Plan {
        /// The scenario: map, actor path, shot, drone state and planner settings (JSON).
        #[arg(long, value_name = "FILE")]
        scenario: std::path::PathBuf,
        /// Where to write the plan report (JSON): trajectory, ideal path, actor path, costs,
        /// map build, limits, clearance and visibility.
        #[arg(long, value_name = "FILE")]
        out: std::path::PathBuf,
    },
    /// Evaluations of the planner.
    Eval {
        #[command(subcommand)]
        which: Eval,
    },
    /// Write one systemd service per enabled process (and `cinepilot.target`) for the drone.
    Systemd {
        /// The system configuration the services will read (required: units name its path).
        #[arg(long)]
        config: std::path::PathBuf,
        /// Where to write the units: a folder to review them in first (install with
        /// `--out /etc/systemd/system`, as root).
        #[arg(long, default_value = "cinepilot-units")]
        out: std::path::PathBuf,
        /// Where the CinePilot binaries are installed (default: beside this executable).
        #[arg(long)]
        bin_dir: Option<std::path::PathBuf>,
        /// The one user every process runs as.
        #[arg(long, default_value = "cinepilot")]
        user: String,
    },
    /// MAVLink 2 signing keys: make one, or give one to a flight controller.
    Keys {
        #[command(subcommand)]
        which: keys::Keys,
    },
    /// Remove the shared memory that dead processes left behind: the stale resources of dead
    /// nodes in every domain, and whole domains whose nodes are all dead; says what it removed.
    Clean {
        /// Only this domain.
        #[arg(long)]
        domain: Option<String>,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: Bench,
    },
}

#[derive(Debug, Subcommand)]
enum Eval {
    /// Reproduce the paper's Table 1: visibility, distance to the shot, collisions, clearance and
    /// plan time with and without the occlusion cost, for 1, 20 and 40 random spheres.
    Table1(table1::Table1Args),
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Publish-to-usable latency through the harness's ports against a Unix-socket copy, for 64 B,
    /// 640x480x3 and 1920x1080x3 payloads, at the max rate and 30 Hz; PASS/FAIL per target, exit
    /// 1 on a FAIL.
    Ipc(bench_ipc::Args),
    /// The receiving side of `bench ipc` (started by it).
    #[command(hide = true)]
    IpcPeer(bench_ipc::PeerArgs),
}

fn plan(scenario: &std::path::Path, out: &std::path::Path) -> Result<ExitCode, String> {
    let report = match planner::plan_scenario(scenario) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("cinepilot plan: {e}");
            return Ok(ExitCode::from(rt_config::EXIT_CONFIG as u8));
        }
    };
    let json = serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?;
    std::fs::write(out, json).map_err(|e| format!("{}: {e}", out.display()))?;
    let c = &report.costs_after;
    println!(
        "planned {} points in {:.2} ms, {} iterations ({:?}); costs smooth {:.3} obstacle {:.3} occlusion {:.3} shot {:.3}",
        report.trajectory.len(),
        report.plan_time_s * 1e3,
        report.iterations,
        report.stop,
        c.smooth,
        c.obstacle,
        c.occlusion,
        c.shot
    );
    println!(
        "actor visible {:.1} %, max speed {:.2} m/s; wrote {}",
        report.actor_visibility * 100.0,
        report.limits.max_speed_m_s,
        out.display()
    );
    let mut faults = Vec::new();
    if let Some(b) = &report.braking {
        faults.push(format!(
            "no plan was both collision-free and within the limits ({:?}: clearance {:.2} m, speed {:.2} m/s, acceleration {:.2} m/s²); the trajectory written is a braking stop",
            b.reason, b.min_clearance_m, b.limits.max_speed_m_s, b.limits.max_acceleration_m_s2
        ));
    }
    if !report.collision_free {
        faults.push(format!(
            "it comes within {:.2} m of the map (closer than the drone's radius)",
            report.map_clearance_m
        ));
    }
    if !report.limits.within_limits {
        faults.push(format!(
            "it exceeds the vehicle's limits (speed {:.2} m/s, acceleration {:.2} m/s²)",
            report.limits.max_speed_m_s, report.limits.max_acceleration_m_s2
        ));
    }
    if faults.is_empty() {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "cinepilot plan: the plan must not be flown: {}",
        faults.join("; ")
    );
    Ok(ExitCode::FAILURE)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let config = |args: &ProcessArgs| {
        let mut cfg = load_config(args).unwrap_or_else(|e| {
            eprintln!("cinepilot: {e}");
            std::process::exit(rt_config::EXIT_CONFIG);
        });
        if let Some(d) = &args.domain {
            cfg.system.domain = d.clone();
        }
        if let Err(e) = params::check(&cfg) {
            eprintln!("cinepilot: {e}");
            std::process::exit(rt_config::EXIT_CONFIG);
        }
        harness::process::init_logging(&cfg.system.log);
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
        cfg
    };
    let result = match cli.command {
        Command::Up { args, duration } => {
            let cfg = config(&args);
            up::run(&args, cfg, duration)
        }
        Command::Sim(a) => fly::run(a),
        Command::Chaos(a) => chaos::run(a),
        Command::Loadtest(a) => loadtest::run(a),
        Command::Graph(a) => graph::run(a),
        Command::Top { args, count } => top::run(&config(&args), count),
        Command::Echo {
            topic,
            args,
            count,
            timeout,
            json,
        } => echo::run(
            &config(&args),
            &topic,
            &echo::EchoOptions {
                count,
                timeout_s: timeout,
                json,
            },
        ),
        Command::Shot(a) => {
            let cfg = config(&a.args);
            match shot::request(&a, &cfg) {
                Err(e) => {
                    eprintln!("cinepilot shot: {e}");
                    return ExitCode::from(2);
                }
                Ok(_) => shot::run(&a, &cfg),
            }
        }
        Command::Record(a) => record::run(&config(&a.args), &a),
        Command::Replay(a) => replay::run(&config(&a.args), &a),
        Command::View(a) => view::run(&config(&a.args), &a),
        Command::Plan { scenario, out } => plan(&scenario, &out),
        Command::Keys { which } => keys::run(which),
        Command::Clean { domain } => {
            iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
            let cleaned = match domain {
                Some(d) => vec![harness::clean::clean_domain(&d)],
                None => harness::clean::clean_all(),
            };
            if cleaned.is_empty() {
                println!("nothing to clean: no dead node and no abandoned domain");
            }
            for c in &cleaned {
                println!("{c}");
            }
            Ok(if cleaned.iter().all(|c| c.failures.is_empty()) {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
        Command::Eval {
            which: Eval::Table1(a),
        } => table1::table1(a),
        Command::Systemd {
            config: path,
            out,
            bin_dir,
            user,
        } => {
            let args = ProcessArgs {
                config: Some(path.clone()),
                profile: "sim".into(),
                domain: None,
            };
            let cfg = config(&args);
            let abs = std::fs::canonicalize(&path).unwrap_or(path);
            let bin_dir = bin_dir.unwrap_or_else(supervisor::bin_dir);
            supervisor::systemd::write(&cfg, &abs, &bin_dir, &user, &out).map(|paths| {
                for p in paths {
                    println!("wrote {}", p.display());
                }
                if out.starts_with("/etc/systemd") {
                    println!(
                        "then: systemctl daemon-reload && systemctl enable --now cinepilot.target"
                    );
                } else {
                    println!(
                        "then, to install them: cp {}/* /etc/systemd/system/ && systemctl daemon-reload && systemctl enable --now cinepilot.target",
                        out.display()
                    );
                }
                ExitCode::SUCCESS
            })
        }
        Command::Bench {
            which: Bench::Ipc(a),
        } => bench_ipc::run(a),
        Command::Bench {
            which: Bench::IpcPeer(a),
        } => bench_ipc::peer(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("cinepilot: {e}");
            ExitCode::FAILURE
        }
    }
}

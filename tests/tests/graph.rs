//! The process graph is declared in the system configuration and checked whole at load:
//! `cinepilot graph --check` passes on the shipped profiles, and an input that no enabled
//! process publishes stops the launcher and the process itself with exit 2, naming the topic,
//! the file and the line.

use std::process::Command;
use system_tests::*;

fn run(exe: &str, args: &[&str]) -> (i32, String, String) {
    let out = Command::new(bin(exe)).args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn graph_check_passes_on_the_sim_and_drone_profiles() {
    for profile in ["sim", "drone"] {
        let (code, out, err) = run("cinepilot", &["graph", "--check", "--profile", profile]);
        assert_eq!(code, 0, "{profile}: {out}{err}");
        assert!(out.contains("graph ok"), "{profile}: {out}");
    }
}

#[test]
fn the_shipped_vision_latency_bench_configuration_loads_and_its_graph_checks() {
    let path = format!(
        "{}/../processes/tracker/bench/vision_latency.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let (code, out, err) = run("cinepilot", &["graph", "--check", "--config", &path]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("graph ok: 4 processes"), "{out}");
}

#[test]
fn graph_prints_who_publishes_and_who_reads_each_topic_and_writes_graphviz() {
    let (code, out, err) = run("cinepilot", &["graph", "--profile", "sim"]);
    assert_eq!(code, 0, "{err}");
    let shot = out.lines().find(|l| l.starts_with("shot ")).expect(&out);
    assert!(
        shot.contains("director") && shot.contains("planner") && shot.contains("tracker"),
        "{shot}"
    );
    let planner = out.lines().find(|l| l.starts_with("planner ")).expect(&out);
    assert!(
        planner.contains("5 Hz") && planner.contains("vehicle_state (1, 200 ms)"),
        "{planner}"
    );
    let (code, dot, err) = run("cinepilot", &["graph", "--profile", "drone", "--dot", "-"]);
    assert_eq!(code, 0, "{err}");
    assert!(
        dot.starts_with("digraph cinepilot {") && dot.contains("planner -> autopilot"),
        "{dot}"
    );
}

#[test]
fn planner_input_that_nobody_publishes_is_refused_with_exit_2_naming_topic_and_line() {
    let cfg = TestConfig::new(
        "graph_orphan",
        "[planner]\noutputs = [\"trajectory\"]\ninputs.actor_forecast = { deadline_ms = 1000 }\n",
    );
    let path = cfg.path.to_str().unwrap();
    let line = std::fs::read_to_string(&cfg.path)
        .unwrap()
        .lines()
        .position(|l| l.starts_with("inputs.actor_forecast"))
        .unwrap()
        + 1;
    for (exe, args) in [
        ("cinepilot", vec!["graph", "--check", "--config", path]),
        ("cinepilot", vec!["up", "--config", path]),
        ("cinepilot-planner", vec!["--config", path]),
    ] {
        let (code, out, err) = run(exe, &args);
        assert_eq!(code, 2, "{exe} {args:?}: {out}{err}");
        assert!(err.contains(path), "{exe} names the file: {err}");
        assert!(
            err.contains(&format!("line {line}")),
            "{exe} names the line {line}: {err}"
        );
        assert!(
            err.contains("planner.inputs.actor_forecast"),
            "{exe} names the input: {err}"
        );
        assert!(
            err.contains("'actor_forecast'"),
            "{exe} names the topic: {err}"
        );
    }
}

#[test]
fn a_topic_with_two_producers_is_refused() {
    let cfg = TestConfig::new(
        "graph_twice",
        "[planner]\noutputs = [\"trajectory\"]\n\n[external]\noutputs = [\"trajectory\"]\n",
    );
    let (code, out, err) = run(
        "cinepilot",
        &["graph", "--check", "--config", cfg.path.to_str().unwrap()],
    );
    assert_eq!(code, 2, "{out}{err}");
    assert!(
        err.contains("more than one producer") && err.contains("'trajectory'"),
        "{err}"
    );
}

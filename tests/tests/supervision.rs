//! Supervision as a deployer meets it: a SIGSTOP/SIGCONT (Ctrl-Z, a debugger, strace) costs a
//! process nothing but time; a process whose loop stops is killed as hung and restarted within
//! its watchdog; a start-up failure exits 2, says what to fix, is not restarted and leaves no
//! shared memory behind; a SIGKILLed launcher tree's files are removed by the next start.

use std::time::{Duration, Instant};
use system_tests::*;

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

fn started_pid(line: &str, name: &str) -> Option<i32> {
    let rest = line.split_once(&format!("] {name}: started, pid "))?.1;
    rest.split_whitespace().next()?.parse().ok()
}

fn camera_and_probe(test: &str, extra_system: &str) -> TestConfig {
    TestConfig::new(
        test,
        &format!(
            "{extra_system}[frames]\nwidth = 320\nheight = 240\n\n\
             [camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"file\"\npath = \"{VTEST}\"\nfps = 30.0\n\n\
             [probe]\n[probe.params]\nrecord = \"{{dir}}/record.jsonl\"\n[probe.inputs.frames]\ndeadline_ms = 300\n"
        ),
    )
}

/// `cinepilot up --config <cfg>` with `more` arguments.
fn start_up(cfg: &TestConfig, more: &[&str]) -> Proc {
    let mut args = vec!["up", "--config", cfg.path.to_str().unwrap()];
    args.extend_from_slice(more);
    Proc::spawn(&bin("cinepilot"), &args)
}

/// `cinepilot up` on `cfg` once frames flow: the launcher, the camera's and the probe's pids.
fn up_with_frames(cfg: &TestConfig) -> (Proc, i32, i32) {
    let up = start_up(cfg, &[]);
    let camera = up
        .wait_line(Duration::from_secs(10), |l| started_pid(l, "camera"))
        .expect("camera started");
    let probe = up
        .wait_line(Duration::from_secs(10), |l| started_pid(l, "probe"))
        .expect("probe started");
    let record = cfg.file("record.jsonl");
    eventually(Duration::from_secs(10), || {
        (read_records(&record).len() > 10).then_some(())
    })
    .expect("frames flow");
    (up, camera, probe)
}

/// Every `cinepilot up` removes the domains of dead nodes when it starts (it reclaims what a
/// killed run left). The test that kills a tree and counts what it left must therefore not run
/// beside another test's launcher start; the tests that start a launcher take turns.
fn one_launcher_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LAUNCHER: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LAUNCHER
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn signal(pid: i32, sig: nix::sys::signal::Signal) {
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid), sig).unwrap();
}

#[test]
fn sigstop_for_200_ms_then_sigcont_does_not_end_a_process() {
    let _turn = one_launcher_at_a_time();
    let cfg = camera_and_probe("sigstop", "");
    let (up, camera, probe) = up_with_frames(&cfg);
    let record = cfg.file("record.jsonl");
    for round in 0..3 {
        for pid in [camera, probe] {
            signal(pid, nix::sys::signal::Signal::SIGSTOP);
            std::thread::sleep(Duration::from_millis(200));
            signal(pid, nix::sys::signal::Signal::SIGCONT);
        }
        std::thread::sleep(Duration::from_millis(300 + 100 * round));
    }
    let t_resumed = shared_types::monotonic_ns();
    eventually(Duration::from_secs(5), || {
        read_records(&record)
            .iter()
            .any(|r| r.t_origin_ns > t_resumed)
            .then_some(())
    })
    .expect("frames flow again after the stops");
    // Past the watchdog (3 s): a stop shorter than it must not have been taken for a hang.
    std::thread::sleep(Duration::from_secs(3));
    let seen = up.seen.lock().unwrap().clone();
    let changes: Vec<&String> = seen
        .iter()
        .filter(|l| l.contains("] camera: ") || l.contains("] probe: "))
        .filter(|l| !l.contains(": started, pid"))
        .collect();
    assert!(changes.is_empty(), "a stopped process ended: {changes:#?}");
    for pid in [camera, probe] {
        assert!(
            std::path::Path::new(&format!("/proc/{pid}")).exists(),
            "{pid} lives on"
        );
    }
}

#[test]
fn a_process_whose_loop_stops_is_killed_as_hung_and_restarted_within_its_watchdog_plus_one_second()
{
    let _turn = one_launcher_at_a_time();
    // Pings every 200 ms (the test config's stats period); 1 s of silence is a hang.
    let cfg = camera_and_probe("hang", "[launcher]\nrestart_initial_ms = 50\n\n");
    let text = std::fs::read_to_string(&cfg.path).unwrap().replace(
        "stats_period_ms = 200\n",
        "stats_period_ms = 200\nwatchdog_ms = 1000\n",
    );
    std::fs::write(&cfg.path, text).unwrap();
    let (up, camera, _) = up_with_frames(&cfg);
    let record = cfg.file("record.jsonl");
    // A loop that stops cycling while the process lives: what a deadlock looks like outside.
    let stopped = Instant::now();
    signal(camera, nix::sys::signal::Signal::SIGSTOP);
    let hung = up
        .wait_line(Duration::from_secs(5), |l| {
            (l.contains("] camera: hung: no watchdog ping") && l.contains(&camera.to_string()))
                .then(Instant::now)
        })
        .expect("the launcher says the camera hung");
    let restarted = up
        .wait_line(Duration::from_secs(5), |l| started_pid(l, "camera"))
        .expect("the camera is restarted");
    let back = stopped.elapsed();
    eprintln!(
        "hang test: killed as hung {:.2} s after SIGSTOP, restarted after {:.2} s",
        (hung - stopped).as_secs_f64(),
        back.as_secs_f64()
    );
    assert_ne!(restarted, camera);
    assert!(
        back <= Duration::from_secs(2),
        "restarted within watchdog (1 s) + 1 s of the stop: {back:?}"
    );
    let t_back = shared_types::monotonic_ns();
    eventually(Duration::from_secs(5), || {
        read_records(&record)
            .iter()
            .any(|r| r.t_origin_ns > t_back)
            .then_some(())
    })
    .expect("fresh frames from the restarted camera");
    let mut up = up;
    up.terminate(Duration::from_secs(10));
    let seen = up.seen.lock().unwrap().clone();
    assert!(
        seen.iter()
            .any(|l| l.starts_with("hangs (killed by the watchdog): ") && l.contains("camera 1")),
        "the report counts the hang: {seen:#?}"
    );
}

/// Runs `process` once on `body`; returns its exit code and stderr.
fn start_once(test: &str, process: &str, body: &str) -> (Option<i32>, String, String) {
    let cfg = TestConfig::new(test, body);
    let out = std::process::Command::new(bin(&format!("cinepilot-{process}")))
        .args(["--config", cfg.path.to_str().unwrap()])
        .output()
        .unwrap();
    let left = ipc_files(&cfg.domain);
    assert_eq!(left, 0, "{process} left {left} shared-memory files behind");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        cfg.domain.clone(),
    )
}

#[test]
fn each_start_up_failure_exits_2_naming_what_to_fix_and_leaves_no_shared_memory() {
    let cases: [(&str, &str, String, &str); 4] = [
        (
            "missing_file",
            "camera",
            "[camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"file\"\npath = \"/nonexistent/clip.avi\"\n".to_string(),
            "/nonexistent/clip.avi",
        ),
        (
            "bad_bind",
            "autopilot",
            // An address this machine does not have: the bind fails.
            "[external]\noutputs = [\"trajectory\"]\n[autopilot]\noutputs = [\"vehicle_state\", \"actor_fix\"]\nrate_hz = 100.0\n[autopilot.inputs.trajectory]\n[autopilot.params]\nconnection = \"udpin:10.255.255.1:14540\"\n".to_string(),
            "10.255.255.1:14540",
        ),
        (
            "nan_start",
            "sim",
            "[sim]\noutputs = [\"sim_truth\"]\nrate_hz = 100.0\n[sim.params]\nbind = \"127.0.0.1:0\"\n[sim.params.world]\nvehicle_start_enu_m = [nan, 0.0]\n".to_string(),
            "vehicle_start_enu_m",
        ),
        (
            "no_model",
            "detector",
            "[external]\noutputs = [\"frames\"]\n[detector]\noutputs = [\"detections\"]\n[detector.inputs.frames]\n[detector.params]\nrequire_model = true\n[detector.params.model]\nweights = \"/nonexistent/model.pb\"\n".to_string(),
            "/nonexistent/model.pb",
        ),
    ];
    for (test, process, body, named) in cases {
        let (code, err, _) = start_once(test, process, &body);
        assert_eq!(code, Some(2), "{test}: {process} exits 2; stderr: {err}");
        assert!(
            err.contains(named),
            "{test}: the message names {named}: {err}"
        );
    }
}

#[test]
fn the_launcher_does_not_restart_a_start_up_failure() {
    let _turn = one_launcher_at_a_time();
    let cfg = TestConfig::new(
        "norestart",
        "[launcher]\nrestart_initial_ms = 50\n\n[camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"file\"\npath = \"/nonexistent/clip.avi\"\n",
    );
    let mut up = start_up(&cfg, &["--duration", "3"]);
    let refused = up.wait_line(Duration::from_secs(10), |l| {
        (l.contains("] camera: exited with code 2") && l.contains("not restarting")).then_some(())
    });
    assert!(refused.is_some(), "{:#?}", up.seen.lock().unwrap());
    let status = up.child.wait().unwrap();
    assert!(status.success());
    let seen = up.seen.lock().unwrap().clone();
    let starts = seen
        .iter()
        .filter(|l| l.contains("] camera: started"))
        .count();
    assert_eq!(starts, 1, "started once, never again: {seen:#?}");
    assert_eq!(ipc_files(&cfg.domain), 0, "nothing left of the domain");
}

#[test]
fn a_sigkilled_launcher_tree_leaves_files_that_the_next_start_removes() {
    let _turn = one_launcher_at_a_time();
    let cfg = camera_and_probe("killtree", "");
    let (up, camera, probe) = up_with_frames(&cfg);
    // Power loss, as far as the processes can tell: everyone SIGKILLed at once.
    for pid in [up.pid(), camera, probe] {
        signal(pid, nix::sys::signal::Signal::SIGKILL);
    }
    drop(up);
    for pid in [camera, probe] {
        eventually(Duration::from_secs(5), || {
            (!std::path::Path::new(&format!("/proc/{pid}")).exists()).then_some(())
        });
    }
    let left = ipc_files(&cfg.domain);
    assert!(
        left > 0,
        "a killed tree leaves files (else this test tests nothing)"
    );
    let mut next = start_up(&cfg, &["--duration", "2"]);
    let cleaned = next.wait_line(Duration::from_secs(10), |l| {
        (l.contains("cleaned up domain '") && l.contains(&cfg.domain) && l.contains("dead node"))
            .then(|| l.to_string())
    });
    assert!(cleaned.is_some(), "{:#?}", next.seen.lock().unwrap());
    assert!(next.child.wait().unwrap().success());
    assert_eq!(
        ipc_files(&cfg.domain),
        0,
        "{left} files before; the next start removed them and its own at the end"
    );
}

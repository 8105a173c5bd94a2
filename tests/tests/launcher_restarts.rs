//! Fault injection: the launcher restarts a producer killed with SIGKILL, its consumer recovers
//! by itself, and nothing leaks in shared memory.

use std::time::Duration;
use system_tests::*;

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

fn started_pid(line: &str, name: &str) -> Option<i32> {
    let rest = line.split_once(&format!("] {name}: started, pid "))?.1;
    rest.split_whitespace().next()?.parse().ok()
}

#[test]
fn killed_camera_is_restarted_and_probe_gets_fresh_frames_within_a_second_without_leaks() {
    let cfg = TestConfig::new(
        "kill",
        &format!(
            "[launcher]\nrestart_initial_ms = 50\nstable_after_ms = 500\n\n[frames]\nwidth = 320\nheight = 240\n\n\
             [camera]\noutputs = [\"frames\"]\nrate_hz = 60.0\n[camera.params.source]\nkind = \"file\"\npath = \"{VTEST}\"\nfps = 30.0\n\n\
             [probe]\n[probe.params]\nrecord = \"{{dir}}/record.jsonl\"\n[probe.inputs.frames]\ndeadline_ms = 300\n"
        ),
    );
    let record = cfg.file("record.jsonl");
    let up = Proc::spawn(
        &bin("cinepilot"),
        &["up", "--config", cfg.path.to_str().unwrap()],
    );
    let mut camera = up
        .wait_line(Duration::from_secs(10), |l| started_pid(l, "camera"))
        .expect("launcher starts the camera");
    let probe = up
        .wait_line(Duration::from_secs(10), |l| started_pid(l, "probe"))
        .expect("launcher starts the probe");
    eventually(Duration::from_secs(10), || {
        (read_records(&record).len() > 10).then_some(())
    })
    .expect("frames flow before the first kill");
    std::thread::sleep(Duration::from_millis(300));
    let baseline_files = ipc_files(&cfg.domain);
    assert!(
        baseline_files > 0,
        "the domain's files are found under /dev/shm and /tmp/iceoryx2"
    );

    let mut recoveries = Vec::new();
    let mut files_after = Vec::new();
    for round in 0..20 {
        let t_kill = shared_types::monotonic_ns();
        nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(camera),
            nix::sys::signal::Signal::SIGKILL,
        )
        .unwrap();
        let new_pid = up
            .wait_line(Duration::from_secs(5), |l| started_pid(l, "camera"))
            .unwrap_or_else(|| panic!("round {round}: camera restarted"));
        assert_ne!(new_pid, camera);
        camera = new_pid;
        let fresh = eventually(Duration::from_secs(5), || {
            read_records(&record)
                .into_iter()
                .find(|r| r.t_origin_ns > t_kill)
        })
        .unwrap_or_else(|| panic!("round {round}: no fresh frame after the restart"));
        recoveries.push(Duration::from_nanos(fresh.t_rx_ns - t_kill));
        // Let the new camera run past stable_after_ms, so the backoff is back at its start.
        std::thread::sleep(Duration::from_millis(600));
        files_after.push(ipc_files(&cfg.domain));
    }
    let worst = recoveries.iter().max().unwrap();
    eprintln!(
        "kill test: recovery max {:?}, mean {:?}; ipc files baseline {baseline_files}, after each restart {files_after:?}",
        worst,
        recoveries.iter().sum::<Duration>() / recoveries.len() as u32
    );
    assert!(
        *worst < Duration::from_secs(1),
        "fresh data within 1 s of every kill: {recoveries:?}"
    );
    assert!(
        files_after.iter().all(|&n| n <= baseline_files),
        "shared-memory files do not grow: baseline {baseline_files}, after {files_after:?}"
    );
    // The consumer never restarted: the launcher reported it once and its pid is the same.
    std::thread::sleep(Duration::from_millis(100));
    let seen = up.seen.lock().unwrap().clone();
    let probe_lines: Vec<&String> = seen.iter().filter(|l| l.contains("] probe: ")).collect();
    assert_eq!(probe_lines.len(), 1, "probe changed state: {probe_lines:?}");
    assert!(
        std::path::Path::new(&format!("/proc/{probe}")).exists(),
        "probe {probe} still alive"
    );
}

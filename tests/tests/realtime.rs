//! The drone profile's real-time settings take effect, or the process refuses to run.

use std::time::Duration;
use system_tests::*;

fn proc_field(pid: i32, file: &str, key: &str) -> Option<String> {
    let text = std::fs::read_to_string(format!("/proc/{pid}/{file}")).ok()?;
    text.lines().find_map(|l| {
        l.strip_prefix(key)
            .map(|v| v.trim_start_matches(':').trim().to_string())
    })
}

/// Scheduling policy (field 41 of /proc/PID/stat; 1 = SCHED_FIFO) and RT priority (field 40).
fn sched(pid: i32) -> Option<(u32, u32)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after_name = stat.rsplit_once(')')?.1;
    let f: Vec<&str> = after_name.split_whitespace().collect();
    // after ")" fields start at field 3 (state), so field k is f[k - 3].
    Some((f[41 - 3].parse().ok()?, f[40 - 3].parse().ok()?))
}

#[test]
fn drone_profile_runs_the_camera_sched_fifo_pinned_and_memory_locked() {
    let domain = unique_domain("rt");
    let mut camera = Proc::spawn(
        &bin("cinepilot-camera"),
        &["--profile", "drone", "--domain", &domain],
    );
    let applied = eventually(Duration::from_secs(10), || {
        let pid = camera.pid();
        if let Ok(Some(status)) = camera.child.try_wait() {
            return Some(Err(status));
        }
        let locked = proc_field(pid, "status", "VmLck")?;
        let (policy, prio) = sched(pid)?;
        (policy == 1 && locked != "0 kB").then(|| {
            Ok((
                policy,
                prio,
                locked,
                proc_field(pid, "status", "Cpus_allowed_list"),
            ))
        })
    })
    .expect("the camera either applies its settings or exits");
    match applied {
        Ok((policy, prio, locked, cpus)) => {
            eprintln!("drone profile in effect: policy {policy} (SCHED_FIFO), priority {prio}, VmLck {locked}, cpus {cpus:?}");
            assert_eq!(prio, 60);
            assert_eq!(cpus.as_deref(), Some("1"));
        }
        Err(status) => {
            // Without CAP_SYS_NICE the drone profile must refuse to run (rt_required), code 3.
            assert_eq!(
                status.code(),
                Some(3),
                "a refused RT setting is fatal in the drone profile"
            );
        }
    }
    camera.terminate(Duration::from_secs(5));
}

//! Peers notice a dead publisher through deadlines, not errors.

use std::time::Duration;
use system_tests::*;

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

#[test]
fn missed_input_deadline_is_reported_within_one_period_after_the_publisher_dies() {
    let deadline_ms = 250;
    let cfg = TestConfig::new(
        "deadline",
        &format!(
            "[frames]\nwidth = 160\nheight = 120\n\n[camera]\noutputs = [\"frames\"]\nrate_hz = 60.0\n[camera.params.source]\nkind = \"file\"\npath = \"{VTEST}\"\nfps = 30.0\n\n\
             [probe]\n[probe.params]\nrecord = \"{{dir}}/record.jsonl\"\n[probe.inputs.frames]\ndeadline_ms = {deadline_ms}\n"
        ),
    );
    let record = cfg.file("record.jsonl");
    let config = cfg.path.to_str().unwrap();
    let _probe = Proc::spawn(&bin("cinepilot-probe"), &["--config", config]);
    let mut camera = Proc::spawn(&bin("cinepilot-camera"), &["--config", config]);
    eventually(Duration::from_secs(10), || {
        (read_records(&record).len() > 20).then_some(())
    })
    .expect("frames flow");
    let t_kill = shared_types::monotonic_ns();
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(camera.pid()),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    let _ = camera.child.wait();
    let miss = eventually(Duration::from_secs(3), || {
        read_all_records(&record)
            .into_iter()
            .find(|r| r.kind == "deadline_missed" && r.t_rx_ns > t_kill)
    })
    .expect("the probe is told its input missed the deadline");
    let after = Duration::from_nanos(miss.t_rx_ns - t_kill);
    eprintln!(
        "deadline miss reported {after:?} after the publisher died (deadline {deadline_ms} ms)"
    );
    // One deadline period, plus scheduling slack on a loaded 2-core machine.
    assert!(
        after <= Duration::from_millis(deadline_ms + 100),
        "reported after {after:?}"
    );
}

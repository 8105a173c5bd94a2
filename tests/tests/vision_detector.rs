//! The detector process on the camera's frames: detections arrive, each naming the frame it was
//! computed on (sequence number) and carrying that frame's capture time.

use harness::Bus;
use shared_types::{track_status, ActorKind, Detections, GimbalCmd, Track};
use std::collections::HashMap;
use std::time::Duration;
use system_tests::*;

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

fn config(test: &str) -> TestConfig {
    TestConfig::new(
        test,
        &format!(
            "[frames]\nwidth = 640\nheight = 480\n\n\
             [camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"file\"\npath = \"{VTEST}\"\nloop = true\n\n\
             [detector]\noutputs = [\"detections\"]\n[detector.inputs.frames]\ndeadline_ms = 500.0\n\n\
             [tracker]\noutputs = [\"track\", \"gimbal_cmd\"]\n[tracker.inputs.frames]\ndeadline_ms = 500.0\nqueue = 2\n\
             [tracker.inputs.detections]\ndeadline_ms = 1000.0\nqueue = 4\n"
        ),
    )
}

#[test]
fn detector_process_publishes_people_stamped_with_their_frame_sequence_and_capture_time() {
    let cfg = config("vision_detector");
    let bus = Bus::open(&cfg.domain, "vision_detector_test").unwrap();
    let frames = bus.frame_subscriber(2).unwrap();
    let detections = bus.subscriber::<Detections>(4).unwrap();
    let args = ["--config", cfg.path.to_str().unwrap()];
    let _camera = Proc::spawn(&bin("cinepilot-camera"), &args);
    let _detector = Proc::spawn(&bin("cinepilot-detector"), &args);

    let mut capture_of: HashMap<u64, u64> = HashMap::new();
    let (mut matched, mut with_person) = (0, 0);
    let done = eventually(Duration::from_secs(40), || {
        while let Some(f) = frames.take_latest() {
            capture_of.insert(f.header().stamp.seq, f.header().stamp.t_origin_ns);
        }
        detections.take_each(|d| {
            if let Some(&t) = capture_of.get(&d.frame_seq) {
                assert_eq!(
                    d.stamp.t_origin_ns, t,
                    "capture time of frame {}",
                    d.frame_seq
                );
                matched += 1;
            }
            let items = &d.items[..d.n as usize];
            assert!(items.iter().all(|i| i.class == ActorKind::Person as u8));
            if !items.is_empty() {
                with_person += 1;
            }
        });
        (matched >= 10).then_some(())
    });
    assert!(done.is_some(), "{matched} detections matched a frame");
    assert!(
        with_person * 10 >= matched * 8,
        "people in {with_person} of {matched}"
    );
}

#[test]
fn tracker_process_follows_a_person_and_commands_the_gimbal_from_the_frame_time() {
    let cfg = config("vision_tracker");
    let bus = Bus::open(&cfg.domain, "vision_tracker_test").unwrap();
    let tracks = bus.subscriber::<Track>(4).unwrap();
    let cmds = bus.subscriber::<GimbalCmd>(4).unwrap();
    let args = ["--config", cfg.path.to_str().unwrap()];
    let _camera = Proc::spawn(&bin("cinepilot-camera"), &args);
    let _detector = Proc::spawn(&bin("cinepilot-detector"), &args);
    let _tracker = Proc::spawn(&bin("cinepilot-tracker"), &args);

    let (mut tracking, mut commanded) = (0, 0);
    let mut track_origins = std::collections::HashSet::new();
    let mut cmd_origins = Vec::new();
    let done = eventually(Duration::from_secs(40), || {
        tracks.take_each(|t| {
            if t.status == track_status::TRACKING {
                tracking += 1;
                assert!(t.bbox.w > 0.0 && t.err_x.abs() <= 1.0, "{t:?}");
            }
            track_origins.insert(t.stamp.t_origin_ns);
        });
        cmds.take_each(|c| {
            if c.hold == 0 {
                assert!(c.yaw_rate_rad_s.abs() <= 1.0 && c.pitch_rate_rad_s.abs() <= 1.0);
                commanded += 1;
            }
            cmd_origins.push(c.stamp.t_origin_ns);
        });
        (tracking >= 30 && commanded >= 30).then_some(())
    });
    assert!(
        done.is_some(),
        "{tracking} tracking frames, {commanded} gimbal commands"
    );
    // Each gimbal command carries the capture time of the frame its track was measured on.
    let stamped = cmd_origins
        .iter()
        .filter(|t| track_origins.contains(t))
        .count();
    assert!(
        stamped + 2 >= cmd_origins.len(),
        "{stamped} of {} commands",
        cmd_origins.len()
    );
}

#[test]
fn detector_process_refuses_to_start_without_a_required_model_naming_the_key_and_file() {
    let cfg = TestConfig::new(
        "vision_require_model",
        "[detector.params]\nrequire_model = true\n[detector.params.model]\nweights = \"{dir}/missing.pb\"\n",
    );
    let out = std::process::Command::new(bin("cinepilot-detector"))
        .args(["--config", cfg.path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "exit code 2 (configuration)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("detector.params.model.weights") && stderr.contains("missing.pb"),
        "{stderr}"
    );
}

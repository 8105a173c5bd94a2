//! The camera process with the simulator's view: it renders the ground truth a publisher in
//! this test sends, and publishes frames that show the scene (not a blank image), stamped with
//! the truth's time.

use harness::Bus;
use shared_types::{monotonic_ns, SimTruth};
use std::time::Duration;
use system_tests::*;

fn truth() -> SimTruth {
    SimTruth {
        stamp: Default::default(),
        t_sim_s: 0.0,
        drone_pos_enu_m: [0.0, 0.0, 0.9],
        drone_vel_enu_m_s: [0.0; 3],
        drone_acc_enu_m_s2: [0.0; 3],
        drone_q_enu_flu: [1.0, 0.0, 0.0, 0.0],
        // Level, looking east: the horizon across the middle of the image.
        camera_q_enu_flu: [1.0, 0.0, 0.0, 0.0],
        actor_pos_enu_m: [10.0, 0.0, 0.0],
        actor_yaw_enu_rad: 1.0,
        actor_height_m: 1.8,
        actor_kind: 0,
        offboard: 0,
        _pad: [0; 6],
        setpoint: Default::default(),
    }
}

#[test]
fn sim_view_frames_show_the_rendered_truth() {
    let cfg = TestConfig::new(
        "camera_sim",
        "[external]\noutputs = [\"sim_truth\"]\n\n[frames]\nwidth = 640\nheight = 480\n\n[camera]\noutputs = [\"frames\"]\ninputs.sim_truth = {}\nrate_hz = 30.0\n\
         [camera.params.source]\nkind = \"sim\"\nrate_hz = 30.0\n\
         [camera.params.source.map]\nbounds = { min = [-20, -20, 0], max = [20, 20, 10] }\n\
         voxel_size_m = 0.5\n\
         primitives = [{ type = \"box\", center = [6, -3, 1], half_extents = [0.5, 0.5, 1] }]\n",
    );
    let bus = Bus::open(&cfg.domain, "camera_sim_test").unwrap();
    let frames = bus.frame_subscriber(2).unwrap();
    let truths = bus.publisher::<SimTruth>().unwrap();
    let _camera = Proc::spawn(
        &bin("cinepilot-camera"),
        &["--config", cfg.path.to_str().unwrap()],
    );

    let mut last_sent = 0;
    let checked = eventually(Duration::from_secs(30), || {
        let stamp = truths.send(truth(), monotonic_ns()).unwrap();
        last_sent = stamp.t_origin_ns;
        std::thread::sleep(Duration::from_millis(10));
        let frame = frames.take_latest()?;
        let h = *frame.header();
        assert_eq!((h.width, h.height, h.stride), (640, 480, 1920));
        assert!(h.stamp.t_origin_ns > 0 && h.stamp.t_origin_ns <= last_sent);
        let px = frame.pixels();
        // Top row: sky, blue; bottom row: ground, green; the two differ.
        let mean = |row: usize, c: usize| {
            px[row * 1920..(row + 1) * 1920]
                .chunks_exact(3)
                .map(|p| p[c] as u64)
                .sum::<u64>()
                / 640
        };
        assert!(mean(0, 0) > mean(0, 2), "sky is blue (BGR)");
        assert!(mean(479, 1) > mean(479, 0), "ground is green");
        let distinct = {
            let mut v: Vec<&[u8]> = px.chunks_exact(3).step_by(97).collect();
            v.sort_unstable();
            v.dedup();
            v.len()
        };
        assert!(
            distinct > 50,
            "a textured image, {distinct} distinct colours"
        );
        Some(h.stamp.t_origin_ns)
    });
    assert!(checked.is_some(), "no frame from the sim view");
}

#[test]
fn sim_view_publishes_nothing_before_truth_arrives() {
    let cfg = TestConfig::new(
        "camera_sim_wait",
        "[external]\noutputs = [\"sim_truth\"]\n\n[camera]\noutputs = [\"frames\"]\ninputs.sim_truth = {}\nrate_hz = 30.0\n[camera.params.source]\nkind = \"sim\"\n",
    );
    let bus = Bus::open(&cfg.domain, "camera_sim_wait_test").unwrap();
    let frames = bus.frame_subscriber(2).unwrap();
    let truths = bus.publisher::<SimTruth>().unwrap();
    let _camera = Proc::spawn(
        &bin("cinepilot-camera"),
        &["--config", cfg.path.to_str().unwrap()],
    );
    // Sprite extraction takes a few seconds; no frame may come without truth meanwhile.
    std::thread::sleep(Duration::from_secs(6));
    assert!(frames.take_latest().is_none(), "a frame without any truth");
    let got = eventually(Duration::from_secs(20), || {
        truths.send(truth(), monotonic_ns()).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        frames.take_latest().map(|_| ())
    });
    assert!(got.is_some(), "frames once truth arrives");
}

#[test]
fn missing_v4l2_device_stops_the_camera_naming_it() {
    let cfg = TestConfig::new(
        "camera_v4l2",
        "[camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"v4l2\"\ndevice = \"/dev/video99\"\n",
    );
    let out = std::process::Command::new(bin("cinepilot-camera"))
        .args(["--config", cfg.path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "a start-up failure a restart cannot fix"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/video99"), "{err}");
}

#[test]
fn bad_sim_view_param_stops_the_camera_naming_the_key() {
    let cfg = TestConfig::new(
        "camera_badparam",
        "[camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"sim\"\nrate_hz = 0.0\n",
    );
    let out = std::process::Command::new(bin("cinepilot-camera"))
        .args(["--config", cfg.path.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "a configuration error");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("camera.params.source.rate_hz"), "{err}");
}

//! A real depth sensor's path into the map: the depth camera process reads 16-bit depth images
//! (here a recorded PNG sequence: a wall 4 m ahead), publishes them zero-copy on `depth_frames`
//! with their intrinsics and mount, and the mapper places each one with the drone's pose at its
//! capture time (from `vehicle_state`, published here as a flight controller would). The map the
//! mapper writes when it stops must hold the wall where the drone saw it.

use harness::Bus;
use opencv::core::{Mat, Scalar, Vector, CV_16UC1};
use opencv::imgcodecs;
use shared_types::{Message, VehicleState};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use system_tests::*;

const WIDTH: i32 = 160;
const HEIGHT: i32 = 120;
const F_PX: f64 = 100.0;
const WALL_MM: f64 = 4000.0;
const POS: [f64; 3] = [2.0, 3.0, 4.0];
const YAW_DEG: f64 = 30.0;
const PITCH_DOWN_DEG: f64 = 10.0;
const MOUNT_FWD_M: f64 = 0.2;

fn config(extra_mapper: &str) -> TestConfig {
    let cfg = TestConfig::new(
        "depth_camera",
        &format!(
            r#"
[external]
outputs = ["vehicle_state"]

[depth_camera]
outputs = ["depth_frames"]
rate_hz = 100.0
[depth_camera.params]
width = {WIDTH}
height = {HEIGHT}
intrinsics = {{ fx = {F_PX}, fy = {F_PX}, cx = 80.0, cy = 60.0 }}
depth_unit_m = 0.001
max_range_m = 8.0
mount = {{ offset_flu_m = [{MOUNT_FWD_M}, 0.0, 0.0], pitch_down_deg = {PITCH_DOWN_DEG} }}
[depth_camera.params.source]
kind = "png_sequence"
dir = "depth"
fps = 15.0
loop = true

[mapper]
outputs = ["map_update"]
[mapper.inputs.depth_frames]
queue = 2
{extra_mapper}
[mapper.params]
bounds = {{ min = [-6.0, -6.0, -4.0], max = [14.0, 14.0, 10.0] }}
voxel_size_m = 0.25
output_dir = "map"
"#
        ),
    );
    let dir = cfg.file("depth");
    std::fs::create_dir_all(&dir).unwrap();
    let wall =
        Mat::new_rows_cols_with_default(HEIGHT, WIDTH, CV_16UC1, Scalar::all(WALL_MM)).unwrap();
    for i in 0..3 {
        let path = dir.join(format!("{i:04}.png"));
        imgcodecs::imwrite(path.to_str().unwrap(), &wall, &Vector::new()).unwrap();
    }
    cfg
}

/// The drone hovering at `POS`, heading `YAW_DEG` (ENU, counter-clockwise from east).
fn hover_state() -> VehicleState {
    let half = YAW_DEG.to_radians() / 2.0;
    let mut s = VehicleState::zeroed();
    s.pos_enu_m = POS;
    s.q_enu_flu = [half.cos(), 0.0, 0.0, half.sin()];
    s.yaw_enu_rad = YAW_DEG.to_radians();
    s.attitude_known = 1;
    s.armed = 1;
    s
}

fn read_ply(path: &std::path::Path) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let end = b"end_header\n";
    let at = bytes
        .windows(end.len())
        .position(|w| w == end)
        .expect("a PLY header")
        + end.len();
    bytes[at..]
        .chunks_exact(24)
        .map(|c| {
            let v = |i: usize| f64::from_le_bytes(c[i * 8..i * 8 + 8].try_into().unwrap());
            [v(0), v(1), v(2)]
        })
        .collect()
}

/// A process whose log (stderr) goes to a file, so the test can read what it said.
struct Logged {
    child: Child,
    log: std::path::PathBuf,
}

impl Logged {
    fn spawn(cfg: &TestConfig, name: &str) -> Self {
        let log = cfg.file(&format!("{name}.log"));
        let child = Command::new(bin(&format!("cinepilot-{name}")))
            .args(["--config", cfg.path.to_str().unwrap()])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .unwrap();
        Self { child, log }
    }

    /// SIGTERM, then the exit status (SIGKILL after `timeout`) and the log.
    fn stop(mut self, timeout: Duration) -> (Option<std::process::ExitStatus>, String) {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(self.child.id() as i32),
            nix::sys::signal::Signal::SIGTERM,
        );
        let status = eventually(timeout, || self.child.try_wait().ok().flatten());
        if status.is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        (
            status,
            std::fs::read_to_string(&self.log).unwrap_or_default(),
        )
    }
}

impl Drop for Logged {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Runs the depth camera and the mapper for `run`, publishing `vehicle_state` at 50 Hz when
/// `with_states`; returns the surface the mapper wrote and its log.
fn fly(cfg: &TestConfig, with_states: bool, run: Duration) -> (Vec<[f64; 3]>, String) {
    let bus = Bus::open(&cfg.domain, "depth_test").unwrap();
    let states = bus.publisher::<VehicleState>().unwrap();
    let mapper = Logged::spawn(cfg, "mapper");
    let camera = Logged::spawn(cfg, "depth_camera");
    let until = Instant::now() + run;
    while Instant::now() < until {
        if with_states {
            states
                .send(hover_state(), shared_types::monotonic_ns())
                .unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    camera.stop(Duration::from_secs(5));
    let (status, log) = mapper.stop(Duration::from_secs(10));
    assert!(status.is_some(), "the mapper stops on SIGTERM\n{log}");
    let ply = cfg.file("map/surface.ply");
    (
        if ply.exists() {
            read_ply(&ply)
        } else {
            Vec::new()
        },
        log,
    )
}

#[test]
fn a_depth_cameras_wall_is_mapped_where_the_drone_saw_it() {
    let cfg = config("[mapper.inputs.vehicle_state]\nqueue = 8");
    let (points, log) = fly(&cfg, true, Duration::from_secs(4));
    assert!(points.len() > 200, "{} surface points\n{log}", points.len());
    // The optical centre and axis in the world: the drone's yaw, the mount's pitch and offset.
    let (yaw, pitch) = (YAW_DEG.to_radians(), PITCH_DOWN_DEG.to_radians());
    let c = [
        POS[0] + MOUNT_FWD_M * yaw.cos(),
        POS[1] + MOUNT_FWD_M * yaw.sin(),
        POS[2],
    ];
    let axis = [
        pitch.cos() * yaw.cos(),
        pitch.cos() * yaw.sin(),
        -pitch.sin(),
    ];
    let right = [yaw.sin(), -yaw.cos(), 0.0];
    let dot = |p: &[f64; 3], d: &[f64; 3]| (0..3).map(|i| (p[i] - c[i]) * d[i]).sum::<f64>();
    let mut depth_err: Vec<f64> = points
        .iter()
        .map(|p| (dot(p, &axis) - WALL_MM / 1000.0).abs())
        .collect();
    depth_err.sort_by(f64::total_cmp);
    let median = depth_err[depth_err.len() / 2];
    let p95 = depth_err[depth_err.len() * 95 / 100];
    // Within a voxel (0.25 m) of the wall's plane.
    assert!(
        median <= 0.125 && p95 <= 0.25,
        "median {median} m, p95 {p95} m"
    );
    // The wall spans the image: 4 m x 80 px / 100 px = 3.2 m either side of the axis, centred.
    let lateral: Vec<f64> = points.iter().map(|p| dot(p, &right)).collect();
    let (lo, hi) = lateral
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(
        lo < -2.5 && hi > 2.5,
        "wall from {lo} to {hi} m across the axis"
    );
    let mean = lateral.iter().sum::<f64>() / lateral.len() as f64;
    assert!(
        mean.abs() < 0.3,
        "the wall is centred on the axis: {mean} m"
    );
    // About 15 images a second came, at most 5 a second were integrated (fewer while the
    // processes start on a loaded machine), none refused.
    let stopped = log
        .lines()
        .rfind(|l| l.contains("mapper stopped"))
        .unwrap_or("");
    let n = counter(stopped, "depth_frames");
    assert!((2..=25).contains(&n), "{stopped}");
    assert_eq!(counter(stopped, "refused"), 0, "{stopped}");
}

/// The value of `key=N` in a log line.
fn counter(line: &str, key: &str) -> u64 {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(&format!("{key}=")))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no {key}= in '{line}'"))
}

#[test]
fn depth_frames_without_a_pose_of_the_drone_are_dropped_and_counted_not_mapped() {
    let cfg = config("[mapper.inputs.vehicle_state]\nqueue = 8");
    let (points, log) = fly(&cfg, false, Duration::from_secs(2));
    assert!(
        points.is_empty(),
        "{} points mapped without a pose",
        points.len()
    );
    assert!(log.contains("no vehicle state yet"), "{log}");
    let stopped = log
        .lines()
        .rfind(|l| l.contains("mapper stopped"))
        .unwrap_or("");
    assert_eq!(counter(stopped, "depth_frames"), 0, "{stopped}");
    assert!(counter(stopped, "no_pose") >= 3, "{stopped}");
}

#[test]
fn a_mapper_given_depth_frames_but_no_vehicle_state_says_what_is_missing() {
    let cfg = config("");
    let mut mapper = Logged::spawn(&cfg, "mapper");
    let status = eventually(Duration::from_secs(20), || {
        mapper.child.try_wait().ok().flatten()
    });
    let (_, log) = mapper.stop(Duration::from_secs(1));
    assert!(log.contains("needs a vehicle_state input"), "{log}");
    // A configuration error: exit 2, which the launcher does not restart.
    assert_eq!(status.and_then(|s| s.code()), Some(2), "{log}");
}

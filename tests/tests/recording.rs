//! Recording, replay and the live view, checked from outside: a `cinepilot sim` flight's
//! `flight.mcap` read by an independent reader (the Python `mcap` package), a fresh planner
//! driven by a replay of it, a Foxglove WebSocket client (Python `websockets`) on the bridge,
//! and `cinepilot echo --json`.

use harness::Bus;
use recorder::json::AnyMessage;
use serde_json::Value;
use shared_types::{Message, ShotRequest, Trajectory, VehicleState};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};
use system_tests::*;

/// The tests of this file one at a time: the replay's comparison is a timing one, and the
/// others (a flight, a reader decoding every JPEG) would load the machine under it.
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// One 15 s flight for the tests that read its recording (flown by the first that asks).
fn flight() -> &'static Path {
    static FLIGHT: OnceLock<PathBuf> = OnceLock::new();
    FLIGHT.get_or_init(|| {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("recording_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let status = Command::new(bin("cinepilot"))
            .args(["sim", "--duration", "15", "--no-video", "--out"])
            .arg(&out)
            .stdout(std::process::Stdio::null())
            .status()
            .expect("cinepilot sim runs");
        assert!(status.success(), "cinepilot sim failed");
        out
    })
}

fn python(script: &str, args: &[&str]) -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(script);
    let out = Command::new("python3")
        .arg(&path)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{script}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

#[test]
fn a_sim_flights_mcap_reads_with_the_python_mcap_package_every_topic_a_channel_nothing_lost() {
    let _serial = one_at_a_time();
    let out = flight();
    let r = python(
        "mcap_reader.py",
        &[out.join("flight.mcap").to_str().unwrap()],
    );
    let channels = r["channels"].as_object().unwrap();
    // Every topic a process of the flight publishes is a raw channel with a JSON schema
    // (shot_request comes from outside, and nobody directs this flight).
    let config = rt_config::load(&out.join("config.toml")).expect("the flight's config");
    let graph = config.graph();
    let produced = |t: &str| {
        graph
            .producers(t)
            .iter()
            .any(|p| !matches!(p, rt_config::graph::Producer::External))
    };
    for t in recorder::json::MESSAGE_TOPICS
        .iter()
        .filter(|t| produced(t))
    {
        let c = &channels[&format!("/cinepilot/{t}")];
        assert!(c["count"].as_u64().unwrap() > 0, "{t}: {c}");
        assert_eq!(c["schema"], format!("cinepilot.{t}"));
        assert_eq!(c["schema_encoding"], "jsonschema");
        assert!(c["schema_bytes"].as_u64().unwrap() > 100, "{t}");
        assert_eq!(c["encoding"], "json");
        // Nothing lost between the first message and the last, and the first was recorded.
        assert_eq!(c["seq_gaps"], 0, "{t}: {c}");
        assert_eq!(c["first_seq"], 0, "{t}: {c}");
    }
    for (topic, c) in channels {
        assert_eq!(c["log_time_back"], 0, "log times monotonic on {topic}");
        assert!(c["schema"].is_string(), "{topic} has a schema");
    }
    // Frames are recorded as JPEG at about 10 Hz, every one decodes.
    let image = &channels["/camera/image"];
    assert_eq!(image["schema"], "foxglove.CompressedImage");
    let jpegs = image["count"].as_u64().unwrap();
    assert!((60..=160).contains(&jpegs), "{jpegs} JPEGs in 15 s");
    assert_eq!(image["not_decoded"], 0);
    assert_eq!(image["image_shape"][2], 3);
    for (view, schema) in [
        ("/camera/detections", "foxglove.ImageAnnotations"),
        ("/scene/trajectory", "foxglove.SceneUpdate"),
        ("/scene/vehicle", "foxglove.SceneUpdate"),
        ("/tf", "foxglove.FrameTransform"),
    ] {
        assert_eq!(channels[view]["schema"], schema);
    }
    // The layout in the repo opens channels the recording has.
    let layout = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/foxglove-layout.json");
    let layout = std::fs::read_to_string(layout).expect("docs/foxglove-layout.json");
    let named: Vec<&str> = layout
        .split('"')
        .filter(|s| s.starts_with('/'))
        .map(|s| s.split(['{', '.']).next().unwrap())
        .collect();
    assert!(named.len() >= 10, "{named:?}");
    for topic in named {
        assert!(channels.contains_key(topic), "the layout names '{topic}'");
    }
    // The counts match what the processes published: from each publisher's first message
    // (seq 0) on, no seq is missing (above); and the plans are those the flight report counts
    // (the sim's own reader subscribes a moment after the recorder, which starts before the
    // processes, and both stop at the end of the flight).
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let (recorded, reported) = (
        channels["/cinepilot/trajectory"]["count"].as_u64().unwrap(),
        report["plans"].as_u64().unwrap(),
    );
    assert!(
        recorded >= reported && recorded <= reported + 2,
        "{recorded} plans recorded, {reported} in the report"
    );
    assert_eq!(
        channels["/scene/trajectory"]["count"],
        channels["/cinepilot/trajectory"]["count"]
    );
}

/// The raw messages of `topics` in a recording.
fn read(path: &Path, topics: &[&str]) -> Vec<AnyMessage> {
    let buf = std::fs::read(path).unwrap();
    let loaded = recorder::replay::load(&buf, topics).unwrap();
    assert_eq!(loaded.skipped_total(), 0, "{:?}", loaded.skipped);
    loaded.messages.into_iter().map(|(_, m)| m).collect()
}

fn trajectories(ms: &[AnyMessage]) -> Vec<Trajectory> {
    ms.iter()
        .filter_map(|m| match m {
            AnyMessage::Trajectory(t) if t.hold == 0 => Some(**t),
            _ => None,
        })
        .collect()
}

fn states(ms: &[AnyMessage]) -> Vec<VehicleState> {
    ms.iter()
        .filter_map(|m| match m {
            AnyMessage::VehicleState(s) => Some(**s),
            _ => None,
        })
        .collect()
}

/// A trajectory's position at `t_ns`, linearly between its points.
fn position_at(t: &Trajectory, t_ns: i64) -> Option<[f64; 3]> {
    let s = (t_ns - t.t_start_ns as i64) as f64 * 1e-9 / t.dt_s;
    if s < 0.0 || s > (t.n - 1) as f64 {
        return None;
    }
    let i = (s.floor() as usize).min(t.n as usize - 2);
    let f = s - i as f64;
    let (a, b) = (t.pos_enu_m[i], t.pos_enu_m[i + 1]);
    Some([0, 1, 2].map(|c| a[c] + f * (b[c] - a[c])))
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn a_fresh_planner_fed_by_a_replay_plans_the_recorded_trajectories() {
    let _serial = one_at_a_time();
    let out = flight();
    let cfg = TestConfig::new("replay", "");
    let config = out.join("config.toml");
    let config = config.to_str().unwrap();
    let common = ["--config", config, "--domain", cfg.domain.as_str()];
    let mut planner = Proc::spawn(&bin("cinepilot-planner"), &[&common[..]].concat());
    let replayed = cfg.file("replayed.mcap");
    let mut record = Proc::spawn(
        &bin("cinepilot"),
        &[
            &[
                "record",
                "--topics",
                "trajectory,vehicle_state",
                "--jpeg-hz",
                "0",
            ][..],
            &common[..],
            &["--out", replayed.to_str().unwrap()][..],
        ]
        .concat(),
    );
    record
        .wait_line(Duration::from_secs(10), |l| {
            l.starts_with("cinepilot record:").then_some(())
        })
        .expect("the recorder starts");
    let started = Instant::now();
    let replay = Command::new(bin("cinepilot"))
        .args(["replay", out.join("flight.mcap").to_str().unwrap()])
        .args(common)
        .args(["--topics", "actor_forecast,vehicle_state,shot"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&replay.stdout);
    assert!(replay.status.success(), "{text}");
    assert!(text.contains("skipped: 0"), "{text}");
    assert!(
        started.elapsed() > Duration::from_secs(10),
        "replayed in real time"
    );
    std::thread::sleep(Duration::from_millis(500));
    assert!(record
        .terminate(Duration::from_secs(10))
        .is_some_and(|s| s.success()));
    planner.terminate(Duration::from_secs(5));

    let original = read(&out.join("flight.mcap"), &["trajectory", "vehicle_state"]);
    let again = read(&replayed, &["trajectory", "vehicle_state"]);
    // The replay's clock: the same vehicle states (bit for bit), their origins moved by one
    // offset.
    let (orig_states, new_states) = (states(&original), states(&again));
    let offsets: Vec<i64> = new_states
        .iter()
        .filter_map(|n| {
            orig_states
                .iter()
                .find(|o| o.pos_enu_m == n.pos_enu_m && o.vel_enu_m_s == n.vel_enu_m_s)
                .map(|o| n.stamp.t_origin_ns as i64 - o.stamp.t_origin_ns as i64)
        })
        .collect();
    assert!(
        offsets.len() * 10 >= orig_states.len() * 9,
        "the replay published the recorded states: {} of {}",
        offsets.len(),
        orig_states.len()
    );
    let offset = percentile(offsets.iter().map(|&o| o as f64).collect(), 0.5) as i64;
    let (orig, new) = (trajectories(&original), trajectories(&again));
    assert!(
        new.len() * 10 >= orig.len() * 8,
        "{} plans replayed, {} recorded",
        new.len(),
        orig.len()
    );
    // Each replayed plan against the recorded plan flown at its start, over the first 2 s of the
    // horizon, after the first 3 s (the fresh planner's cold start; the recorded one was warm).
    let mut first_m = Vec::new();
    let mut path_m = Vec::new();
    let t0 = new[0].t_start_ns as i64;
    for n in new
        .iter()
        .filter(|n| n.t_start_ns as i64 - t0 > 3_000_000_000)
    {
        let t_rec = n.t_start_ns as i64 - offset;
        // The recorded plan made from the same inputs (a plan's origin is its forecast's or
        // state's, moved by the replay's offset: within 25 ms, two 100 Hz states, because under
        // load the two planners' ticks can pick neighbouring states of the same forecast),
        // nearest in time (the two planners' 5 Hz timers have their own phases); compared where
        // both are defined.
        let origin_rec = n.stamp.t_origin_ns as i64 - offset;
        let Some(o) = orig
            .iter()
            .filter(|o| (o.stamp.t_origin_ns as i64 - origin_rec).abs() < 25_000_000)
            .min_by_key(|o| (o.t_start_ns as i64 - t_rec).abs())
            .filter(|o| (o.t_start_ns as i64 - t_rec).abs() < 150_000_000)
        else {
            continue;
        };
        let mut worst: f64 = 0.0;
        let mut first = None;
        for i in 0..(2.0 / n.dt_s) as usize {
            let t = t_rec + (i as f64 * n.dt_s * 1e9) as i64;
            if let Some(p) = position_at(o, t) {
                let d = distance(&n.pos_enu_m[i], &p);
                first.get_or_insert(d);
                worst = worst.max(d);
            }
        }
        first_m.extend(first);
        path_m.push(worst);
    }
    assert!(first_m.len() >= 15, "{} plans compared", first_m.len());
    let (first_p90, path_p50, path_p90) = (
        percentile(first_m.clone(), 0.9),
        percentile(path_m.clone(), 0.5),
        percentile(path_m.clone(), 0.9),
    );
    eprintln!(
        "replayed plans vs recorded: {} compared, first point p90 {first_p90:.3} m, 2 s path max-error median {path_p50:.3} m / p90 {path_p90:.3} m",
        first_m.len()
    );
    let figures = format!(
        "first points p90 {first_p90:.3} m, 2 s paths median {path_p50:.3} m, p90 {path_p90:.3} m"
    );
    assert!(first_p90 < 0.2, "{figures}");
    assert!(path_p50 < 0.2, "{figures}");
    assert!(path_p90 < 0.5, "{figures}");
}

#[test]
fn echo_json_prints_one_object_a_line_and_says_what_it_waited_for_when_nothing_comes() {
    let _serial = one_at_a_time();
    let cfg = TestConfig::new("echo_json", "");
    let path = cfg.path.to_str().unwrap();
    let echo = Proc::spawn(
        &bin("cinepilot"),
        &[
            "echo",
            "vehicle_state",
            "--json",
            "--config",
            path,
            "--count",
            "1",
        ],
    );
    let bus = Bus::open(&cfg.domain, "echo_json_test").unwrap();
    let publisher = bus.publisher::<VehicleState>().unwrap();
    let mut msg = VehicleState::zeroed();
    msg.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
    msg.pos_enu_m = [0.1, 2.5, 1e-7];
    let line = eventually(Duration::from_secs(10), || {
        publisher.send(msg, 42).unwrap();
        echo.lines.recv_timeout(Duration::from_millis(50)).ok()
    })
    .expect("echo prints what arrives");
    let v: Value = serde_json::from_str(&line).expect("one JSON object a line");
    assert_eq!(v["topic"], "vehicle_state");
    assert_eq!(v["t_origin_ns"], 42);
    assert_eq!(v["pos_enu_m"], serde_json::json!([0.1, 2.5, 1e-7]));

    let quiet = Command::new(bin("cinepilot"))
        .args(["echo", "trajectory", "--config", path, "--timeout", "0.5"])
        .output()
        .unwrap();
    assert!(!quiet.status.success());
    let err = String::from_utf8_lossy(&quiet.stderr);
    assert!(
        err.contains("'trajectory'") && err.contains(&cfg.domain) && err.contains("0.5 s"),
        "{err}"
    );
}

#[test]
fn a_foxglove_client_on_the_bridge_gets_camera_and_plans_and_the_director_takes_its_shot() {
    let _serial = one_at_a_time();
    let cfg = TestConfig::new(
        "bridge",
        r#"
[external]
outputs = ["shot_request"]

[director]
outputs = ["shot"]
inputs.shot_request = {}
[director.params]
min_request_interval_s = 0.0
[director.params.shot]
type = "static"
params = { scale = "long", phi_rel_rad = 1.5708, theta_rel_rad = 0.35, screen_x = 0.5, screen_y = 0.5 }
"#,
    );
    let path = cfg.path.to_str().unwrap();
    let _director = Proc::spawn(&bin("cinepilot-director"), &["--config", path]);
    let view = Proc::spawn(
        &bin("cinepilot"),
        &["view", "--config", path, "--port", "0"],
    );
    let port: u16 = view
        .wait_line(Duration::from_secs(10), |l| {
            l.split("ws://127.0.0.1:")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse()
                .ok()
        })
        .expect("the bridge says where it listens");
    let echo = Proc::spawn(
        &bin("cinepilot"),
        &[
            "echo",
            "shot_request",
            "--json",
            "--config",
            path,
            "--count",
            "1",
            "--timeout",
            "30",
        ],
    );
    // The camera and the planner, played by this test.
    let bus = Bus::open(&cfg.domain, "bridge_test").unwrap();
    let frames = bus.frame_publisher(64 * 48 * 3).unwrap();
    let plans = bus.publisher::<Trajectory>().unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let client = {
        let request = r#"{"shot": {"distance_m": 9.0, "phi_rel_rad": 1.2, "theta_rel_rad": 0.4,
            "sp_x": 0.5, "sp_y": 0.5, "rate": 0.0, "transition_s": 2.0, "motion": 0,
            "actor_kind": 0}, "request_id": 77}"#;
        let url = format!("ws://127.0.0.1:{port}");
        let stop = stop.clone();
        std::thread::spawn(move || {
            let v = python(
                "foxglove_client.py",
                &[
                    &url,
                    "20",
                    request,
                    "/camera/image",
                    "/scene/trajectory",
                    "/cinepilot/trajectory",
                ],
            );
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
            v
        })
    };
    let mut seq = 0u64;
    let started = Instant::now();
    // Until the client is done (or has failed: then its thread's panic is the test's).
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && !client.is_finished() {
        assert!(
            started.elapsed() < Duration::from_secs(40),
            "the client never finished"
        );
        let mut loan = frames.loan(64 * 48 * 3).unwrap();
        loan.pixels_mut().fill((seq % 255) as u8);
        let header = shared_types::FrameHeader {
            width: 64,
            height: 48,
            stride: 64 * 3,
            pixel_format: shared_types::PixelFormat::Bgr8 as u32,
            ..Default::default()
        };
        loan.send(header).unwrap();
        let mut t = Trajectory::zeroed();
        t.n = 2;
        t.dt_s = 0.1;
        t.t_start_ns = shared_types::monotonic_ns();
        t.pos_enu_m[1] = [1.0, 2.0, 3.0];
        plans.send(t, shared_types::monotonic_ns()).unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(100));
    }
    let r = client.join().expect("the client ran");
    assert_eq!(r["server"]["name"], "cinepilot");
    assert!(r["server"]["capabilities"]
        .as_array()
        .unwrap()
        .contains(&Value::from("clientPublish")));
    for topic in [
        "/camera/image",
        "/scene/trajectory",
        "/cinepilot/trajectory",
    ] {
        assert!(r["received"][topic].as_u64().unwrap() > 0, "{topic}: {r}");
    }
    let line = echo
        .wait_line(Duration::from_secs(10), |l| Some(l.to_string()))
        .expect("the request reached the bus");
    let v: Value = serde_json::from_str(&line).unwrap();
    let req: ShotRequest = recorder::json::decode(&v).unwrap();
    assert_eq!(req.request_id, 77);
    assert_eq!(req.source, shared_types::ShotSource::Bridge as u8);
    assert_eq!(req.shot.distance_m, 9.0);
    // The director checked it and put it on `shot`, where the planner and the tracker read it.
    let shot = std::process::Command::new(bin("cinepilot"))
        .args([
            "echo",
            "shot",
            "--json",
            "--config",
            path,
            "--count",
            "1",
            "--timeout",
            "5",
        ])
        .output()
        .expect("echo runs");
    let line = String::from_utf8_lossy(&shot.stdout);
    let v: Value = serde_json::from_str(line.lines().next().unwrap_or(""))
        .unwrap_or_else(|e| panic!("{e}: {line} {}", String::from_utf8_lossy(&shot.stderr)));
    let taken: shared_types::Shot = recorder::json::decode(&v).unwrap();
    assert_eq!((taken.distance_m, taken.phi_rel_rad), (9.0, 1.2), "{v}");
    let mut view = view;
    assert!(view
        .terminate(Duration::from_secs(10))
        .is_some_and(|s| s.success()));
    let summary = view.seen.lock().unwrap().join("\n");
    assert!(summary.contains("published 1, refused 1"), "{summary}");
}

#[test]
fn a_recording_stopped_by_sigterm_is_complete_and_bad_messages_are_dropped_and_counted() {
    let _serial = one_at_a_time();
    let cfg = TestConfig::new("record_bad", "");
    let path = cfg.file("r.mcap");
    let mut record = Proc::spawn(
        &bin("cinepilot"),
        &[
            "record",
            "--config",
            cfg.path.to_str().unwrap(),
            "--topics",
            "vehicle_state",
            "--out",
            path.to_str().unwrap(),
        ],
    );
    record
        .wait_line(Duration::from_secs(10), |l| {
            l.starts_with("cinepilot record:").then_some(())
        })
        .expect("the recorder starts");
    let bus = Bus::open(&cfg.domain, "record_bad_test").unwrap();
    let publisher = bus.publisher::<VehicleState>().unwrap();
    let mut good = VehicleState::zeroed();
    good.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
    let mut bad = good;
    bad.pos_enu_m[2] = f64::NAN;
    // The recorder subscribed before it said it started: 10 good and 5 bad, interleaved.
    for i in 0..15 {
        let m = if i % 3 == 2 { bad } else { good };
        publisher.send(m, shared_types::monotonic_ns()).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(record
        .terminate(Duration::from_secs(10))
        .is_some_and(|s| s.success()));
    std::thread::sleep(Duration::from_millis(200));
    let lines = record.seen.lock().unwrap().join("\n");
    assert!(
        lines.contains("dropped as invalid: 5 vehicle_state=5"),
        "{lines}"
    );
    // The file is finished (the independent reader reads its summary) and holds every good one.
    let r = python("mcap_reader.py", &[path.to_str().unwrap()]);
    assert!(r["summary_channels"].as_u64().unwrap() >= 1, "{r}");
    let c = &r["channels"]["/cinepilot/vehicle_state"];
    assert!(c["count"].as_u64().unwrap() >= 10, "{c}");
    assert_eq!(c["log_time_back"], 0);
}

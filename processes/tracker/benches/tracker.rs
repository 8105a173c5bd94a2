//! Per-frame tracker + PD time at 640x480 on vtest.avi (KCF on the frame scaled to
//! `track_width`; detections from the default detector every 5th frame, computed outside the
//! timing). `cargo bench -p cinepilot-tracker --bench tracker`; prints p50/p90/p99/max.

/// The detector's footage reader: vtest.avi at 640x480, as its tests and benchmark read it.
#[path = "../../detector/tests/common/mod.rs"]
mod vtest;

use detector::{Detector, DetectorParams, Found};
use opencv::core::Mat;
use shared_types::{ActorKind, Detection};
use std::time::Instant;
use tracker::{gimbal_command, GimbalPd, Target, TargetTracker, TrackerParams};

fn report(name: &str, mut ms: Vec<f64>) {
    ms.sort_by(f64::total_cmp);
    let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    println!(
        "{name:<28} n={:<4} p50={:6.2} ms p90={:6.2} ms p99={:6.2} ms max={:6.2} ms  rate={:6.1} Hz",
        ms.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        ms[ms.len() - 1],
        1000.0 / mean
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    opencv::core::set_num_threads(1).unwrap();
    let mut det = Detector::new(&DetectorParams::default()).unwrap();
    let frames: Vec<(Mat, Option<Vec<Detection>>)> = vtest::vtest_frames(1, 300)
        .into_iter()
        .enumerate()
        .map(|(k, f)| {
            let dets = k.is_multiple_of(5).then(|| {
                det.detect(&f)
                    .unwrap()
                    .iter()
                    .map(Found::to_detection)
                    .collect()
            });
            (f, dets)
        })
        .collect();
    let target = Target {
        kind: ActorKind::Person,
        sp_x: 0.5,
        sp_y: 0.5,
    };
    for width in [320u32, 480, 0] {
        let params = TrackerParams {
            track_width: width,
            ..TrackerParams::default()
        };
        let mut tracker = TargetTracker::new(params.clone());
        let mut pd = GimbalPd::new(params.pd.clone());
        let mut measured = 0;
        let ms = frames
            .iter()
            .enumerate()
            .map(|(k, (f, dets))| {
                let t_ns = k as u64 * 33_333_333;
                let t = Instant::now();
                let s = tracker.step(f, t_ns, dets.as_deref(), &target).unwrap();
                gimbal_command(&mut pd, &s, t_ns);
                measured += s.measured as usize;
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        // A fast tracker that measures no box is no tracker: say how many frames it measured.
        println!(
            "  box measured on {measured} of {} frames, {:?}",
            frames.len(),
            tracker.counters()
        );
        report(&format!("kcf+pd track_width {width}"), ms);
    }
}

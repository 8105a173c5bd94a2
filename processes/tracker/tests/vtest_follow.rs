//! The tracker on real pedestrian footage, re-initialised by the default detector.

use detector::{Detector, DetectorParams, Found};
use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::videoio::{VideoCapture, CAP_ANY};
use shared_types::{track_status, ActorKind, BoxPx, Detection};
use tracker::{Target, TargetTracker, TrackerParams};

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";
/// vtest.avi is 10 frames per second.
const FRAME_NS: u64 = 100_000_000;
/// The tracker gets the detector's boxes on every 5th frame only (2 Hz), as a slow detector
/// would deliver them.
const DETECT_EVERY: usize = 5;
const MISSES_TOLERATED: usize = 3;

fn centre(b: &BoxPx) -> (f32, f32) {
    (b.x + b.w / 2.0, b.y + b.h / 2.0)
}

/// "Follows" on a frame: the track is not LOST, its centre moved less than half a box width
/// since the previous frame (no jump to another pedestrian), and its box overlaps one of the
/// detector's boxes on that very frame by IoU >= 0.3 (the detector runs on every frame for this
/// check, the tracker sees only every 5th) -- tolerating up to `MISSES_TOLERATED` frames in a
/// row without such a box (the detector misses people now and then). The run of such frames
/// must reach 100.
#[test]
fn tracker_reinitialised_by_detections_follows_one_pedestrian_for_100_frames() {
    let mut detector = Detector::new(&DetectorParams::default()).unwrap();
    assert_eq!(
        detector.backend_name(),
        "dnn",
        "{:?}",
        detector.fallback_reason()
    );
    let mut tracker = TargetTracker::new(TrackerParams::default());
    let target = Target {
        kind: ActorKind::Person,
        sp_x: 0.5,
        sp_y: 0.5,
    };
    let mut cap = VideoCapture::from_file(VTEST, CAP_ANY).unwrap();
    assert!(cap.is_opened().unwrap(), "{VTEST} missing: run .ci/setup");
    let (mut raw, mut frame) = (Mat::default(), Mat::default());
    let (mut run, mut best_run) = (0usize, 0usize);
    let mut prev: Option<BoxPx> = None;
    let mut misses = 0usize;
    let mut k = 0usize;
    while k < 400 && cap.read(&mut raw).unwrap() && !raw.empty() {
        imgproc::resize(
            &raw,
            &mut frame,
            Size::new(640, 480),
            0.0,
            0.0,
            imgproc::INTER_AREA,
        )
        .unwrap();
        let found: Vec<Found> = detector.detect(&frame).unwrap();
        let dets: Vec<Detection> = found.iter().map(Found::to_detection).collect();
        let fed = k.is_multiple_of(DETECT_EVERY).then_some(dets.as_slice());
        let s = tracker
            .step(&frame, k as u64 * FRAME_NS, fed, &target)
            .unwrap();
        let overlaps = found
            .iter()
            .map(|d| s.bbox.iou(&d.bbox))
            .fold(0.0, f32::max)
            >= 0.3;
        let continuous = prev.is_none_or(|p| {
            let ((px, py), (cx, cy)) = (centre(&p), centre(&s.bbox));
            (cx - px).hypot(cy - py) < 0.5 * p.w
        });
        // `VTEST_TRACE=1 cargo test ... -- --nocapture` shows why a run broke.
        if std::env::var_os("VTEST_TRACE").is_some() {
            eprintln!(
                "{k} st={} ov={overlaps} cont={continuous} run={run} box={:?} n={} {:?}",
                s.status,
                s.bbox,
                found.len(),
                tracker.counters()
            );
        }
        misses = if overlaps { 0 } else { misses + 1 };
        if s.status != track_status::LOST && misses <= MISSES_TOLERATED && continuous {
            run += 1;
            prev = Some(s.bbox);
        } else {
            run = 0;
            prev = (s.status != track_status::LOST).then_some(s.bbox);
        }
        best_run = best_run.max(run);
        k += 1;
    }
    assert!(k >= 300, "read only {k} frames");
    assert!(
        best_run >= 100,
        "longest run of followed frames: {best_run} (counters {:?})",
        tracker.counters()
    );
}

//! The default detector on real pedestrian footage.

mod common;

use detector::{Detector, DetectorParams};
use shared_types::{ActorKind, BoxPx};

#[test]
fn default_detector_finds_a_person_in_at_least_90_percent_of_vtest_frames() {
    let params = DetectorParams::default();
    let mut det = Detector::new(&params).unwrap();
    assert_eq!(
        det.backend_name(),
        "dnn",
        "the SSDLite model should be installed by .ci/setup: {:?}",
        det.fallback_reason()
    );
    let frames = common::vtest_frames(10, 80);
    assert!(frames.len() >= 79, "only {} frames read", frames.len());
    let mut with_person = 0;
    for f in &frames {
        let found = det.detect(f).unwrap();
        assert!(found.iter().all(|d| d.kind == ActorKind::Person));
        assert!(found
            .iter()
            .all(|d| d.bbox.w > 0.0 && d.bbox.x >= 0.0 && d.bbox.x + d.bbox.w <= 640.0));
        if !found.is_empty() {
            with_person += 1;
        }
    }
    let share = with_person as f64 / frames.len() as f64;
    assert!(
        share >= 0.9,
        "person in {with_person} of {} frames",
        frames.len()
    );
}

#[test]
fn hog_detector_finds_people_in_vtest_without_any_model_file() {
    let params: DetectorParams = toml::from_str("backend = 'hog'").unwrap();
    let mut det = Detector::new(&params).unwrap();
    assert_eq!(det.backend_name(), "hog");
    let frames = common::vtest_frames(40, 20);
    let with_person = frames
        .iter()
        .filter(|f| !det.detect(f).unwrap().is_empty())
        .count();
    assert!(
        with_person * 2 >= frames.len(),
        "HOG found people in {with_person} of {}",
        frames.len()
    );
}

/// Per configuration: people found (of the reference) and boxes matching no reference person.
struct Found {
    hits: usize,
    extra: usize,
}

#[test]
fn tiles_find_the_people_of_a_wide_view_that_the_whole_frame_is_too_coarse_for() {
    let mut single = Detector::new(&DetectorParams::default()).unwrap();
    assert_eq!(
        single.backend_name(),
        "dnn",
        "{:?}",
        single.fallback_reason()
    );
    let configs = [
        "",
        "[tiles]\ncols = 2\nrows = 2",
        "[tiles]\ncols = 2\nrows = 2\nwhole_frame = false",
    ];
    let mut detectors: Vec<Detector> = configs
        .iter()
        .map(|c| {
            let p: DetectorParams = toml::from_str(c).unwrap();
            p.validate().unwrap();
            Detector::new(&p).unwrap()
        })
        .collect();
    let mut found: Vec<Found> = configs
        .iter()
        .map(|_| Found { hits: 0, extra: 0 })
        .collect();
    let frames = common::vtest_frames(15, 48);
    let mut reference = 0;
    for group in frames.chunks_exact(4) {
        // The people each frame shows on its own, placed in the mosaic: the reference.
        let mut truth = Vec::new();
        for (i, f) in group.iter().enumerate() {
            let (dx, dy) = (640.0 * (i % 2) as f32, 480.0 * (i / 2) as f32);
            truth.extend(single.detect(f).unwrap().into_iter().map(|d| BoxPx {
                x: d.bbox.x + dx,
                y: d.bbox.y + dy,
                ..d.bbox
            }));
        }
        reference += truth.len();
        let m = common::mosaic(group);
        for (det, score) in detectors.iter_mut().zip(&mut found) {
            let boxes = det.detect(&m).unwrap();
            score.hits += truth
                .iter()
                .filter(|t| boxes.iter().any(|f| t.iou(&f.bbox) >= 0.5))
                .count();
            score.extra += boxes
                .iter()
                .filter(|f| !truth.iter().any(|b| b.iou(&f.bbox) >= 0.5))
                .count();
        }
    }
    let share = |n: usize| n as f64 / reference.max(1) as f64;
    for (c, f) in configs.iter().zip(&found) {
        eprintln!(
            "{reference} people, {:?}: {:.0} % found, {} boxes matching none",
            if c.is_empty() { "whole frame" } else { c },
            100.0 * share(f.hits),
            f.extra
        );
    }
    assert!(reference >= 50, "only {reference} reference people");
    let (whole, tiled, tiles_only) = (&found[0], &found[1], &found[2]);
    assert!(
        share(tiled.hits) >= 0.65,
        "tiles and whole frame: {}",
        tiled.hits
    );
    assert!(
        share(tiles_only.hits) >= 0.65,
        "tiles only: {}",
        tiles_only.hits
    );
    assert!(
        share(tiles_only.hits) >= share(whole.hits) + 0.3,
        "tiles {}, whole frame {} of {reference}",
        tiles_only.hits,
        whole.hits
    );
    assert!(
        share(tiles_only.extra) <= 0.3,
        "tiles only: {} boxes matching no one",
        tiles_only.extra
    );
}

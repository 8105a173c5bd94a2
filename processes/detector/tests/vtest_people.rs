//! The default detector on real pedestrian footage.

mod common;

use cinepilot_detector::{Detector, DetectorParams};
use shared_types::ActorKind;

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

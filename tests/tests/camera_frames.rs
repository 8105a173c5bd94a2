//! The camera writes decoded video straight into shared memory; another process reads the
//! same pixels in place.

use harness::Bus;
use opencv::prelude::*;
use opencv::videoio::{VideoCapture, CAP_ANY};
use std::time::Duration;
use system_tests::*;

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

/// Decodes frame `index` of the video and resizes it as the camera does.
fn reference_frame(index: u64, w: i32, h: i32) -> Vec<u8> {
    let mut cap = VideoCapture::from_file(VTEST, CAP_ANY).unwrap();
    let mut img = opencv::core::Mat::default();
    for _ in 0..=index {
        assert!(cap.read(&mut img).unwrap(), "frame {index} exists");
    }
    let mut out = opencv::core::Mat::default();
    opencv::imgproc::resize(
        &img,
        &mut out,
        opencv::core::Size::new(w, h),
        0.0,
        0.0,
        opencv::imgproc::INTER_AREA,
    )
    .unwrap();
    out.data_bytes().unwrap().to_vec()
}

#[test]
fn camera_frame_is_read_in_place_with_the_decoded_video_pixels() {
    assert!(
        std::path::Path::new(VTEST).exists(),
        "{VTEST} missing: install Debian's opencv-doc (.ci/run does)"
    );
    let cfg = TestConfig::new(
        "camera",
        &format!("[frames]\nwidth = 320\nheight = 240\n\n[camera]\noutputs = [\"frames\"]\nrate_hz = 30.0\n[camera.params.source]\nkind = \"file\"\npath = \"{VTEST}\"\n"),
    );
    let bus = Bus::open(&cfg.domain, "camera_test").unwrap();
    let frames = bus.frame_subscriber(2).unwrap();
    let _camera = Proc::spawn(
        &bin("cinepilot-camera"),
        &["--config", cfg.path.to_str().unwrap()],
    );

    let mut checked = 0;
    let mut seen = Vec::new();
    let done = eventually(Duration::from_secs(20), || {
        if let Some(frame) = frames.take_latest() {
            let h = *frame.header();
            assert_eq!((h.width, h.height, h.stride), (320, 240, 960));
            assert!(h.stamp.t_origin_ns > 0 && h.stamp.t_publish_ns >= h.stamp.t_origin_ns);
            seen.push(h.source_index);
            if checked < 3 && h.source_index < 40 {
                let want = reference_frame(h.source_index, 320, 240);
                let got = frame.pixels();
                assert_eq!(got.len(), want.len());
                let differing = got
                    .iter()
                    .zip(&want)
                    .filter(|(a, b)| a.abs_diff(**b) > 1)
                    .count();
                assert_eq!(
                    differing, 0,
                    "frame {} pixels match the decoded video",
                    h.source_index
                );
                checked += 1;
            }
        }
        (checked >= 3).then_some(())
    });
    assert!(
        done.is_some(),
        "checked {checked} frames; saw source frames {seen:?}"
    );
}

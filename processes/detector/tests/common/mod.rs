//! Shared by the detector's tests: the sample footage, read as the camera publishes it.

use opencv::core::{Mat, Size};
use opencv::imgproc;
use opencv::prelude::*;
use opencv::videoio::{VideoCapture, CAP_ANY};

pub const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

/// Every `step`-th frame of vtest.avi (first `max` of them), resized to 640x480 like the
/// sim profile's camera.
pub fn vtest_frames(step: usize, max: usize) -> Vec<Mat> {
    let mut cap = VideoCapture::from_file(VTEST, CAP_ANY).expect("open vtest.avi");
    assert!(cap.is_opened().unwrap(), "{VTEST} missing: run .ci/setup");
    let mut out = Vec::new();
    let mut frame = Mat::default();
    let mut i = 0usize;
    while out.len() < max && cap.read(&mut frame).unwrap() && !frame.empty() {
        if i.is_multiple_of(step) {
            let mut small = Mat::default();
            imgproc::resize(
                &frame,
                &mut small,
                Size::new(640, 480),
                0.0,
                0.0,
                imgproc::INTER_AREA,
            )
            .unwrap();
            out.push(small);
        }
        i += 1;
    }
    out
}

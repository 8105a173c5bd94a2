//! Shared by the detector's tests: the sample footage, read as the camera publishes it.
#![allow(dead_code)] // each test and bench that includes it uses part of it

use opencv::core::{Mat, Rect, Scalar, Size, CV_8UC3};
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

/// Four vtest frames side by side and one above the other (1280 x 960): a wide view of a busy
/// plaza, each person half as large on the network's input as in one frame.
pub fn mosaic(frames: &[Mat]) -> Mat {
    let mut m = Mat::new_rows_cols_with_default(960, 1280, CV_8UC3, Scalar::all(0.0)).unwrap();
    for (i, f) in frames.iter().take(4).enumerate() {
        let r = Rect::new(640 * (i as i32 % 2), 480 * (i as i32 / 2), 640, 480);
        let mut dst = Mat::roi_mut(&mut m, r).unwrap();
        f.copy_to(&mut dst).unwrap();
    }
    m
}

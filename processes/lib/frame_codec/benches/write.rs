//! What the camera does between stamping a frame and publishing it: fitting the decoded image
//! into the frame's geometry, written straight into the destination buffer (here a plain
//! buffer of the loan's size; the loan itself is a pointer bump). On one core (OpenCV's pool
//! set to one thread, as the camera on the drone's busy cores effectively gets).
//!
//! Cases: OpenCV's sample footage (vtest.avi, 768 x 576, when opencv-doc is installed; the
//! same size of noise otherwise) into 640 x 480 BGR, a 1920 x 1080 image letterboxed into it,
//! a 640 x 480 image copied, and 768 x 576 into 640 x 480 grey.

use criterion::{criterion_group, criterion_main, Criterion};
use frame_codec::{write_fitted, Fit, FrameGeometry};
use opencv::core::{Mat, Scalar, CV_8UC3};
use opencv::prelude::*;
use shared_types::PixelFormat;

const VTEST: &str = "/usr/share/doc/opencv-doc/examples/data/vtest.avi";

/// The 100th frame of vtest.avi, or noise of its size when it is not installed.
fn footage() -> Mat {
    if let Ok(mut cap) = opencv::videoio::VideoCapture::from_file(VTEST, opencv::videoio::CAP_ANY) {
        let mut frame = Mat::default();
        for _ in 0..100 {
            if !cap.read(&mut frame).unwrap_or(false) {
                break;
            }
        }
        if !frame.empty() {
            return frame;
        }
    }
    eprintln!("{VTEST} not found: noise of its size instead");
    noise(768, 576)
}

fn noise(w: i32, h: i32) -> Mat {
    let mut m = Mat::new_rows_cols_with_default(h, w, CV_8UC3, Scalar::all(0.0)).unwrap();
    opencv::core::randu(&mut m, &Scalar::all(0.0), &Scalar::all(255.0)).unwrap();
    m
}

fn bench(c: &mut Criterion) {
    opencv::core::set_num_threads(1).unwrap();
    let bgr = FrameGeometry {
        width: 640,
        height: 480,
        format: PixelFormat::Bgr8,
    };
    let grey = FrameGeometry {
        format: PixelFormat::Mono8,
        ..bgr
    };
    let mut dst = vec![0u8; bgr.bytes()];
    let vtest = footage();
    let wide = noise(1920, 1080);
    let same = noise(640, 480);
    let mut g = c.benchmark_group("write_fitted");
    g.bench_function("768x576 to 640x480 bgr", |b| {
        b.iter(|| write_fitted(&vtest, bgr, Fit::Letterbox, &mut dst).unwrap())
    });
    g.bench_function("1920x1080 letterboxed to 640x480 bgr", |b| {
        b.iter(|| write_fitted(&wide, bgr, Fit::Letterbox, &mut dst).unwrap())
    });
    g.bench_function("640x480 copied", |b| {
        b.iter(|| write_fitted(&same, bgr, Fit::Letterbox, &mut dst).unwrap())
    });
    g.bench_function("768x576 to 640x480 grey", |b| {
        b.iter(|| write_fitted(&vtest, grey, Fit::Letterbox, &mut dst).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! Per-frame detection time at 640x480 on vtest.avi, default model (one thread) and HOG.
//! `cargo bench -p cinepilot-detector --bench detector`; prints p50/p90/p99/max and the rate of
//! the wall time, and the p50 of the thread's CPU time (the compute alone, without the waits a
//! loaded machine adds).

#[path = "../tests/common/mod.rs"]
mod common;
#[path = "../../camera/benches/support/cpu_time.rs"]
mod cpu_time;

use cpu_time::thread_cpu_ms;
use detector::{Detector, DetectorParams};
use opencv::core::Mat;
use std::time::Instant;

fn report(name: &str, mut ms: Vec<f64>, mut cpu: Vec<f64>) {
    cpu.sort_by(f64::total_cmp);
    ms.sort_by(f64::total_cmp);
    let q = |p: f64| ms[((ms.len() - 1) as f64 * p).round() as usize];
    let mean = ms.iter().sum::<f64>() / ms.len() as f64;
    println!(
        "{name:<28} n={:<4} p50={:6.2} ms p90={:6.2} ms p99={:6.2} ms max={:6.2} ms  rate={:5.1} Hz  cpu p50={:6.2} ms",
        ms.len(),
        q(0.5),
        q(0.9),
        q(0.99),
        ms[ms.len() - 1],
        1000.0 / mean,
        cpu[cpu.len() / 2]
    );
}

fn bench(name: &str, toml_params: &str, frames: &[Mat]) {
    let params: DetectorParams = toml::from_str(toml_params).unwrap();
    let mut det = Detector::new(&params).unwrap();
    assert!(
        det.fallback_reason().is_none(),
        "{:?}",
        det.fallback_reason()
    );
    for f in frames.iter().take(5) {
        det.detect(f).unwrap();
    }
    let (ms, cpu) = frames
        .iter()
        .map(|f| {
            let (t, c) = (Instant::now(), thread_cpu_ms());
            det.detect(f).unwrap();
            (t.elapsed().as_secs_f64() * 1e3, thread_cpu_ms() - c)
        })
        .unzip();
    report(name, ms, cpu);
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let frames = common::vtest_frames(1, 200);
    bench("ssdlite 1 thread 640x480", "", &frames);
    // A wide view: four frames in a 1280x960 mosaic, people half as large on the input.
    let wide: Vec<Mat> = frames.chunks_exact(4).map(common::mosaic).collect();
    bench("ssdlite 1280x960 whole frame", "", &wide);
    bench(
        "ssdlite 1280x960 2x2 tiles",
        "[tiles]\ncols = 2\nrows = 2\nwhole_frame = false",
        &wide,
    );
    bench(
        "ssdlite 1280x960 2x2 tiles + whole",
        "[tiles]\ncols = 2\nrows = 2",
        &wide,
    );
    bench("hog 1 thread 640x480", "backend = 'hog'", &frames[..60]);
    bench(
        "hog downscale 2 640x480",
        "backend = 'hog'\n[hog]\ndownscale = 2.0",
        &frames,
    );
}

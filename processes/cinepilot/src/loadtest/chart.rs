//! `loadtest.png`: quiet against loaded per stage, as bars: on the left each stage's p99 (its
//! cycle time, and capture -> gimbal command end to end, `cap->gimbal`), on the right each
//! process's deadline misses. The two runs side by side show which stage the load reached.

use std::path::Path;

use plotters::prelude::*;

use super::verdict::{Phase, GIMBAL_SERIES};

const QUIET: RGBColor = RGBColor(70, 130, 200);
const LOADED: RGBColor = RGBColor(210, 80, 50);

/// One group of bars: its label and the quiet and loaded values.
type Bars = Vec<(String, f64, f64)>;

pub fn draw(quiet: &Phase, loaded: &Phase, path: &Path) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut processes: Vec<&str> = Vec::new();
    for l in quiet.latency.iter().chain(&loaded.latency) {
        if !processes.contains(&l.process.as_str()) {
            processes.push(&l.process);
        }
    }
    processes.sort();
    let p99_ms = |p: &Phase, process: &str, series: &str| {
        p.latency
            .iter()
            .find(|l| l.process == process && l.series == series)
            .map_or(0.0, |l| l.p99_us as f64 / 1e3)
    };
    let mut p99: Bars = processes
        .iter()
        .filter(|n| {
            quiet
                .latency
                .iter()
                .any(|l| l.process == **n && l.series == "cycle")
        })
        .map(|n| {
            (
                n.to_string(),
                p99_ms(quiet, n, "cycle"),
                p99_ms(loaded, n, "cycle"),
            )
        })
        .collect();
    let (gp, gs) = GIMBAL_SERIES;
    p99.push((
        "cap->gimbal".into(),
        p99_ms(quiet, gp, gs),
        p99_ms(loaded, gp, gs),
    ));
    let misses: Bars = processes
        .iter()
        .map(|n| {
            (
                n.to_string(),
                quiet.misses(n) as f64,
                loaded.misses(n) as f64,
            )
        })
        .collect();
    let root = BitMapBackend::new(path, (1500, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (left, right) = root.split_horizontally(800);
    panel(&left, "p99 cycle time per stage, ms", &p99).map_err(|e| err(&e))?;
    panel(&right, "deadline misses per process", &misses).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    bars: &Bars,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let top = bars
        .iter()
        .map(|(_, q, l)| q.max(*l))
        .fold(0.0, f64::max)
        .max(1.0)
        * 1.15;
    let n = bars.len().max(1);
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("{title}: quiet (blue) vs loaded (red)"),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top)?;
    let labels: Vec<String> = bars.iter().map(|(l, _, _)| l.clone()).collect();
    chart
        .configure_mesh()
        .x_labels(n)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_label_style(("sans-serif", 12))
        .disable_x_mesh()
        .draw()?;
    for (i, (_, q, l)) in bars.iter().enumerate() {
        let x = i as f64;
        chart.draw_series([
            Rectangle::new([(x - 0.38, 0.0), (x - 0.02, *q)], QUIET.filled()),
            Rectangle::new([(x + 0.02, 0.0), (x + 0.38, *l)], LOADED.filled()),
        ])?;
    }
    Ok(())
}

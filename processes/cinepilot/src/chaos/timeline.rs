//! `chaos.png`: what happened to each process over the flight, one row per process: each
//! SIGKILL (red cross), each SIGSTOP held (orange bar), each kill of a hung process by the
//! watchdog (purple cross), each return (READY, green dot); below them the vehicle's OFFBOARD
//! row (grey where the link was not in control) and the plans row (a tick per trajectory).

use std::path::Path;

use plotters::prelude::*;

use crate::fly::record::flight_s;
use crate::fly::run::Flight;
use supervisor::EventKind;

const KILL: RGBColor = RGBColor(200, 30, 30);
const STOP: RGBColor = RGBColor(240, 150, 30);
const HANG: RGBColor = RGBColor(130, 40, 170);
const READY: RGBColor = RGBColor(30, 150, 60);
const LOST: RGBColor = RGBColor(170, 170, 170);

pub fn draw(flight: &Flight, path: &Path) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let mut names: Vec<&str> = Vec::new();
    for e in &flight.outcome.events {
        if !names.contains(&e.process) {
            names.push(e.process);
        }
    }
    let rows = names.len() + 2;
    // Rows from the bottom: 1 plans, 2 OFFBOARD, 3.. the processes.
    let row = |name: &str| names.iter().position(|n| *n == name).unwrap_or(0) as f64 + 3.0;
    let t_end = flight.report.duration_s.max(1.0);
    let root = BitMapBackend::new(path, (1400, 120 + 40 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "chaos: faults and returns per process, OFFBOARD control, plans",
            ("sans-serif", 22),
        )
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(110)
        .build_cartesian_2d(0.0..t_end, 0.0..rows as f64 + 0.5)
        .map_err(|e| err(&e))?;
    let labels: Vec<String> = ["plans", "OFFBOARD"]
        .iter()
        .map(|s| s.to_string())
        .chain(names.iter().map(|s| s.to_string()))
        .collect();
    chart
        .configure_mesh()
        .x_desc("flight time, s")
        .y_labels(rows + 1)
        .y_label_formatter(&|y| {
            // Row k (1-based) is labels[k - 1]; between rows, nothing.
            let on_row = (*y - y.round()).abs() < 1e-6 && *y >= 1.0;
            on_row
                .then(|| labels.get(y.round() as usize - 1).cloned())
                .flatten()
                .unwrap_or_default()
        })
        .disable_y_mesh()
        .draw()
        .map_err(|e| err(&e))?;
    // OFFBOARD lost: grey spans on row 2 (index 1).
    let truth = &flight.recording.truth;
    let lost = truth
        .windows(2)
        .filter(|w| w[0].1.offboard == 0)
        .map(|w| Rectangle::new([(w[0].0, 1.7), (w[1].0, 2.3)], LOST.filled()));
    chart.draw_series(lost).map_err(|e| err(&e))?;
    let plans = flight.recording.plans.iter().filter(|p| !p.hold).map(|p| {
        PathElement::new(
            vec![(p.received_s, 0.75), (p.received_s, 1.25)],
            BLUE.stroke_width(1),
        )
    });
    chart.draw_series(plans).map_err(|e| err(&e))?;
    for e in &flight.outcome.events {
        let t = flight_s(flight.started, e.at);
        let y = row(e.process);
        match &e.kind {
            EventKind::Injected { signal: "SIGKILL" } => {
                chart
                    .draw_series([Cross::new((t, y), 7, KILL.stroke_width(3))])
                    .map_err(|e| err(&e))?;
            }
            EventKind::Ended { hung: true, .. } => {
                chart
                    .draw_series([Cross::new((t, y), 7, HANG.stroke_width(3))])
                    .map_err(|e| err(&e))?;
            }
            EventKind::Ready => {
                chart
                    .draw_series([Circle::new((t, y), 4, READY.filled())])
                    .map_err(|e| err(&e))?;
            }
            _ => {}
        }
    }
    for (f, at) in flight.report.faults.iter().zip(&flight.injected_at_s) {
        let (Some(at), crate::fly::args::FaultAction::Sigstop { held_s }) = (at, f.fault.action)
        else {
            continue;
        };
        let end = f.ended_s.unwrap_or(at + held_s);
        let y = row(&f.fault.process);
        chart
            .draw_series([Rectangle::new(
                [(*at, y - 0.25), (end, y + 0.25)],
                STOP.filled(),
            )])
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}

//! PNG figures: a top and a side view of one world per level with both planned (or flown)
//! paths, like the paper's figure 6, and the visibility of every cell as a bar chart.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::EvalError;
use crate::flight::CostSetting;
use crate::metrics::PathSample;
use crate::{Showcase, Table1Outcome};

const WIDTH: u32 = 1000;
const HEIGHT: u32 = 800;
const ACTOR: RGBColor = RGBColor(128, 0, 160);
const IDEAL: RGBColor = RGBColor(30, 90, 220);
const OBSTACLE_FILL: RGBColor = RGBColor(190, 190, 190);

/// Legend text for a setting. Plotters' TrueType rasteriser draws 'J' and 'j' (glyphs that
/// reach left of their origin) as a comma, so figure text avoids them.
fn setting_legend(setting: CostSetting) -> &'static str {
    match setting {
        CostSetting::OcclusionAndObstacle => "occlusion + obstacle costs",
        CostSetting::ObstacleOnly => "obstacle cost alone",
    }
}

fn setting_color(setting: CostSetting) -> RGBColor {
    match setting {
        CostSetting::OcclusionAndObstacle => RGBColor(220, 30, 30),
        CostSetting::ObstacleOnly => RGBColor(20, 160, 60),
    }
}

/// Writes the views of every showcase world and the visibility chart.
pub fn write_all(outcome: &Table1Outcome, dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mode = outcome.options.mode.label();
    let mut written = Vec::new();
    for showcase in &outcome.showcases {
        for view in [View::Top, View::Side] {
            let path = dir.join(format!(
                "{mode}_spheres{}_{}.png",
                showcase.world.spheres,
                view.name()
            ));
            draw_world(showcase, view, mode, &path).map_err(|message| EvalError::Figure {
                path: path.clone(),
                message,
            })?;
            written.push(path);
        }
    }
    let path = dir.join(format!("{mode}_visibility.png"));
    draw_visibility(outcome, &path).map_err(|message| EvalError::Figure {
        path: path.clone(),
        message,
    })?;
    written.push(path);
    Ok(written)
}

/// A projection of the world onto a plane, orthographic so spheres stay circles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum View {
    /// x east, y north.
    Top,
    /// Horizontal: along the actor's overall direction of travel; vertical: z.
    Side,
}

impl View {
    fn name(self) -> &'static str {
        match self {
            View::Top => "top",
            View::Side => "side",
        }
    }

    fn axes(self) -> (&'static str, &'static str) {
        match self {
            View::Top => ("x (east), m", "y (north), m"),
            View::Side => ("along the actor's travel, m", "z, m"),
        }
    }
}

type Projection = Box<dyn Fn(&Vector3<f64>) -> (f64, f64)>;

fn projection(view: View, showcase: &Showcase) -> Projection {
    match view {
        View::Top => Box::new(|p: &Vector3<f64>| (p.x, p.y)),
        View::Side => {
            let actor = &showcase.world.actor;
            let travel = actor.position_at(showcase.world.duration_s) - actor.start;
            let u = if travel.xy().norm() > 1e-6 {
                travel.xy().normalize()
            } else {
                nalgebra::Vector2::new(actor.heading_rad.cos(), actor.heading_rad.sin())
            };
            let origin = actor.start;
            Box::new(move |p: &Vector3<f64>| ((p - origin).xy().dot(&u), p.z))
        }
    }
}

fn to_message(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn draw_world(showcase: &Showcase, view: View, mode: &str, path: &Path) -> Result<(), String> {
    let project = projection(view, showcase);
    let world = &showcase.world;
    let first = &showcase.flights[0].1;
    let lines: Vec<(f64, f64)> = first
        .iter()
        .flat_map(|s| [s.actor, s.ideal])
        .chain(
            showcase
                .flights
                .iter()
                .flat_map(|(_, f)| f.iter().map(|s| s.drone)),
        )
        .map(|p| project(&p))
        .collect();
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for &(x, y) in &lines {
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    // Spheres near the paths are worth showing; the range is the paths' box plus 4 m.
    let (lo, hi) = ((lo.0 - 4.0, lo.1 - 4.0), (hi.0 + 4.0, hi.1 + 4.0));
    let (x_range, y_range) = equal_aspect(lo, hi, (WIDTH - 80) as f64 / (HEIGHT - 110) as f64);

    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(to_message)?;
    let caption = format!(
        "{} spheres, configuration {} ({} view, {} mode)",
        world.spheres,
        world.index,
        view.name(),
        mode
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(to_message)?;
    let (x_desc, y_desc) = view.axes();
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(to_message)?;

    for s in &world.obstacles {
        let (cx, cy) = project(&s.center);
        let outline: Vec<(f64, f64)> = (0..64)
            .map(|k| {
                let a = k as f64 / 64.0 * std::f64::consts::TAU;
                (cx + s.radius * a.cos(), cy + s.radius * a.sin())
            })
            .collect();
        chart
            .draw_series([Polygon::new(
                outline.clone(),
                OBSTACLE_FILL.mix(0.6).filled(),
            )])
            .map_err(to_message)?;
        let mut closed = outline;
        closed.push(closed[0]);
        chart
            .draw_series(LineSeries::new(closed, BLACK.mix(0.5)))
            .map_err(to_message)?;
    }
    if view == View::Side {
        chart
            .draw_series(LineSeries::new(
                [(x_range.0, 0.0), (x_range.1, 0.0)],
                RGBColor(120, 80, 40).stroke_width(2),
            ))
            .map_err(to_message)?
            .label("ground (not an obstacle)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RGBColor(120, 80, 40)));
    }

    let series = |samples: &[PathSample],
                  pick: fn(&PathSample) -> Vector3<f64>|
     -> Vec<(f64, f64)> { samples.iter().map(|s| project(&pick(s))).collect() };
    chart
        .draw_series(LineSeries::new(
            series(first, |s| s.actor),
            ACTOR.stroke_width(3),
        ))
        .map_err(to_message)?
        .label("actor")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], ACTOR.stroke_width(3)));
    chart
        .draw_series(DashedLineSeries::new(
            series(first, |s| s.ideal),
            8,
            5,
            IDEAL.stroke_width(2),
        ))
        .map_err(to_message)?
        .label("ideal shot path ξ_shot")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], IDEAL.stroke_width(2)));
    for (setting, samples) in &showcase.flights {
        let color = setting_color(*setting);
        chart
            .draw_series(LineSeries::new(
                series(samples, |s| s.drone),
                color.stroke_width(2),
            ))
            .map_err(to_message)?
            .label(format!("drone, {}", setting_legend(*setting)))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    let start = project(&world.drone_start);
    chart
        .draw_series([Circle::new(start, 5, BLACK.filled())])
        .map_err(to_message)?
        .label("drone start")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(to_message)?;
    root.present().map_err(to_message)
}

/// Grows the shorter side of the box `lo`..`hi` so one metre is as long on both axes of a plot
/// area `aspect` (width / height) wide. Sides shorter than 1 m count as 1 m.
pub fn equal_aspect(lo: (f64, f64), hi: (f64, f64), aspect: f64) -> ((f64, f64), (f64, f64)) {
    let (w, h) = ((hi.0 - lo.0).max(1.0), (hi.1 - lo.1).max(1.0));
    let (cx, cy) = (0.5 * (lo.0 + hi.0), 0.5 * (lo.1 + hi.1));
    let (w, h) = if w / h > aspect {
        (w, w / aspect)
    } else {
        (h * aspect, h)
    };
    ((cx - 0.5 * w, cx + 0.5 * w), (cy - 0.5 * h, cy + 0.5 * h))
}

fn draw_visibility(outcome: &Table1Outcome, path: &Path) -> Result<(), String> {
    let table = &outcome.table;
    let levels = &table.levels;
    let root: DrawingArea<BitMapBackend, Shift> =
        BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(to_message)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Actor visibility, mean ± sd over {} configurations ({} mode)",
                outcome.options.configs,
                outcome.options.mode.label()
            ),
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(-0.5f64..(levels.len() as f64 - 0.5), 0.0f64..105.0)
        .map_err(to_message)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2 * levels.len() + 1)
        .x_label_formatter(&|x| {
            let i = x.round();
            if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < levels.len() {
                format!("{} spheres", levels[i as usize])
            } else {
                String::new()
            }
        })
        .y_desc("actor visible, % of the time")
        .draw()
        .map_err(to_message)?;
    for (k, setting) in CostSetting::ALL.into_iter().enumerate() {
        let color = setting_color(setting);
        let offset = if k == 0 { -0.2 } else { 0.2 };
        let cells: Vec<(f64, f64, f64)> = levels
            .iter()
            .enumerate()
            .filter_map(|(i, &l)| {
                table.cell(l, setting).map(|c| {
                    (
                        i as f64 + offset,
                        c.visibility_pct.mean,
                        c.visibility_pct.sd,
                    )
                })
            })
            .collect();
        chart
            .draw_series(cells.iter().map(|&(x, mean, _)| {
                Rectangle::new([(x - 0.17, 0.0), (x + 0.17, mean)], color.mix(0.8).filled())
            }))
            .map_err(to_message)?
            .label(setting_legend(setting))
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], color.filled()));
        chart
            .draw_series(cells.iter().map(|&(x, mean, sd)| {
                ErrorBar::new_vertical(
                    x,
                    (mean - sd).max(0.0),
                    mean,
                    (mean + sd).min(100.0),
                    BLACK,
                    10,
                )
            }))
            .map_err(to_message)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(to_message)?;
    root.present().map_err(to_message)
}

//! The figures of a simulated flight (`cinepilot sim`): `top.png` and `side.png` (obstacles and
//! terrain, the actor's path, its forecasts, the ideal shot path, the planned and the flown
//! path) and `timeline.png` (the distance to the ideal shot, the clearance and the actor's
//! visibility over time, from the same metrics as the report, with the shot changes marked).

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use plotters::prelude::*;
use world::WorldMap;

use super::{
    chart, draw_view, legend, legend_line, to_message, Background, DronePath, Projection,
    SideGround, View, ViewFigure, DRONE, FORECAST, HIDDEN, IDEAL, PLANNED,
};
use crate::error::EvalError;
use crate::metrics::{actor_visible, clearance_m, PathSample};

/// [s] of flight between the forecasts and between the plans drawn in the views.
const DRAWN_EVERY_S: f64 = 5.0;
/// The shot changes on the timeline.
const SHOT_CHANGE: RGBColor = RGBColor(120, 40, 160);
/// [m] the timeline's clearance is capped here (it is infinite in an empty world).
const CLEARANCE_CAP_M: f64 = 30.0;

/// A trajectory the planner sent (not a hold).
pub struct PlanLine<'a> {
    /// [s] flight time it arrived.
    pub received_s: f64,
    pub points_enu_m: &'a [[f64; 3]],
}

/// What a flight's figures show.
pub struct FlightFigures<'a> {
    /// The scenario's name (the views' caption).
    pub name: &'a str,
    pub world: &'a WorldMap,
    /// The truth, with the ideal shot position at each sample.
    pub samples: &'a [PathSample],
    /// [m] the actor's ground point at each sample: its drawn path.
    pub actor_ground_m: &'a [Vector3<f64>],
    /// [rad] the actor's first heading (ENU yaw): the side view's axis if it hardly moved.
    pub actor_heading_rad: f64,
    /// In order of arrival.
    pub plans: &'a [PlanLine<'a>],
    /// One forecast every [`DRAWN_EVERY_S`], its positions every second.
    pub forecasts: &'a [Vec<[f64; 3]>],
    pub drone_radius_m: f64,
    /// [s] flight time of each shot change after the first shot, with its blend time: marked
    /// on the timeline.
    pub shot_changes: &'a [(f64, f64)],
}

/// Writes `top.png`, `side.png` and `timeline.png` into `out` (nothing without samples).
pub fn write(out: &Path, f: &FlightFigures) -> Result<Vec<PathBuf>, EvalError> {
    let (Some(first), Some(last)) = (f.actor_ground_m.first(), f.actor_ground_m.last()) else {
        return Ok(Vec::new());
    };
    let figure_error = |path: &Path| {
        let path = path.to_path_buf();
        move |message| EvalError::Figure { path, message }
    };
    let mut written = Vec::new();
    for view in View::BOTH {
        let path = out.join(format!("{}.png", view.name()));
        let projection = Projection::new(view, *first, *last, f.actor_heading_rad);
        draw_view(&flight_view(f, view, projection), &path).map_err(figure_error(&path))?;
        written.push(path);
    }
    let path = out.join("timeline.png");
    draw_timeline(f, &path).map_err(figure_error(&path))?;
    written.push(path);
    Ok(written)
}

fn flight_view<'a>(f: &FlightFigures<'a>, view: View, projection: Projection) -> ViewFigure<'a> {
    let points = |p: &[[f64; 3]]| p.iter().map(|&q| Vector3::from(q)).collect::<Vec<_>>();
    let mut next = 0.0;
    let plans = f
        .plans
        .iter()
        .filter(|p| {
            let due = p.received_s >= next;
            if due {
                next = p.received_s + DRAWN_EVERY_S;
            }
            due
        })
        .map(|p| points(p.points_enu_m))
        .collect();
    let flown: Vec<Vector3<f64>> = f.samples.iter().map(|s| s.drone_m).collect();
    ViewFigure {
        caption: format!("{} ({} view)", f.name, view.name()),
        size_px: (1200, if view == View::Top { 900 } else { 600 }),
        margin_m: 6.0,
        projection,
        world: f.world,
        ground: SideGround::UnderActor,
        background: vec![
            Background {
                label: "actor forecasts (every 5 s)",
                colour: FORECAST,
                alpha: 0.7,
                lines: f.forecasts.iter().map(|l| points(l)).collect(),
            },
            Background {
                label: "planned trajectories (every 5 s)",
                colour: PLANNED,
                alpha: 0.8,
                lines: plans,
            },
        ],
        actor: f.actor_ground_m.to_vec(),
        ideal_label: "ideal shot path",
        ideal: f.samples.iter().map(|s| s.ideal_m).collect(),
        start_m: flown[0],
        drones: vec![DronePath {
            label: "flown path".into(),
            colour: DRONE,
            points: flown,
        }],
    }
}

fn draw_timeline(f: &FlightFigures, path: &Path) -> Result<(), String> {
    let samples = f.samples;
    let t_end = samples.last().map_or(1.0, |s| s.t_s).max(1.0);
    let dist: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| (s.t_s, s.shot_distance_m()))
        .collect();
    let clearance: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| (s.t_s, clearance_m(f.world, &s.drone_m).min(CLEARANCE_CAP_M)))
        .collect();
    let hidden: Vec<f64> = samples
        .iter()
        .filter(|s| !actor_visible(f.world, &s.drone_m, &s.actor_centre_m))
        .map(|s| s.t_s)
        .collect();
    let y_max = dist
        .iter()
        .chain(&clearance)
        .map(|p| p.1)
        .fold(5.0, f64::max)
        .min(CLEARANCE_CAP_M)
        + 1.0;
    let caption = "distance to the ideal shot, clearance and visibility";
    let range = ((0.0, t_end), (0.0, y_max));
    chart(
        path,
        (1200, 500),
        caption,
        super::CHART_CAPTION_PX,
        range,
        |chart| {
            chart
                .configure_mesh()
                .x_desc("flight time, s")
                .y_desc("m")
                .draw()
                .map_err(to_message)?;
            let dt = if samples.len() > 1 {
                t_end / samples.len() as f64
            } else {
                0.1
            };
            chart
                .draw_series(
                    hidden
                        .iter()
                        .map(|&t| Rectangle::new([(t, 0.0), (t + dt, y_max)], HIDDEN.filled())),
                )
                .map_err(to_message)?
                .label("actor hidden")
                .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], HIDDEN.filled()));
            chart
                .draw_series(LineSeries::new(dist, IDEAL.stroke_width(2)))
                .map_err(to_message)?
                .label("distance to the ideal shot")
                .legend(legend_line(IDEAL, 2));
            chart
                .draw_series(LineSeries::new(clearance, BLACK.stroke_width(1)))
                .map_err(to_message)?
                .label("clearance to the nearest obstacle (capped at 30 m)")
                .legend(legend_line(BLACK, 1));
            // Each shot change: a line where it came, its blend shaded.
            let blends = f.shot_changes.iter().map(|&(t, blend)| {
                Rectangle::new(
                    [(t, 0.0), (t + blend.max(0.05), y_max)],
                    SHOT_CHANGE.mix(0.15).filled(),
                )
            });
            let lines = f.shot_changes.iter().map(|&(t, _)| {
                PathElement::new(vec![(t, 0.0), (t, y_max)], SHOT_CHANGE.stroke_width(2))
            });
            if !f.shot_changes.is_empty() {
                chart.draw_series(blends).map_err(to_message)?;
                chart
                    .draw_series(lines)
                    .map_err(to_message)?
                    .label("shot change (shaded: its blend)")
                    .legend(legend_line(SHOT_CHANGE, 2));
            }
            let r = f.drone_radius_m;
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, r), (t_end, r)],
                    6,
                    4,
                    DRONE.stroke_width(1),
                ))
                .map_err(to_message)?
                .label("drone radius")
                .legend(legend_line(DRONE, 1));
            legend(chart, SeriesLabelPosition::UpperRight)
        },
    )
}

//! PNG views of a simulated flight: from above and from the side (obstacles, the actor's path,
//! forecasts, the ideal shot path, the planned and the flown path), and a timeline of the
//! distance to the ideal shot, the clearance and the actor's visibility.
//!
//! Plotters' TrueType rasteriser draws a capital 'J' as a comma, so figure text avoids it.

use std::path::{Path, PathBuf};

use world::geometry::Primitive;
use world::WorldMap;
use nalgebra::{Vector2, Vector3};
use plotters::prelude::*;

use cinepilot_eval::figures::equal_aspect;

use crate::flight_scenario::FlightScenario;
use crate::sim::{Flown, Recording};

const ACTOR: RGBColor = RGBColor(128, 0, 160);
const IDEAL: RGBColor = RGBColor(30, 90, 220);
const FLOWN: RGBColor = RGBColor(220, 30, 30);
const PLANNED: RGBColor = RGBColor(240, 150, 40);
const FORECAST: RGBColor = RGBColor(40, 160, 160);
const OBSTACLE: RGBColor = RGBColor(150, 150, 150);
const GROUND: RGBColor = RGBColor(120, 80, 40);

fn msg(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Writes `top.png`, `side.png` and `timeline.png` into `out`.
pub fn write(
    out: &Path,
    world: &WorldMap,
    rec: &Recording,
    flown: &Flown,
    drone_radius_m: f64,
    scenario: &FlightScenario,
) -> Result<Vec<PathBuf>, String> {
    if rec.truth.is_empty() {
        return Ok(Vec::new());
    }
    let ideal = &flown.ideal;
    let mut written = Vec::new();
    for view in [View::Top, View::Side] {
        let path = out.join(format!("{}.png", view.name()));
        draw_view(view, world, rec, ideal, scenario, &path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        written.push(path);
    }
    let path = out.join("timeline.png");
    draw_timeline(world, flown, drone_radius_m, &path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    written.push(path);
    Ok(written)
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum View {
    Top,
    Side,
}

impl View {
    fn name(self) -> &'static str {
        match self {
            View::Top => "top",
            View::Side => "side",
        }
    }
}

type Projection = Box<dyn Fn(&Vector3<f64>) -> (f64, f64)>;

/// Top: east/north. Side: along the actor's overall travel (from its start) and height.
fn projection(view: View, rec: &Recording) -> (Projection, &'static str, &'static str) {
    match view {
        View::Top => (
            Box::new(|p: &Vector3<f64>| (p.x, p.y)),
            "east, m",
            "north, m",
        ),
        View::Side => {
            let first = Vector3::from(rec.truth[0].1.actor_pos_enu_m);
            let last = Vector3::from(rec.truth[rec.truth.len() - 1].1.actor_pos_enu_m);
            let travel = (last - first).xy();
            let u = if travel.norm() > 1.0 {
                travel.normalize()
            } else {
                let yaw = rec.truth[0].1.actor_yaw_enu_rad;
                Vector2::new(yaw.cos(), yaw.sin())
            };
            (
                Box::new(move |p: &Vector3<f64>| ((p - first).xy().dot(&u), p.z)),
                "along the actor's travel, m",
                "height, m",
            )
        }
    }
}

fn outline(view: View, p: &Primitive, project: &Projection) -> Vec<(f64, f64)> {
    let circle = |c: Vector3<f64>, r: f64| -> Vec<(f64, f64)> {
        let (cx, cy) = project(&c);
        (0..48)
            .map(|k| {
                let a = k as f64 / 48.0 * std::f64::consts::TAU;
                (cx + r * a.cos(), cy + r * a.sin())
            })
            .collect()
    };
    // The silhouette of a box or a cylinder: the convex hull of its corners' projections.
    let hull = |corners: Vec<Vector3<f64>>| -> Vec<(f64, f64)> {
        convex_hull(corners.iter().map(project).collect())
    };
    match p {
        Primitive::Sphere(s) => circle(s.center, s.radius),
        Primitive::Cylinder(c) if view == View::Top => {
            circle(Vector3::new(c.center_xy.x, c.center_xy.y, 0.0), c.radius)
        }
        Primitive::Cylinder(c) => hull(
            (0..16)
                .flat_map(|k| {
                    let a = k as f64 / 16.0 * std::f64::consts::TAU;
                    let xy = c.center_xy + Vector2::new(a.cos(), a.sin()) * c.radius;
                    [
                        Vector3::new(xy.x, xy.y, c.z_min),
                        Vector3::new(xy.x, xy.y, c.z_max),
                    ]
                })
                .collect(),
        ),
        Primitive::Box(b) => hull(corners(b.center, b.half_extents, |v| v)),
        Primitive::OrientedBox(b) => hull(corners(b.center, b.half_extents, |v| b.rotation * v)),
    }
}

fn corners(
    c: Vector3<f64>,
    h: Vector3<f64>,
    rotate: impl Fn(Vector3<f64>) -> Vector3<f64>,
) -> Vec<Vector3<f64>> {
    (0..8)
        .map(|k| {
            let s = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
            c + rotate(Vector3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z))
        })
        .collect()
}

/// Andrew's monotone chain.
fn convex_hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

fn draw_view(
    view: View,
    world: &WorldMap,
    rec: &Recording,
    ideal: &[Vector3<f64>],
    scenario: &FlightScenario,
    path: &Path,
) -> Result<(), String> {
    let (project, x_desc, y_desc) = projection(view, rec);
    let actor: Vec<(f64, f64)> = rec
        .truth
        .iter()
        .map(|(_, m)| project(&m.actor_pos_enu_m.into()))
        .collect();
    let flown: Vec<(f64, f64)> = rec
        .truth
        .iter()
        .map(|(_, m)| project(&m.drone_pos_enu_m.into()))
        .collect();
    let ideal_line: Vec<(f64, f64)> = ideal.iter().map(&project).collect();
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for &(x, y) in actor.iter().chain(&flown).chain(&ideal_line) {
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    let (w, h) = (1200u32, if view == View::Top { 900u32 } else { 600u32 });
    let (x_range, y_range) = equal_aspect(
        (lo.0 - 6.0, lo.1 - 6.0),
        (hi.0 + 6.0, hi.1 + 6.0),
        (w - 90) as f64 / (h - 110) as f64,
    );
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(msg)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{} ({} view)", scenario.name, view.name()),
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(msg)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(msg)?;
    if let (View::Top, Some(t)) = (view, &world.terrain) {
        // The terrain as shades of brown, darker higher (cells below 0.5 m left white).
        let top = t.heights.iter().copied().fold(1.0, f64::max);
        let cells = (0..t.rows).flat_map(|r| (0..t.cols).map(move |c| (r, c)));
        chart
            .draw_series(cells.filter_map(|(r, c)| {
                let h = t.heights[r * t.cols + c];
                (h > 0.5).then(|| {
                    let (x, y) = (
                        t.origin.x + c as f64 * t.cell_size,
                        t.origin.y + r as f64 * t.cell_size,
                    );
                    let k = (h / top).clamp(0.0, 1.0);
                    let shade = RGBColor(
                        (235.0 - 90.0 * k) as u8,
                        (225.0 - 110.0 * k) as u8,
                        (200.0 - 130.0 * k) as u8,
                    );
                    let half = 0.5 * t.cell_size;
                    Rectangle::new([(x - half, y - half), (x + half, y + half)], shade.filled())
                })
            }))
            .map_err(msg)?;
    }
    for p in &world.primitives {
        let o = outline(view, p, &project);
        if o.len() < 3 {
            continue;
        }
        chart
            .draw_series([Polygon::new(o.clone(), OBSTACLE.mix(0.45).filled())])
            .map_err(msg)?;
        let mut closed = o;
        closed.push(closed[0]);
        chart
            .draw_series(LineSeries::new(closed, BLACK.mix(0.4)))
            .map_err(msg)?;
    }
    if view == View::Side {
        // The ground under the actor's path.
        let ground: Vec<(f64, f64)> = rec
            .truth
            .iter()
            .map(|(_, m)| {
                let a = Vector3::from(m.actor_pos_enu_m);
                project(&Vector3::new(a.x, a.y, world.ground(a.x, a.y)))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(ground, GROUND.stroke_width(2)))
            .map_err(msg)?
            .label("ground under the actor")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], GROUND.stroke_width(2)));
    }
    for (k, f) in rec.forecasts.iter().enumerate() {
        let line: Vec<(f64, f64)> = f.iter().map(|p| project(&(*p).into())).collect();
        let s = chart
            .draw_series(LineSeries::new(line, FORECAST.mix(0.7).stroke_width(1)))
            .map_err(msg)?;
        if k == 0 {
            s.label("actor forecasts (every 5 s)")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], FORECAST.stroke_width(1)));
        }
    }
    let mut next = 0.0;
    let mut labelled = false;
    for p in rec.plans.iter().filter(|p| !p.hold) {
        if p.received_s < next {
            continue;
        }
        next = p.received_s + 5.0;
        let line: Vec<(f64, f64)> = p.points.iter().map(|q| project(&(*q).into())).collect();
        let s = chart
            .draw_series(LineSeries::new(line, PLANNED.mix(0.8).stroke_width(1)))
            .map_err(msg)?;
        if !labelled {
            labelled = true;
            s.label("planned trajectories (every 5 s)")
                .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], PLANNED.stroke_width(1)));
        }
    }
    chart
        .draw_series(LineSeries::new(actor, ACTOR.stroke_width(3)))
        .map_err(msg)?
        .label("actor")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], ACTOR.stroke_width(3)));
    chart
        .draw_series(DashedLineSeries::new(
            ideal_line,
            8,
            5,
            IDEAL.stroke_width(2),
        ))
        .map_err(msg)?
        .label("ideal shot path")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], IDEAL.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(flown.clone(), FLOWN.stroke_width(2)))
        .map_err(msg)?
        .label("flown path")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], FLOWN.stroke_width(2)));
    chart
        .draw_series([Circle::new(flown[0], 5, BLACK.filled())])
        .map_err(msg)?
        .label("drone start")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(msg)?;
    root.present().map_err(msg)
}

fn draw_timeline(
    world: &WorldMap,
    flown: &Flown,
    drone_radius_m: f64,
    path: &Path,
) -> Result<(), String> {
    let (samples, ideal) = (&flown.samples, &flown.ideal);
    let t_end = samples.last().map_or(1.0, |s| s.t_s).max(1.0);
    let dist: Vec<(f64, f64)> = samples
        .iter()
        .zip(ideal)
        .map(|(s, g)| (s.t_s, (s.drone_m - g).norm()))
        .collect();
    let clearance: Vec<(f64, f64)> = samples
        .iter()
        .map(|s| (s.t_s, world.obstacle_distance(&s.drone_m).min(30.0)))
        .collect();
    let hidden: Vec<f64> = samples
        .iter()
        .filter(|s| !world.segment_is_clear(&s.drone_m, &s.actor_centre_m))
        .map(|s| s.t_s)
        .collect();
    let y_max = dist
        .iter()
        .chain(&clearance)
        .map(|p| p.1)
        .fold(5.0, f64::max)
        .min(30.0)
        + 1.0;
    let root = BitMapBackend::new(path, (1200, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(msg)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "distance to the ideal shot, clearance and visibility",
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_end, 0.0..y_max)
        .map_err(msg)?;
    chart
        .configure_mesh()
        .x_desc("flight time, s")
        .y_desc("m")
        .draw()
        .map_err(msg)?;
    let dt = if samples.len() > 1 {
        t_end / samples.len() as f64
    } else {
        0.1
    };
    chart
        .draw_series(hidden.iter().map(|&t| {
            Rectangle::new(
                [(t, 0.0), (t + dt, y_max)],
                RGBColor(255, 200, 200).filled(),
            )
        }))
        .map_err(msg)?
        .label("actor hidden")
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 6), (x + 16, y + 6)],
                RGBColor(255, 200, 200).filled(),
            )
        });
    chart
        .draw_series(LineSeries::new(dist, IDEAL.stroke_width(2)))
        .map_err(msg)?
        .label("distance to the ideal shot")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], IDEAL.stroke_width(2)));
    chart
        .draw_series(LineSeries::new(clearance, BLACK.stroke_width(1)))
        .map_err(msg)?
        .label("clearance to the nearest obstacle (capped at 30 m)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK));
    chart
        .draw_series(DashedLineSeries::new(
            [(0.0, drone_radius_m), (t_end, drone_radius_m)],
            6,
            4,
            FLOWN.stroke_width(1),
        ))
        .map_err(msg)?
        .label("drone radius")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], FLOWN));
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(msg)?;
    root.present().map_err(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hull_of_a_square_with_an_inner_point_is_the_square() {
        let h = convex_hull(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (0.5, 0.5),
            (1.0, 1.0),
            (0.0, 1.0),
        ]);
        assert_eq!(h.len(), 4, "{h:?}");
        assert!(!h.contains(&(0.5, 0.5)));
    }
}

//! PNG figures of camera paths in their world, shared by the Table-1 evaluation
//! ([`table1`]: each level's showcase world and the visibility chart) and `cinepilot sim`'s
//! flight report ([`flight`]: the flight from above and from the side, and its timeline).
//!
//! One [`View`] and one [`Projection`] (orthographic, so spheres stay circles), one colour and
//! legend code (the constants below), one [`draw_view`] for a world with its paths, and
//! [`equal_aspect`] so a metre is as long on both axes.
//!
//! Plotters' TrueType rasteriser draws 'J' and 'j' (glyphs that reach left of their origin) as
//! a comma, so figure text avoids them.

pub mod flight;
pub mod table1;

use std::path::Path;

use nalgebra::{Vector2, Vector3};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use world::geometry::Primitive;
use world::WorldMap;

/// The actor's path.
pub const ACTOR: RGBColor = RGBColor(128, 0, 160);
/// The ideal shot path `ξ_shot` (dashed), and the distance to it.
pub const IDEAL: RGBColor = RGBColor(30, 90, 220);
/// The drone's path with occlusion and obstacle costs: the flown path of a flight.
pub const DRONE: RGBColor = RGBColor(220, 30, 30);
/// The drone's path with the obstacle cost alone (Table 1's comparison).
pub const DRONE_OBSTACLE_ONLY: RGBColor = RGBColor(20, 160, 60);
/// Trajectories the planner sent.
pub const PLANNED: RGBColor = RGBColor(240, 150, 40);
/// The forecaster's actor forecasts.
pub const FORECAST: RGBColor = RGBColor(40, 160, 160);
/// Obstacles, filled at [`OBSTACLE_ALPHA`] and outlined in half-transparent black.
pub const OBSTACLE: RGBColor = RGBColor(190, 190, 190);
pub const OBSTACLE_ALPHA: f64 = 0.6;
pub const GROUND: RGBColor = RGBColor(120, 80, 40);
/// Times at which the actor was hidden.
pub const HIDDEN: RGBColor = RGBColor(255, 200, 200);

/// Caption font size of the world views and of the charts, px.
const VIEW_CAPTION_PX: u32 = 24;
const CHART_CAPTION_PX: u32 = 22;
/// Segments of a circle's outline.
const CIRCLE_SEGMENTS: usize = 64;
/// [m] below this the actor's overall travel gives no direction for the side view, which then
/// looks along its first heading.
const MIN_TRAVEL_M: f64 = 1.0;

/// A projection of the world onto a plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    /// x east, y north.
    Top,
    /// Horizontal: along the actor's overall direction of travel; vertical: z.
    Side,
}

impl View {
    pub const BOTH: [View; 2] = [View::Top, View::Side];

    /// The file-name part: `top`, `side`.
    pub fn name(self) -> &'static str {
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

/// Orthographic projection of ENU points for a [`View`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    view: View,
    /// The actor's start (the side view's horizontal origin).
    origin: Vector3<f64>,
    /// Unit horizontal direction of the side view's horizontal axis.
    along: Vector2<f64>,
}

impl Projection {
    /// For an actor that went from `start` to `end`, heading `heading_rad` (ENU yaw) at the
    /// start.
    pub fn new(view: View, start: Vector3<f64>, end: Vector3<f64>, heading_rad: f64) -> Self {
        let travel = (end - start).xy();
        let along = if travel.norm() > MIN_TRAVEL_M {
            travel.normalize()
        } else {
            Vector2::new(heading_rad.cos(), heading_rad.sin())
        };
        Self {
            view,
            origin: start,
            along,
        }
    }

    pub fn apply(&self, p: &Vector3<f64>) -> (f64, f64) {
        match self.view {
            View::Top => (p.x, p.y),
            View::Side => ((p - self.origin).xy().dot(&self.along), p.z),
        }
    }

    fn line<'a>(&self, points: impl IntoIterator<Item = &'a Vector3<f64>>) -> Vec<(f64, f64)> {
        points.into_iter().map(|p| self.apply(p)).collect()
    }
}

/// What a side view draws as the ground.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SideGround {
    /// A level line at z = 0 across the view (a world whose ground is no obstacle).
    Level,
    /// The terrain's height under the actor's path.
    UnderActor,
}

/// A family of thin lines drawn beneath the main paths (forecasts, plans), labelled once.
pub struct Background {
    pub label: &'static str,
    pub colour: RGBColor,
    pub alpha: f64,
    pub lines: Vec<Vec<Vector3<f64>>>,
}

/// One drone path and its legend entry.
pub struct DronePath {
    pub label: String,
    pub colour: RGBColor,
    pub points: Vec<Vector3<f64>>,
}

/// A world view: the obstacles (and terrain) of `world`, the actor's path, the ideal shot path,
/// the drone paths and the drone's start, framed around the paths with `margin_m`.
pub struct ViewFigure<'a> {
    pub caption: String,
    pub size_px: (u32, u32),
    pub margin_m: f64,
    pub projection: Projection,
    pub world: &'a WorldMap,
    pub ground: SideGround,
    pub background: Vec<Background>,
    pub actor: Vec<Vector3<f64>>,
    pub ideal_label: &'static str,
    pub ideal: Vec<Vector3<f64>>,
    pub drones: Vec<DronePath>,
    pub start_m: Vector3<f64>,
}

pub(crate) fn to_message(e: impl std::fmt::Display) -> String {
    e.to_string()
}

type Chart<'a> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A white `size_px` PNG at `path` with `caption` and axes over `x` by `y`, handed to `draw`.
pub(crate) fn chart(
    path: &Path,
    size_px: (u32, u32),
    caption: &str,
    caption_px: u32,
    (x, y): ((f64, f64), (f64, f64)),
    draw: impl FnOnce(&mut Chart) -> Result<(), String>,
) -> Result<(), String> {
    let root = BitMapBackend::new(path, size_px).into_drawing_area();
    root.fill(&WHITE).map_err(to_message)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", caption_px))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)
        .map_err(to_message)?;
    draw(&mut chart)?;
    root.present().map_err(to_message)
}

/// Draws the legend of every labelled series at `position`.
pub(crate) fn legend(chart: &mut Chart, position: SeriesLabelPosition) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(to_message)
}

/// A legend entry's line sample.
fn legend_line(colour: RGBColor, width: u32) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(width))
}

/// Writes `figure` to `path` (PNG).
pub fn draw_view(figure: &ViewFigure, path: &Path) -> Result<(), String> {
    let project = &figure.projection;
    let view = project.view;
    let actor = project.line(&figure.actor);
    let ideal = project.line(&figure.ideal);
    let drones: Vec<Vec<(f64, f64)>> = figure
        .drones
        .iter()
        .map(|d| project.line(&d.points))
        .collect();
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for &(x, y) in actor.iter().chain(&ideal).chain(drones.iter().flatten()) {
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    let (w, h) = figure.size_px;
    let m = figure.margin_m;
    let range = equal_aspect(
        (lo.0 - m, lo.1 - m),
        (hi.0 + m, hi.1 + m),
        (w - 80) as f64 / (h - 110) as f64,
    );
    chart(
        path,
        figure.size_px,
        &figure.caption,
        VIEW_CAPTION_PX,
        range,
        |chart| {
            let (x_desc, y_desc) = view.axes();
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_desc(y_desc)
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(to_message)?;
            if view == View::Top {
                draw_terrain(chart, figure.world)?;
            }
            for p in &figure.world.primitives {
                let o = outline(project, p);
                if o.len() < 3 {
                    continue;
                }
                chart
                    .draw_series([Polygon::new(
                        o.clone(),
                        OBSTACLE.mix(OBSTACLE_ALPHA).filled(),
                    )])
                    .map_err(to_message)?;
                let mut closed = o;
                closed.push(closed[0]);
                chart
                    .draw_series(LineSeries::new(closed, BLACK.mix(0.5)))
                    .map_err(to_message)?;
            }
            if view == View::Side {
                let (line, label) = match figure.ground {
                    SideGround::Level => (
                        vec![(range.0 .0, 0.0), (range.0 .1, 0.0)],
                        "ground (not an obstacle)",
                    ),
                    SideGround::UnderActor => (
                        figure
                            .actor
                            .iter()
                            .map(|a| {
                                project.apply(&Vector3::new(
                                    a.x,
                                    a.y,
                                    figure.world.ground(a.x, a.y),
                                ))
                            })
                            .collect(),
                        "ground under the actor",
                    ),
                };
                chart
                    .draw_series(LineSeries::new(line, GROUND.stroke_width(2)))
                    .map_err(to_message)?
                    .label(label)
                    .legend(legend_line(GROUND, 1));
            }
            for b in &figure.background {
                for (k, l) in b.lines.iter().enumerate() {
                    let s = chart
                        .draw_series(LineSeries::new(
                            project.line(l),
                            b.colour.mix(b.alpha).stroke_width(1),
                        ))
                        .map_err(to_message)?;
                    if k == 0 {
                        s.label(b.label).legend(legend_line(b.colour, 1));
                    }
                }
            }
            chart
                .draw_series(LineSeries::new(actor, ACTOR.stroke_width(3)))
                .map_err(to_message)?
                .label("actor")
                .legend(legend_line(ACTOR, 3));
            chart
                .draw_series(DashedLineSeries::new(ideal, 8, 5, IDEAL.stroke_width(2)))
                .map_err(to_message)?
                .label(figure.ideal_label)
                .legend(legend_line(IDEAL, 2));
            for (d, line) in figure.drones.iter().zip(drones) {
                chart
                    .draw_series(LineSeries::new(line, d.colour.stroke_width(2)))
                    .map_err(to_message)?
                    .label(d.label.as_str())
                    .legend(legend_line(d.colour, 2));
            }
            chart
                .draw_series([Circle::new(
                    project.apply(&figure.start_m),
                    5,
                    BLACK.filled(),
                )])
                .map_err(to_message)?
                .label("drone start")
                .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
            legend(chart, SeriesLabelPosition::UpperLeft)
        },
    )
}

/// The terrain seen from above as shades of brown, darker higher (cells below 0.5 m left white).
fn draw_terrain(chart: &mut Chart, world: &WorldMap) -> Result<(), String> {
    let Some(t) = &world.terrain else {
        return Ok(());
    };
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
        .map_err(to_message)?;
    Ok(())
}

/// The silhouette of `p` in the projection: a circle for a sphere (and a cylinder from above),
/// the convex hull of the corners' projections for a box or a cylinder from the side.
fn outline(project: &Projection, p: &Primitive) -> Vec<(f64, f64)> {
    let circle = |c: Vector3<f64>, r: f64| -> Vec<(f64, f64)> {
        let (cx, cy) = project.apply(&c);
        (0..CIRCLE_SEGMENTS)
            .map(|k| {
                let a = k as f64 / CIRCLE_SEGMENTS as f64 * std::f64::consts::TAU;
                (cx + r * a.cos(), cy + r * a.sin())
            })
            .collect()
    };
    let hull = |corners: Vec<Vector3<f64>>| convex_hull(project.line(&corners));
    match p {
        Primitive::Sphere(s) => circle(s.center, s.radius),
        Primitive::Cylinder(c) if project.view == View::Top => {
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

    #[test]
    fn the_side_view_looks_along_the_travel_or_the_heading_of_an_actor_at_rest() {
        let start = Vector3::new(1.0, 1.0, 0.0);
        let p = Vector3::new(1.0, 4.0, 2.0);
        let north = Projection::new(View::Side, start, Vector3::new(1.0, 11.0, 0.0), 0.0);
        assert!((north.apply(&p).0 - 3.0).abs() < 1e-12 && north.apply(&p).1 == 2.0);
        let at_rest = Projection::new(View::Side, start, start, 0.0);
        assert!(at_rest.apply(&p).0.abs() < 1e-12, "east is the heading");
        assert_eq!(
            Projection::new(View::Top, start, start, 0.0).apply(&p),
            (1.0, 4.0)
        );
    }
}

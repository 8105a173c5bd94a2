//! The Table-1 figures: a top and a side view of one world per level with both planned (or
//! flown) paths, like the paper's figure 6, and the visibility of every cell as a bar chart.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use world::WorldMap;

use super::{
    chart, draw_view, legend, to_message, DronePath, Projection, SideGround, View, ViewFigure,
    DRONE, DRONE_OBSTACLE_ONLY,
};
use crate::error::EvalError;
use crate::flight::CostSetting;
use crate::{exact_world, Showcase, Table1Outcome};

/// Legend text for a setting.
fn setting_legend(setting: CostSetting) -> &'static str {
    match setting {
        CostSetting::OcclusionAndObstacle => "occlusion + obstacle costs",
        CostSetting::ObstacleOnly => "obstacle cost alone",
    }
}

fn setting_colour(setting: CostSetting) -> RGBColor {
    match setting {
        CostSetting::OcclusionAndObstacle => DRONE,
        CostSetting::ObstacleOnly => DRONE_OBSTACLE_ONLY,
    }
}

/// Writes the views of every showcase world and the visibility chart.
pub fn write_all(outcome: &Table1Outcome, dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mode = outcome.options.mode.label();
    let figure_error = |path: &Path| {
        let path = path.to_path_buf();
        move |message| EvalError::Figure { path, message }
    };
    let mut written = Vec::new();
    for showcase in &outcome.showcases {
        let exact = exact_world(&showcase.world);
        for view in View::BOTH {
            let path = dir.join(format!(
                "{mode}_spheres{}_{}.png",
                showcase.world.spheres,
                view.name()
            ));
            draw_view(&world_view(showcase, &exact, view, mode), &path)
                .map_err(figure_error(&path))?;
            written.push(path);
        }
    }
    let path = dir.join(format!("{mode}_visibility.png"));
    draw_visibility(outcome, &path).map_err(figure_error(&path))?;
    written.push(path);
    Ok(written)
}

/// One showcase world in `view`: the spheres (the ground is no obstacle), the actor and
/// `ξ_shot` of the first setting's flight, and every setting's drone path.
fn world_view<'a>(
    showcase: &Showcase,
    exact: &'a WorldMap,
    view: View,
    mode: &str,
) -> ViewFigure<'a> {
    let world = &showcase.world;
    let actor = &world.actor;
    let first = &showcase.flights[0].1;
    ViewFigure {
        caption: format!(
            "{} spheres, configuration {} ({} view, {} mode)",
            world.spheres,
            world.index,
            view.name(),
            mode
        ),
        size_px: (1000, 800),
        // Spheres near the paths are worth showing.
        margin_m: 4.0,
        projection: Projection::new(
            view,
            actor.start,
            actor.position_at(world.duration_s),
            actor.heading_rad,
        ),
        world: exact,
        ground: SideGround::Level,
        background: Vec::new(),
        actor: first.iter().map(|s| s.actor_centre_m).collect(),
        ideal_label: "ideal shot path ξ_shot",
        ideal: first.iter().map(|s| s.ideal_m).collect(),
        drones: showcase
            .flights
            .iter()
            .map(|(setting, samples)| DronePath {
                label: format!("drone, {}", setting_legend(*setting)),
                colour: setting_colour(*setting),
                points: samples.iter().map(|s| s.drone_m).collect(),
            })
            .collect(),
        start_m: world.drone_start,
    }
}

fn draw_visibility(outcome: &Table1Outcome, path: &Path) -> Result<(), String> {
    let table = &outcome.table;
    let levels = &table.levels;
    let caption = format!(
        "Actor visibility, mean ± sd over {} configurations ({} mode)",
        outcome.options.configs,
        outcome.options.mode.label()
    );
    let range = ((-0.5, levels.len() as f64 - 0.5), (0.0, 105.0));
    chart(
        path,
        (900, 600),
        &caption,
        super::CHART_CAPTION_PX,
        range,
        |chart| {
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
                let colour = setting_colour(setting);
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
                        Rectangle::new(
                            [(x - 0.17, 0.0), (x + 0.17, mean)],
                            colour.mix(0.8).filled(),
                        )
                    }))
                    .map_err(to_message)?
                    .label(setting_legend(setting))
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 6), (x + 16, y + 6)], colour.filled())
                    });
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
            legend(chart, SeriesLabelPosition::LowerLeft)
        },
    )
}

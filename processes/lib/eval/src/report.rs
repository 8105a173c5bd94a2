//! The output files of a run: the table as Markdown, every run as CSV and JSON, and the figures.
//! File names start with the mode (`single_…`, `receding_…`) so both modes can share a folder.

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::error::EvalError;
use crate::summary::{RunRecord, Table};
use crate::world::World;
use crate::{figures, Table1Options, Table1Outcome};

/// The paper's Table 1 (mean ± sd) for 1, 20 and 40 spheres, for comparison.
const PAPER_TABLE: &str = "\
| Success metric | Cost functions | 1 sphere | 20 spheres | 40 spheres |
|---|---|---|---|---|
| Actor visibility along trajectory, % | J_occ + J_obs | 99.4 ± 2.2 | 94.2 ± 7.3 | 86.9 ± 9.3 |
| Actor visibility along trajectory, % | J_obs | 98.8 ± 3.0 | 87.1 ± 8.5 | 75.3 ± 11.8 |
| Avg. dist. to ξ_shot, m | J_occ + J_obs | 0.4 ± 0.4 | 6.2 ± 11.2 | 10.7 ± 13.2 |
| Avg. dist. to ξ_shot, m | J_obs | 0.05 ± 0.1 | 0.3 ± 0.2 | 0.5 ± 0.3 |
";

/// Writes every output of `outcome` into `dir` (created if missing); returns the paths written.
pub fn write_outputs(outcome: &Table1Outcome, dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    fs::create_dir_all(dir).map_err(|source| EvalError::Io {
        path: dir.into(),
        source,
    })?;
    let mode = outcome.options.mode.label();
    let mut written = Vec::new();
    let mut write = |name: String, text: String| -> Result<(), EvalError> {
        let path = dir.join(name);
        fs::write(&path, text).map_err(|source| EvalError::Io {
            path: path.clone(),
            source,
        })?;
        written.push(path);
        Ok(())
    };
    write(format!("{mode}_table1.md"), markdown(outcome))?;
    write(format!("{mode}_runs.csv"), csv(&outcome.runs))?;
    write(format!("{mode}_runs.json"), json(outcome))?;
    written.extend(figures::table1::write_all(outcome, dir)?);
    Ok(written)
}

/// The table with the run's settings and the paper's numbers beneath.
pub fn markdown(outcome: &Table1Outcome) -> String {
    let o = &outcome.options;
    let p = &o.planner;
    format!(
        "# Table 1: planner performance in randomized sphere worlds ({mode} mode)\n\n\
         {configs} random configurations per level, seed {seed}; mean ± sample standard \
         deviation over configurations. Visibility: share of time samples at which the segment \
         from the drone to the actor's centre meets no sphere. Collision: the drone's centre \
         came closer than its radius ({radius} m) to a sphere anywhere on the path. Wall time \
         {wall:.1} s.\n\n\
         Planner: drone radius {pr} m, weights obstacle {wo}, occlusion {wc}, shot {ws}; ε_obs {eo} m, ε_occ {ec} m; \
         η {eta}, at most {iters} iterations; {points} points at {dt} s; safety pass when a \
         plan comes within {margin} m of touching the map: the obstacle weight of its points \
         that do ×{factor}, up to \
         {rounds} rounds of {round_iters} iterations; visibility pass where a plan's sight line \
         to the actor enters the map: the occlusion weight of those points ×{factor}, up to \
         {vis_rounds} rounds. A plan the planner reports as colliding \
         with its map is refused (receding mode holds position, as the planner process does).\n\n\
         {mode_note}\n\n\
         {table}\n## The paper's Table 1\n\n{PAPER_TABLE}",
        mode = o.mode.label(),
        configs = o.configs,
        seed = o.seed,
        radius = o.drone_radius_m,
        wall = outcome.wall_time_s,
        pr = p.drone_radius_m,
        wo = p.weights.obstacle,
        wc = p.weights.occlusion,
        ws = p.weights.shot,
        eo = p.obstacle_epsilon_m,
        ec = p.occlusion_epsilon_m,
        eta = p.optimizer.eta,
        iters = p.optimizer.max_iterations,
        vis_rounds = p.safety.visibility_rounds,
        points = p.points,
        dt = p.dt_s,
        margin = p.safety.margin_m,
        factor = p.safety.weight_factor,
        rounds = p.safety.rounds,
        round_iters = p.safety.iterations,
        mode_note = mode_note(o),
        table = outcome.table.to_markdown(),
    )
}

fn mode_note(o: &Table1Options) -> String {
    match o.mode {
        crate::Mode::Single => "Single mode: one plan over the horizon from the true actor \
                                path, scored at the plan's points."
            .into(),
        crate::Mode::Receding => format!(
            "Receding mode: replanning at {} Hz for {} s from the forecaster's Kalman filter fed \
             with GPS fixes at {} Hz (noise {} m horizontal, {} m vertical), warm-started; \
             the drone flies each plan exactly until the next; scored along the flown path.",
            o.receding.replan_hz,
            o.receding.duration_s,
            o.receding.gps.rate_hz,
            o.receding.gps.h_std_m,
            o.receding.gps.v_std_m
        ),
    }
}

/// One line per run.
pub fn csv(runs: &[RunRecord]) -> String {
    let mut s = String::from(
        "spheres,config,setting,visibility_pct,mean_shot_distance_m,forced_shot_distance_m,\
         min_clearance_m,collision,\
         plan_time_ms_mean,plan_time_ms_max,iterations_mean,plans,within_limits,safety_passes,\
         refused_plans,plans_within_limits\n",
    );
    for r in runs {
        s += &format!(
            "{},{},{},{:.4},{:.6},{:.6},{:.6},{},{:.4},{:.4},{:.2},{},{},{},{},{}\n",
            r.spheres,
            r.config,
            r.setting.label(),
            r.visibility_pct,
            r.mean_shot_distance_m,
            r.forced_shot_distance_m,
            r.min_clearance_m,
            r.collision,
            r.plan_time_ms_mean,
            r.plan_time_ms_max,
            r.iterations_mean,
            r.plans,
            r.within_limits,
            r.safety_passes,
            r.refused_plans,
            r.plans_within_limits
        );
    }
    s
}

#[derive(Serialize)]
struct JsonReport<'a> {
    options: &'a Table1Options,
    wall_time_s: f64,
    table: &'a Table,
    runs: &'a [RunRecord],
    /// The worlds drawn in the figures.
    figure_worlds: Vec<&'a World>,
}

/// Options, table, every run and the figures' worlds.
pub fn json(outcome: &Table1Outcome) -> String {
    let report = JsonReport {
        options: &outcome.options,
        wall_time_s: outcome.wall_time_s,
        table: &outcome.table,
        runs: &outcome.runs,
        figure_worlds: outcome.showcases.iter().map(|s| &s.world).collect(),
    };
    serde_json::to_string_pretty(&report).expect("plain data serialises")
}

//! Per-run records and the Table-1 summary: mean ± standard deviation per (sphere count,
//! cost setting) cell.

use serde::Serialize;

use crate::flight::CostSetting;

/// One run: one world, one cost setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunRecord {
    pub spheres: usize,
    pub config: usize,
    pub setting: CostSetting,
    /// Share of samples with the actor visible, %.
    pub visibility_pct: f64,
    pub mean_shot_distance_m: f64,
    /// Mean distance from `ξ_shot` to where the drone fits (the unavoidable part), m.
    pub forced_shot_distance_m: f64,
    pub min_clearance_m: f64,
    pub collision: bool,
    /// Mean and worst wall-clock plan time over the run's plans, ms.
    pub plan_time_ms_mean: f64,
    pub plan_time_ms_max: f64,
    pub iterations_mean: f64,
    pub plans: usize,
    pub within_limits: bool,
    /// Plans within the planner's speed, acceleration and jerk limits.
    pub plans_within_limits: usize,
    /// Plans that needed the planner's safety pass (see [`crate::flight::Flight`]).
    pub safety_passes: usize,
    /// Plans the planner reported as colliding with its map (refused).
    pub refused_plans: usize,
}

/// Mean and sample standard deviation (n - 1 in the denominator; 0 for a single value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub max: f64,
}

impl Stats {
    pub fn of(values: impl Iterator<Item = f64> + Clone) -> Self {
        let n = values.clone().count() as f64;
        let mean = values.clone().sum::<f64>() / n;
        let var = if n > 1.0 {
            values.clone().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)
        } else {
            0.0
        };
        Self {
            mean,
            sd: var.sqrt(),
            min: values.clone().fold(f64::INFINITY, f64::min),
            max: values.fold(f64::NEG_INFINITY, f64::max),
        }
    }
}

/// One cell of the table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cell {
    pub spheres: usize,
    pub setting: CostSetting,
    pub runs: usize,
    pub visibility_pct: Stats,
    pub mean_shot_distance_m: Stats,
    pub forced_shot_distance_m: Stats,
    pub min_clearance_m: Stats,
    /// Runs in which the drone's body touched an obstacle.
    pub collisions: usize,
    pub plan_time_ms: Stats,
    /// Worst single plan over the cell's runs, ms.
    pub plan_time_ms_max: f64,
    pub iterations: Stats,
    /// Runs whose plans all stayed within the planner's dynamic limits.
    pub within_limits: usize,
    /// Plans over the cell's runs within the limits.
    pub plans_within_limits: usize,
    /// Plans over the cell's runs: all, those that needed the planner's safety pass, and those
    /// the planner flagged as colliding with its map (refused).
    pub plans: usize,
    pub safety_passes: usize,
    pub refused_plans: usize,
}

/// The table: one cell per sphere count and cost setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table {
    pub levels: Vec<usize>,
    pub cells: Vec<Cell>,
}

impl Table {
    pub fn from_runs(levels: &[usize], runs: &[RunRecord]) -> Self {
        let mut cells = Vec::new();
        for setting in CostSetting::ALL {
            for &spheres in levels {
                let of = || {
                    runs.iter()
                        .filter(move |r| r.spheres == spheres && r.setting == setting)
                };
                if of().next().is_none() {
                    continue;
                }
                cells.push(Cell {
                    spheres,
                    setting,
                    runs: of().count(),
                    visibility_pct: Stats::of(of().map(|r| r.visibility_pct)),
                    mean_shot_distance_m: Stats::of(of().map(|r| r.mean_shot_distance_m)),
                    forced_shot_distance_m: Stats::of(of().map(|r| r.forced_shot_distance_m)),
                    min_clearance_m: Stats::of(of().map(|r| r.min_clearance_m)),
                    collisions: of().filter(|r| r.collision).count(),
                    plan_time_ms: Stats::of(of().map(|r| r.plan_time_ms_mean)),
                    plan_time_ms_max: of().map(|r| r.plan_time_ms_max).fold(0.0, f64::max),
                    iterations: Stats::of(of().map(|r| r.iterations_mean)),
                    within_limits: of().filter(|r| r.within_limits).count(),
                    plans_within_limits: of().map(|r| r.plans_within_limits).sum(),
                    plans: of().map(|r| r.plans).sum(),
                    safety_passes: of().map(|r| r.safety_passes).sum(),
                    refused_plans: of().map(|r| r.refused_plans).sum(),
                });
            }
        }
        Self {
            levels: levels.to_vec(),
            cells,
        }
    }

    pub fn cell(&self, spheres: usize, setting: CostSetting) -> Option<&Cell> {
        self.cells
            .iter()
            .find(|c| c.spheres == spheres && c.setting == setting)
    }

    /// The table in the paper's layout: metric rows per cost setting, one column per level.
    pub fn to_markdown(&self) -> String {
        let mut s = String::from("| Success metric | Cost functions |");
        for l in &self.levels {
            s += &format!(" {l} spheres |");
        }
        s += "\n|---|---|";
        s += &"---|".repeat(self.levels.len());
        s += "\n";
        type Format = fn(&Cell) -> String;
        let rows: [(&str, Format); 9] = [
            ("Actor visibility along trajectory, %", |c| {
                format!("{:.1} ± {:.1}", c.visibility_pct.mean, c.visibility_pct.sd)
            }),
            ("Avg. dist. to ξ_shot, m", |c| {
                format!(
                    "{:.2} ± {:.2}",
                    c.mean_shot_distance_m.mean, c.mean_shot_distance_m.sd
                )
            }),
            ("Avg. dist. from ξ_shot to where the drone fits, m", |c| {
                format!(
                    "{:.2} ± {:.2}",
                    c.forced_shot_distance_m.mean, c.forced_shot_distance_m.sd
                )
            }),
            ("Runs with a collision", |c| {
                format!("{} / {}", c.collisions, c.runs)
            }),
            ("Min. clearance, m (worst)", |c| {
                format!(
                    "{:.2} ± {:.2} ({:.2})",
                    c.min_clearance_m.mean, c.min_clearance_m.sd, c.min_clearance_m.min
                )
            }),
            ("Plans: safety pass / refused / all", |c| {
                format!("{} / {} / {}", c.safety_passes, c.refused_plans, c.plans)
            }),
            ("Plans within speed, acceleration and jerk limits, %", |c| {
                format!(
                    "{:.1} ({} / {})",
                    100.0 * c.plans_within_limits as f64 / c.plans as f64,
                    c.plans_within_limits,
                    c.plans
                )
            }),
            ("Plan time, ms (worst)", |c| {
                format!(
                    "{:.1} ± {:.1} ({:.1})",
                    c.plan_time_ms.mean, c.plan_time_ms.sd, c.plan_time_ms_max
                )
            }),
            ("Descent iterations", |c| {
                format!("{:.0} ± {:.0}", c.iterations.mean, c.iterations.sd)
            }),
        ];
        for (name, format) in rows {
            for setting in CostSetting::ALL {
                s += &format!("| {name} | {} |", setting.label());
                for &l in &self.levels {
                    let v = self.cell(l, setting).map_or("–".into(), format);
                    s += &format!(" {v} |");
                }
                s += "\n";
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_use_the_sample_standard_deviation() {
        let s = Stats::of([1.0, 2.0, 3.0, 4.0].into_iter());
        assert_eq!(s.mean, 2.5);
        assert!((s.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!((s.min, s.max), (1.0, 4.0));
    }
}

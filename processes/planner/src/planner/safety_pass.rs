//! The fifth phase: the safety pass. Raise the obstacle weight of the points too close to the
//! map until the plan clears it by the drone radius plus the margin (or by as much as its
//! pinned start does, if that is less). Each round's plan is projected within the limits first;
//! every valid projection is a candidate; one still beyond a limit (it lags a plan far beyond
//! them) raises the limit weight by the same factor for the next round.
//!
//! A main descent the relative rule ended whose plan then fails the check is resumed where it
//! stopped (without the rule, up to the iteration cap, at the step size it had reached) before
//! any safety round: it then takes exactly the steps the descent without the rule would have
//! taken, so an early stop never changes a plan that needs the safety pass.

use super::context::PlanContext;
use super::descent::MainDescent;
use super::workspace::Workspace;
use super::{CostBreakdown, Rejected};
use crate::optimizer::{OptimizerConfig, StepSize, StopReason};
use crate::safety::raise_weights_near_the_map;
use crate::trajectory::LimitCheck;

/// Descent iterations and why the last descent stopped, over all the passes of one plan.
#[derive(Debug, Clone, Copy)]
pub(super) struct Progress {
    pub iterations: usize,
    pub stop: StopReason,
}

/// What the safety pass leaves: the best valid plan's costs (its points in `work.best`), or
/// `None` if no projection was collision-free and within the limits.
#[derive(Debug, Clone, Copy)]
pub(super) struct SafetyOutcome {
    pub best: Option<CostBreakdown>,
    /// The last rejected projection's reason, clearance and limit check (its trajectory in
    /// `work.checked`).
    pub last: (Rejected, f64, LimitCheck),
    pub rounds: usize,
    /// The multiplier the limit weight reached.
    pub limit_factor: f64,
    pub progress: Progress,
}

/// Runs the safety pass from the main descent's plan in `work.xi`. Guarantees: `best`, when
/// `Some`, is the lowest-cost projection checked that is within the limits and keeps
/// [`PlanContext::allowed`]; the pass ends when a projection keeps [`PlanContext::needed`]
/// within the limits, after [`crate::safety::SafetyConfig::rounds`] rounds, or at the deadline.
pub(super) fn safety_pass(
    ctx: &PlanContext,
    work: &mut Workspace,
    main: &MainDescent,
) -> SafetyOutcome {
    let config = ctx.config;
    let safety = config.safety;
    let objective = ctx.objective(None, None, 1.0);
    let mut progress = Progress {
        iterations: main.outcome.iterations,
        stop: main.outcome.stop,
    };
    let mut resumable = main.resumable();
    let mut best: Option<CostBreakdown> = None;
    let mut last = (Rejected::Collides, 0.0, LimitCheck::default());
    let (mut rounds, mut limit_factor) = (0, 1.0);
    work.point_weights.fill(1.0);
    loop {
        let (clearance, check) = work.project_and_check(ctx);
        let within = check.within_limits;
        if clearance >= ctx.allowed && within {
            let costs = objective.evaluate(&work.candidate, &mut work.scratch_grad);
            if best.is_none_or(|b| costs.total < b.total) {
                best = Some(costs);
                work.best.copy_from_slice(&work.candidate);
            }
        } else {
            let reason = if clearance < ctx.allowed {
                Rejected::Collides
            } else {
                Rejected::ExceedsLimits
            };
            last = (reason, clearance, check);
        }
        let clear = clearance >= ctx.needed || !config.costs.obstacle;
        if (clear && within) || rounds >= safety.rounds {
            break;
        }
        if ctx.out_of_time(progress.stop) {
            progress.stop = StopReason::Budget;
            break;
        }
        if std::mem::take(&mut resumable) && progress.iterations < config.optimizer.max_iterations {
            let rest = OptimizerConfig {
                max_iterations: config.optimizer.max_iterations - progress.iterations,
                min_relative_decrease: 0.0,
                ..config.optimizer
            };
            let outcome = ctx.descent(&rest).run_evaluated(
                &mut work.xi,
                main.outcome.cost,
                StepSize::Reached,
                &mut work.buffers,
                &mut |xi, grad| objective.total(xi, grad),
            );
            progress.iterations += outcome.iterations;
            progress.stop = outcome.stop;
            continue;
        }
        rounds += 1;
        work.xi.copy_from_slice(&work.candidate);
        if !clear {
            raise_weights_near_the_map(
                ctx.map,
                &work.xi,
                ctx.needed,
                safety.weight_factor,
                &mut work.point_weights,
            );
        }
        if !within {
            limit_factor *= safety.weight_factor;
        }
        let weighted = ctx.objective(Some(&work.point_weights), None, limit_factor);
        let outcome =
            ctx.descent(&ctx.round)
                .run(&mut work.xi, &mut work.buffers, &mut |xi, grad| {
                    weighted.total(xi, grad)
                });
        progress.iterations += outcome.iterations;
        progress.stop = outcome.stop;
    }
    SafetyOutcome {
        best,
        last,
        rounds,
        limit_factor,
        progress,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::EnabledCosts;
    use crate::planner::descent::main_descent;
    use crate::planner::test_scene::Scene;
    use crate::planner::PlannerConfig;
    use crate::safety::path_clearance;

    /// The main descent and the safety pass of the scene's cold plan.
    /// Also the best plan's clearance and the clearances the pass aims for and must keep.
    fn safety(scene: &Scene, config: PlannerConfig) -> (SafetyOutcome, MainDescent, f64, [f64; 2]) {
        let mut planner = scene.planner(config);
        let (ctx, work, _) = planner.prepare(&scene.request(), None, None).unwrap();
        let main = main_descent(&ctx, work);
        let outcome = safety_pass(&ctx, work, &main);
        let clearance = path_clearance(ctx.map, &work.best);
        (outcome, main, clearance, [ctx.needed, ctx.allowed])
    }

    /// A sphere of `radius` on the ideal path, 5 s in.
    fn sphere_on_the_path(radius: f64) -> Scene {
        let open = Scene::open();
        let mut planner = open.planner(PlannerConfig::default());
        let (ctx, _, _) = planner.prepare(&open.request(), None, None).unwrap();
        let on = ctx.targets.ideal[50];
        Scene::with_spheres(&[([on.x, on.y, on.z], radius)])
    }

    #[test]
    fn a_plan_in_open_space_is_kept_without_a_safety_round() {
        let (outcome, main, clearance, [needed, _]) =
            safety(&Scene::open(), PlannerConfig::default());
        assert_eq!(outcome.rounds, 0);
        assert!(outcome.best.is_some());
        assert!(clearance >= needed);
        assert_eq!(outcome.progress.iterations, main.outcome.iterations);
    }

    #[test]
    fn a_plan_a_weak_obstacle_term_leaves_too_close_is_pushed_clear_by_the_rounds() {
        let weak = PlannerConfig {
            weights: crate::config::CostWeights {
                obstacle: 0.05,
                ..Default::default()
            },
            ..PlannerConfig::default()
        };
        let (outcome, main, clearance, [_, allowed]) = safety(&sphere_on_the_path(1.0), weak);
        assert!(outcome.rounds > 0, "{outcome:?}");
        assert!(outcome.progress.iterations > main.outcome.iterations);
        assert!(outcome.best.is_some(), "{outcome:?}");
        assert!(clearance >= allowed, "{clearance} < {allowed}");
    }

    #[test]
    fn without_the_obstacle_term_a_plan_through_a_sphere_is_rejected_as_colliding() {
        let blind = PlannerConfig {
            costs: EnabledCosts {
                obstacle: false,
                occlusion: false,
                ..Default::default()
            },
            ..PlannerConfig::default()
        };
        let (outcome, _, _, _) = safety(&sphere_on_the_path(2.0), blind);
        assert_eq!(outcome.best, None);
        assert_eq!(outcome.last.0, Rejected::Collides);
        assert!(outcome.last.1 < 0.0, "{:?}", outcome.last);
    }
}

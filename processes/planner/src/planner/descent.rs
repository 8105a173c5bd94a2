//! The fourth phase: the main descent of `J` from the starting trajectory.

use super::context::PlanContext;
use super::workspace::Workspace;
use super::CostBreakdown;
use crate::optimizer::{start_gradient, DescentOutcome, StepSize, StopReason};

/// The main descent's result: the costs it started from and how it ended.
#[derive(Debug, Clone, Copy)]
pub(super) struct MainDescent {
    pub initial_costs: CostBreakdown,
    pub outcome: DescentOutcome,
}

impl MainDescent {
    /// Whether the relative rule ended it (it can be resumed without the rule).
    pub fn resumable(&self) -> bool {
        self.outcome.stop == StopReason::RelativeCostConverged
    }
}

/// Descends from `work.xi` (the start) in place, with the configured optimizer, up to the
/// deadline. It never raises `J` above the start's ([`MainDescent::initial_costs`]).
pub(super) fn main_descent(ctx: &PlanContext, work: &mut Workspace) -> MainDescent {
    let objective = ctx.objective(None, None, 1.0);
    // The descent starts from this evaluation (its gradient included) instead of its own.
    let initial_costs = objective.evaluate(&work.xi, start_gradient(&mut work.buffers));
    let outcome = ctx.descent(&ctx.config.optimizer).run_evaluated(
        &mut work.xi,
        initial_costs.total,
        StepSize::Configured,
        &mut work.buffers,
        &mut |xi, grad| objective.total(xi, grad),
    );
    MainDescent {
        initial_costs,
        outcome,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::test_scene::Scene;
    use crate::planner::PlannerConfig;

    #[test]
    fn the_main_descent_lowers_the_cost_and_leaves_the_start_point_at_the_drone() {
        let scene = Scene::with_spheres(&[([6.0, 4.0, 2.0], 1.5)]);
        let mut planner = scene.planner(PlannerConfig::default());
        let (ctx, work, _) = planner.prepare(&scene.request(), None, None).unwrap();
        let start = work.xi.clone();
        let main = main_descent(&ctx, work);
        let end = ctx
            .objective(None, None, 1.0)
            .evaluate(&work.xi, &mut work.scratch_grad);
        assert!(main.outcome.iterations > 0);
        assert!(end.total < main.initial_costs.total, "{end:?} {main:?}");
        assert_eq!(end.total, main.outcome.cost);
        assert_eq!(work.xi[..3], start[..3]);
    }

    #[test]
    fn a_spent_budget_stops_the_main_descent_before_its_first_step() {
        let mut scene = Scene::open();
        // 3 m above its shot: far from converged.
        scene.drone.position.z += 3.0;
        let mut planner = scene.planner(PlannerConfig::default());
        let now = Some(std::time::Instant::now());
        let (ctx, work, _) = planner.prepare(&scene.request(), None, now).unwrap();
        let start = work.xi.clone();
        let main = main_descent(&ctx, work);
        assert_eq!(main.outcome.stop, StopReason::Budget);
        assert_eq!(main.outcome.iterations, 0);
        assert_eq!(work.xi, start);
    }
}

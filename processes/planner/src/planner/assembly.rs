//! The last phase: the result. The best valid plan, or when there is none the braking
//! trajectory with the rejected plan and why, checked finite, with its clearance and limits.

use nalgebra::Vector3;

use super::context::PlanContext;
use super::safety_pass::Progress;
use super::workspace::Workspace;
use super::{CostBreakdown, PlanResult, Rejected, Rejection};
use crate::error::PlanError;
use crate::feasible;
use crate::safety::path_clearance;
use crate::trajectory::{LimitCheck, TimedTrajectory};

/// What the descent and the passes leave for the result.
#[derive(Debug, Clone, Copy)]
pub(super) struct Passes {
    pub initial_costs: CostBreakdown,
    /// The best valid plan's costs (its points in `work.best`), if there is one.
    pub best: Option<CostBreakdown>,
    /// The last rejected projection's reason, clearance and limit check.
    pub last: (Rejected, f64, LimitCheck),
    pub progress: Progress,
    pub safety_rounds: usize,
    pub visibility_rounds: usize,
}

/// Builds the plan's result (`compute_time_s` left 0 for the caller). Guarantees: the
/// trajectory starts at `start` with the drone's velocity and is finite, else
/// [`PlanError::NotFinite`]; without a best plan it is [`feasible::braking`] from the drone's
/// state, `braking` says why, and `work.best` holds the braking positions.
pub(super) fn assemble(
    ctx: &PlanContext,
    work: &mut Workspace,
    start: Vector3<f64>,
    passes: Passes,
) -> Result<PlanResult, PlanError> {
    let (n, dt, v0) = (ctx.config.points, ctx.config.dt_s, ctx.v0);
    let (trajectory, braking) = if passes.best.is_some() {
        let positions = work
            .best
            .chunks_exact(3)
            .map(Vector3::from_column_slice)
            .collect();
        (TimedTrajectory::from_start(ctx.t0, dt, v0, positions), None)
    } else {
        let stop = feasible::braking(ctx.t0, dt, n, start, v0, &ctx.config.limits);
        for (i, p) in stop.positions.iter().enumerate() {
            work.best[3 * i..3 * i + 3].copy_from_slice(p.as_slice());
        }
        let (reason, min_clearance_m, limits) = passes.last;
        let rejection = Rejection {
            reason,
            plan: work.checked.clone(),
            min_clearance_m,
            limits,
        };
        (stop, Some(Box::new(rejection)))
    };
    let finite = |v: &[Vector3<f64>]| v.iter().all(|p| p.iter().all(|x| x.is_finite()));
    if !(finite(&trajectory.positions)
        && finite(&trajectory.velocities)
        && finite(&trajectory.accelerations))
    {
        return Err(PlanError::NotFinite { what: "plan" });
    }
    let final_costs = passes.best.unwrap_or_else(|| {
        ctx.objective(None, None, 1.0)
            .evaluate(&work.best, &mut work.scratch_grad)
    });
    let clearance = path_clearance(ctx.map, &work.best);
    let limits = trajectory.check_limits(&ctx.config.limits);
    Ok(PlanResult {
        trajectory,
        ideal_path: ctx.targets.ideal.clone(),
        actor_path: ctx.targets.actor.clone(),
        iterations: passes.progress.iterations,
        stop: passes.progress.stop,
        initial_costs: passes.initial_costs,
        final_costs,
        limits,
        min_clearance_m: clearance,
        collision_free: clearance >= ctx.allowed,
        safety_rounds: passes.safety_rounds,
        visibility_rounds: passes.visibility_rounds,
        braking,
        compute_time_s: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimizer::StopReason;
    use crate::planner::test_scene::Scene;
    use crate::planner::PlannerConfig;

    fn passes(best: Option<CostBreakdown>) -> Passes {
        Passes {
            initial_costs: CostBreakdown::default(),
            best,
            last: (Rejected::ExceedsLimits, 1.5, LimitCheck::default()),
            progress: Progress {
                iterations: 7,
                stop: StopReason::CostConverged,
            },
            safety_rounds: 2,
            visibility_rounds: 1,
        }
    }

    #[test]
    fn the_best_plan_is_returned_from_the_drone_s_state_with_its_costs() {
        let scene = Scene::open();
        let mut planner = scene.planner(PlannerConfig::default());
        let (ctx, work, _) = planner.prepare(&scene.request(), None, None).unwrap();
        work.best.copy_from_slice(&work.xi);
        let costs = CostBreakdown {
            total: 3.0,
            ..CostBreakdown::default()
        };
        let result = assemble(&ctx, work, scene.drone.position, passes(Some(costs))).unwrap();
        assert_eq!(result.braking, None);
        assert_eq!(result.final_costs, costs);
        assert_eq!(result.trajectory.positions[0], scene.drone.position);
        assert_eq!(result.trajectory.velocities[0], scene.drone.velocity);
        assert!(result.collision_free);
        assert_eq!((result.iterations, result.safety_rounds), (7, 2));
    }

    #[test]
    fn without_a_valid_plan_the_result_brakes_and_says_why() {
        let scene = Scene::open();
        let mut planner = scene.planner(PlannerConfig::default());
        let (ctx, work, _) = planner.prepare(&scene.request(), None, None).unwrap();
        let result = assemble(&ctx, work, scene.drone.position, passes(None)).unwrap();
        let rejection = result.braking.expect("a braking trajectory");
        assert_eq!(rejection.reason, Rejected::ExceedsLimits);
        assert_eq!(rejection.min_clearance_m, 1.5);
        assert_eq!(result.trajectory.positions[0], scene.drone.position);
        assert!(result.limits.within_limits);
        // It slows the drone down.
        let last = result.trajectory.velocities.last().unwrap();
        assert!(last.norm() < scene.drone.velocity.norm());
    }

    #[test]
    fn a_plan_that_is_not_finite_is_refused() {
        let scene = Scene::open();
        let mut planner = scene.planner(PlannerConfig::default());
        let (ctx, work, _) = planner.prepare(&scene.request(), None, None).unwrap();
        work.best.copy_from_slice(&work.xi);
        work.best[30] = f64::NAN;
        let result = assemble(
            &ctx,
            work,
            scene.drone.position,
            passes(Some(Default::default())),
        );
        assert_eq!(result, Err(PlanError::NotFinite { what: "plan" }));
    }
}

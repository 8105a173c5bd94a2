//! The sixth phase: the visibility pass. Where the best plan loses sight of the actor, raise
//! those points' occlusion weight and descend again from it. A result replaces the plan only if
//! it is within the limits, keeps the clearance margin and hides the actor at fewer points, so
//! the pass never trades safety (or the margin) for the view; a round that does not ends it.

use nalgebra::Vector3;

use super::context::PlanContext;
use super::safety_pass::Progress;
use super::workspace::Workspace;
use super::CostBreakdown;
use crate::cost::point;
use crate::optimizer::StopReason;
use crate::sdf::SignedDistanceMap;
use crate::sight::line_of_sight_is_clear;

/// How long, s, replans skip the visibility pass for points a round failed to bring into view.
const UNSEEN_MEMORY_S: f64 = 1.0;

/// The times of the points a visibility round could not bring into view, and when that was:
/// replans of a plan whose hidden points a round just failed to bring into view do not retry
/// those same points (at 5 Hz that would spend a round on every replan); a cold plan, a new
/// hidden point or the memory's expiry tries again.
#[derive(Debug, Clone)]
pub(super) struct UnseenMemory {
    times: Vec<f64>,
    at: f64,
}

impl UnseenMemory {
    pub fn new(n: usize) -> Self {
        Self {
            times: Vec::with_capacity(n),
            at: f64::NEG_INFINITY,
        }
    }

    /// Whether a warm replan at `t0` whose `hidden` points (spaced `dt`) were all remembered
    /// within the memory's time skips the pass.
    fn remembers(&self, t0: f64, dt: f64, hidden: &[bool]) -> bool {
        t0 - self.at < UNSEEN_MEMORY_S
            && (0..hidden.len()).filter(|&i| hidden[i]).all(|i| {
                let t = t0 + i as f64 * dt;
                self.times.iter().any(|&u| (u - t).abs() <= 0.5 * dt)
            })
    }

    /// Remembers the `hidden` points of a plan at `t0`.
    fn remember(&mut self, t0: f64, dt: f64, hidden: &[bool]) {
        self.times.clear();
        self.times.extend(
            (0..hidden.len())
                .filter(|&i| hidden[i])
                .map(|i| t0 + i as f64 * dt),
        );
        self.at = t0;
    }
}

/// Runs the visibility pass from the best plan in `work.best` (costs `best`) and returns its
/// rounds. Guarantees: `work.best` and `best` change only to a plan within the limits that
/// keeps [`PlanContext::needed`] and hides the actor at fewer points; `work.hidden` marks the
/// best plan's hidden points whenever the pass ran. Off when the occlusion cost is, or with no
/// visibility rounds configured.
#[allow(clippy::too_many_arguments)]
pub(super) fn visibility_pass(
    ctx: &PlanContext,
    work: &mut Workspace,
    memory: &mut UnseenMemory,
    warm: bool,
    limit_factor: f64,
    best: &mut Option<CostBreakdown>,
    progress: &mut Progress,
) -> usize {
    let (config, safety) = (ctx.config, ctx.config.safety);
    if !(config.costs.occlusion && safety.visibility_rounds > 0) {
        return 0;
    }
    let (n, dt) = (config.points, config.dt_s);
    let (actor, actor_radius) = (&ctx.targets.actor, config.actor_radius_m);
    let objective = ctx.objective(None, None, 1.0);
    let mut hidden = hidden_points(ctx.map, &work.best, actor, actor_radius, &mut work.hidden);
    work.occlusion_weights.fill(1.0);
    work.xi.copy_from_slice(&work.best);
    let remembered = warm && memory.remembers(ctx.t0, dt, &work.hidden[..n]);
    // `work.hidden` marks the best plan's hidden points throughout: the descent always
    // continues from the best plan, and a round's plan is checked into `candidate_hidden`,
    // swapped in when it replaces the best.
    let mut rounds = 0;
    while !remembered && hidden > 0 && rounds < safety.visibility_rounds {
        if ctx.out_of_time(progress.stop) {
            progress.stop = StopReason::Budget;
            break;
        }
        rounds += 1;
        for (w, &h) in work.occlusion_weights.iter_mut().zip(&work.hidden) {
            if h {
                *w *= safety.weight_factor;
            }
        }
        let weighted = ctx.objective(
            Some(&work.point_weights),
            Some(&work.occlusion_weights),
            limit_factor,
        );
        let outcome =
            ctx.descent(&ctx.round)
                .run(&mut work.xi, &mut work.buffers, &mut |xi, grad| {
                    weighted.total(xi, grad)
                });
        progress.iterations += outcome.iterations;
        if outcome.stop == StopReason::Budget {
            progress.stop = StopReason::Budget;
        }
        let (clearance, check) = work.project_and_check(ctx);
        let now_hidden = hidden_points(
            ctx.map,
            &work.candidate,
            actor,
            actor_radius,
            &mut work.candidate_hidden,
        );
        let clear = clearance >= ctx.needed || !config.costs.obstacle;
        if !(clear && check.within_limits && now_hidden < hidden) {
            // No progress: a sight line this round could not clear will not clear with the
            // weight raised again. The best plan's hidden points are remembered.
            memory.remember(ctx.t0, dt, &work.hidden[..n]);
            break;
        }
        *best = Some(objective.evaluate(&work.candidate, &mut work.scratch_grad));
        work.best.copy_from_slice(&work.candidate);
        std::mem::swap(&mut work.hidden, &mut work.candidate_hidden);
        hidden = now_hidden;
        work.xi.copy_from_slice(&work.candidate);
    }
    rounds
}

/// Marks in `hidden` the points of `xi` (after the pinned start) whose line of sight to the
/// actor enters the map, and counts them.
fn hidden_points(
    map: &SignedDistanceMap,
    xi: &[f64],
    actor: &[Vector3<f64>],
    actor_radius_m: f64,
    hidden: &mut [bool],
) -> usize {
    let mut count = 0;
    for (i, (h, a)) in hidden.iter_mut().zip(actor).enumerate() {
        *h = i > 0 && !line_of_sight_is_clear(map, &point(xi, i), a, actor_radius_m);
        count += usize::from(*h);
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::test_scene::Scene;

    #[test]
    fn a_point_behind_a_sphere_is_hidden_and_the_pinned_start_never_is() {
        let scene = Scene::with_spheres(&[([0.0, 5.0, 1.0], 1.0)]);
        let actor = [Vector3::new(0.0, 0.0, 1.0); 3];
        // Point 0 and 1 behind the sphere, point 2 beside it.
        let xi = [0.0, 10.0, 1.0, 0.0, 10.0, 1.0, 8.0, 10.0, 1.0];
        let mut hidden = [false; 3];
        let count = hidden_points(&scene.map, &xi, &actor, 0.5, &mut hidden);
        assert_eq!((count, hidden), (1, [false, true, false]));
    }

    #[test]
    fn a_replan_skips_the_points_a_round_just_failed_to_bring_into_view_for_a_second() {
        let mut memory = UnseenMemory::new(4);
        memory.remember(0.0, 0.1, &[false, false, false, true]);
        // 0.2 s later the point at t = 0.3 s is index 1.
        assert!(memory.remembers(0.2, 0.1, &[false, true, false, false]));
        // A point the round did not fail on.
        assert!(!memory.remembers(0.2, 0.1, &[false, true, true, false]));
        // Past the memory's second.
        assert!(!memory.remembers(1.2, 0.1, &[false, false, false, false]));
    }

    #[test]
    fn the_pass_is_off_without_the_occlusion_cost() {
        let scene = Scene::with_spheres(&[([0.0, 5.0, 1.0], 1.0)]);
        let mut config = crate::planner::PlannerConfig::default();
        config.costs.occlusion = false;
        let mut planner = scene.planner(config);
        let (ctx, work, memory) = planner.prepare(&scene.request(), None, None).unwrap();
        work.best.copy_from_slice(&work.xi);
        let mut progress = Progress {
            iterations: 0,
            stop: StopReason::IterationCap,
        };
        let mut best = None;
        let rounds = visibility_pass(&ctx, work, memory, false, 1.0, &mut best, &mut progress);
        assert_eq!((rounds, progress.iterations, best), (0, 0, None));
    }
}

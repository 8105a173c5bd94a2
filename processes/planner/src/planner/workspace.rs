//! The buffers a plan's phases write, allocated once per planner: the descent's iterate and
//! working memory, the projected candidate and the best valid plan, and the passes' per-point
//! weights and sight checks.

use nalgebra::Vector3;

use super::context::PlanContext;
use crate::feasible;
use crate::optimizer::DescentBuffers;
use crate::safety::path_clearance;
use crate::trajectory::{LimitCheck, TimedTrajectory};

#[derive(Debug)]
pub(super) struct Workspace {
    /// The descent's iterate, flat (x, y, z per point).
    pub xi: Vec<f64>,
    pub buffers: DescentBuffers,
    /// Gradient output of evaluations whose gradient nobody reads.
    pub scratch_grad: Vec<f64>,
    /// The descent's plan projected within the limits, the best valid one so far, and the
    /// candidate differentiated for its limit check.
    pub candidate: Vec<f64>,
    pub best: Vec<f64>,
    pub checked: TimedTrajectory,
    /// The safety pass's multipliers of each point's obstacle term.
    pub point_weights: Vec<f64>,
    /// The visibility pass's multipliers of each point's occlusion term, which points of the
    /// best plan do not see the actor, and which of a round's plan do not.
    pub occlusion_weights: Vec<f64>,
    pub hidden: Vec<bool>,
    pub candidate_hidden: Vec<bool>,
}

impl Workspace {
    pub fn new(n: usize, dt: f64) -> Self {
        Self {
            xi: vec![0.0; 3 * n],
            buffers: DescentBuffers::new(n),
            scratch_grad: vec![0.0; 3 * n],
            candidate: vec![0.0; 3 * n],
            best: vec![0.0; 3 * n],
            checked: TimedTrajectory::from_positions(0.0, dt, vec![Vector3::zeros(); n]),
            point_weights: vec![1.0; n],
            occlusion_weights: vec![1.0; n],
            hidden: vec![false; n],
            candidate_hidden: vec![false; n],
        }
    }

    /// Projects the descent's iterate `xi` within the limits into `candidate` (from the
    /// drone's state), differentiates it into `checked`, and returns its clearance from the
    /// map and its limit check.
    pub fn project_and_check(&mut self, ctx: &PlanContext) -> (f64, LimitCheck) {
        let (dt, limits) = (ctx.config.dt_s, &ctx.config.limits);
        feasible::project(&self.xi, ctx.v0, dt, limits, &mut self.candidate);
        let clearance = path_clearance(ctx.map, &self.candidate);
        self.checked
            .set_from_start(ctx.t0, dt, ctx.v0, &self.candidate);
        (clearance, self.checked.check_limits(limits))
    }
}

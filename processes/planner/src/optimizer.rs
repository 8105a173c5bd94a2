//! Algorithm 1 of the paper: covariant gradient descent (Ratliff et al. 2009) with the metric
//! `M = A_smooth + λ3 A_shot`, factored once outside the loop:
//!
//! ```text
//! for i = 0..=i_max:
//!     if (∇J^T M^-1 ∇J)^2 / 2 < ε0  or  J(ξ_{i-1}) - J(ξ_i) < ε1: return ξ_i
//!     ξ_{i+1} = ξ_i - (1/η) M^-1 ∇J(ξ_i)
//! ```
//!
//! The paper prints the second test as `J(ξ_i) - J(ξ_{i-1}) < ε1`, which any decrease would
//! satisfy; it is read here as "the cost decreased by less than ε1" (`0 <= decrease < ε1`).
//! A fixed step can overshoot where the obstacle and occlusion terms are steep, which the paper
//! leaves open; here a step that *raises* the cost is undone and `η` doubled (a backtracking step
//! that keeps the descent monotone), and it counts as an iteration. A step that lowers it lowers
//! `η` by 10 %, down to half the configured `η`: where the terms are gentle the descent
//! lengthens its stride instead of crawling at the step the steepest place needed (at 40
//! spheres: 130 -> 108 iterations per cold plan, 65 -> 43 per warm replan in Table 1, with the
//! same visibility and no collision).
//! An optional relative rule (`min_relative_decrease` over `relative_window` steps) also stops
//! the descent once the cost has fallen by less than that share of itself over the last
//! `relative_window` kept steps: a plateau that still sheds more than `ε1` per step (the
//! absolute test scales with nothing) is then ended instead of run to the cap.
//! The descent is anytime: given a deadline it stops at the first iteration that starts past
//! it, with the best iterate so far (the descent is monotone, so that is the last one).

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::banded::BandedCholesky;

/// Factor on `η` after a step that lowered the cost.
const ETA_DECAY: f64 = 0.9;
/// `η` never falls below this share of the configured one.
const ETA_FLOOR: f64 = 0.5;

/// Step size and stopping rules.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerConfig {
    /// `η`: the step is `1/η` times the covariant gradient (1 would be a Newton step on the
    /// quadratic terms alone; the obstacle and occlusion terms need shorter steps).
    pub eta: f64,
    /// `i_max`.
    pub max_iterations: usize,
    /// `ε0`, on `(∇J^T M^-1 ∇J)^2 / 2`.
    pub min_metric_gradient: f64,
    /// `ε1`, on the decrease of `J` over one iteration.
    pub min_cost_decrease: f64,
    /// Stop when `J` fell by less than this share of itself over the last `relative_window`
    /// kept steps; 0 turns the rule off. The planner applies it to its main descent only (see
    /// [`crate::planner`]).
    pub min_relative_decrease: f64,
    /// Kept steps the relative decrease is measured over.
    pub relative_window: usize,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            eta: 8.0,
            max_iterations: 100,
            min_metric_gradient: 1e-10,
            min_cost_decrease: 1e-3,
            min_relative_decrease: 3e-3,
            relative_window: 5,
        }
    }
}

/// Why the descent stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The covariant gradient norm fell below `ε0`.
    GradientConverged,
    /// The cost decreased by less than `ε1`.
    CostConverged,
    /// The cost decreased by less than `min_relative_decrease` of itself over
    /// `relative_window` kept steps.
    RelativeCostConverged,
    /// `max_iterations` steps were taken.
    IterationCap,
    /// The planner's time budget was spent.
    Budget,
}

/// Working memory of a [`Descent`], sized once for a trajectory of `n` points.
#[derive(Debug, Clone)]
pub struct DescentBuffers {
    grad: Vec<f64>,
    step: Vec<f64>,
    previous: Vec<f64>,
    /// The gradient at `previous`, restored with it when a step is undone (the objective is a
    /// pure function of the trajectory, so evaluating it there again would give these values).
    previous_grad: Vec<f64>,
    /// The cost after each kept step (and at the start), for the relative rule.
    kept_costs: Vec<f64>,
    /// `η` when the last descent returned, for [`StepSize::Reached`].
    last_eta: f64,
}

impl DescentBuffers {
    pub fn new(n: usize) -> Self {
        Self {
            grad: vec![0.0; 3 * n],
            step: vec![0.0; 3 * n],
            previous: vec![0.0; 3 * n],
            previous_grad: vec![0.0; 3 * n],
            kept_costs: Vec::new(),
            last_eta: f64::NAN,
        }
    }
}

/// Result of one descent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DescentOutcome {
    /// Steps taken (and kept).
    pub iterations: usize,
    pub stop: StopReason,
    /// `J` of the returned trajectory.
    pub cost: f64,
}

/// The step size a descent from an evaluated start begins with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepSize {
    /// The configured `η`.
    Configured,
    /// The one the last descent on the buffers reached: a descent the relative rule ended and
    /// that is resumed so, with the rule off and for at most the iterations it has left, takes
    /// exactly the steps it would have taken without the rule.
    Reached,
}

/// One descent's fixed inputs: `metric` is the factor of `M` over the free points `1..n`,
/// shared by x, y and z; past `deadline` no further step is taken. Every descent minimises an
/// objective (value, and gradient added into its second argument; the first point's gradient
/// is ignored) from `xi` in place.
#[derive(Debug, Clone, Copy)]
pub struct Descent<'a> {
    pub metric: &'a BandedCholesky,
    pub config: &'a OptimizerConfig,
    pub deadline: Option<Instant>,
}

impl Descent<'_> {
    /// Descends from `xi`, evaluating the objective there first.
    pub fn run(
        &self,
        xi: &mut [f64],
        buffers: &mut DescentBuffers,
        objective: &mut impl FnMut(&[f64], &mut [f64]) -> f64,
    ) -> DescentOutcome {
        let cost = evaluate(objective, xi, &mut buffers.grad);
        self.run_evaluated(xi, cost, StepSize::Configured, buffers, objective)
    }

    /// [`Self::run`] from a start the caller has evaluated already: `cost` is the objective at
    /// `xi`, and its gradient was written into [`start_gradient`]'s buffer (or is still there
    /// from the last descent on `buffers`, which returned with `xi` and `cost`, to resume it).
    pub fn run_evaluated(
        &self,
        xi: &mut [f64],
        cost: f64,
        step: StepSize,
        buffers: &mut DescentBuffers,
        objective: &mut impl FnMut(&[f64], &mut [f64]) -> f64,
    ) -> DescentOutcome {
        let mut eta = match step {
            StepSize::Configured => self.config.eta,
            StepSize::Reached => buffers.last_eta,
        };
        let outcome = self.descend_from(xi, cost, &mut eta, buffers, objective);
        buffers.last_eta = eta;
        outcome
    }

    fn descend_from(
        &self,
        xi: &mut [f64],
        mut cost: f64,
        eta: &mut f64,
        buffers: &mut DescentBuffers,
        objective: &mut impl FnMut(&[f64], &mut [f64]) -> f64,
    ) -> DescentOutcome {
        let Self {
            metric,
            config,
            deadline,
        } = *self;
        let DescentBuffers {
            grad,
            step,
            previous,
            previous_grad,
            kept_costs,
            ..
        } = buffers;
        let mut previous_cost = f64::INFINITY;
        let (relative, window) = (config.min_relative_decrease > 0.0, config.relative_window);
        kept_costs.clear();
        if relative {
            // Sized once: clearing keeps the capacity for the next descent.
            kept_costs.reserve(config.max_iterations + 1);
            kept_costs.push(cost);
        }
        for i in 0..=config.max_iterations {
            if i > 0 {
                let decrease = previous_cost - cost;
                if decrease < 0.0 || !cost.is_finite() {
                    xi.copy_from_slice(previous);
                    grad.copy_from_slice(previous_grad);
                    cost = previous_cost;
                    *eta *= 2.0;
                } else if decrease < config.min_cost_decrease {
                    return DescentOutcome {
                        iterations: i,
                        stop: StopReason::CostConverged,
                        cost,
                    };
                } else {
                    *eta = (*eta * ETA_DECAY).max(ETA_FLOOR * config.eta);
                    if relative {
                        kept_costs.push(cost);
                        let kept = kept_costs.len();
                        if kept > window
                            && kept_costs[kept - 1 - window] - cost
                                < config.min_relative_decrease * cost.abs()
                        {
                            return DescentOutcome {
                                iterations: i,
                                stop: StopReason::RelativeCostConverged,
                                cost,
                            };
                        }
                    }
                }
            }
            step.copy_from_slice(grad);
            metric.solve_xyz(&mut step[3..]);
            let metric_norm: f64 = grad[3..].iter().zip(&step[3..]).map(|(g, s)| g * s).sum();
            if metric_norm * metric_norm / 2.0 < config.min_metric_gradient {
                return DescentOutcome {
                    iterations: i,
                    stop: StopReason::GradientConverged,
                    cost,
                };
            }
            if i == config.max_iterations {
                break;
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return DescentOutcome {
                    iterations: i,
                    stop: StopReason::Budget,
                    cost,
                };
            }
            previous.copy_from_slice(xi);
            previous_grad.copy_from_slice(grad);
            previous_cost = cost;
            let inv_eta = 1.0 / *eta;
            for (x, s) in xi[3..].iter_mut().zip(&step[3..]) {
                *x -= inv_eta * s;
            }
            cost = evaluate(objective, xi, grad);
        }
        DescentOutcome {
            iterations: config.max_iterations,
            stop: StopReason::IterationCap,
            cost,
        }
    }
}

/// Zeroes and returns the gradient buffer, for a caller that evaluates the objective at the
/// start itself and then calls [`Descent::run_evaluated`].
pub fn start_gradient(buffers: &mut DescentBuffers) -> &mut [f64] {
    buffers.grad.fill(0.0);
    &mut buffers.grad
}

fn evaluate(
    objective: &mut impl FnMut(&[f64], &mut [f64]) -> f64,
    xi: &[f64],
    grad: &mut [f64],
) -> f64 {
    grad.fill(0.0);
    objective(xi, grad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::banded::BandedSymmetric;

    fn without_deadline<'a>(
        metric: &'a BandedCholesky,
        config: &'a OptimizerConfig,
    ) -> Descent<'a> {
        Descent {
            metric,
            config,
            deadline: None,
        }
    }

    /// Stops only at `max_iterations` steps (the relative rule off).
    fn only_the_cap(max_iterations: usize) -> OptimizerConfig {
        OptimizerConfig {
            max_iterations,
            min_metric_gradient: 0.0,
            min_cost_decrease: 0.0,
            min_relative_decrease: 0.0,
            ..OptimizerConfig::default()
        }
    }

    /// `config` with the relative rule at 1e-4 over 5 steps.
    fn with_the_relative_rule(config: OptimizerConfig) -> OptimizerConfig {
        OptimizerConfig {
            min_relative_decrease: 1e-4,
            relative_window: 5,
            ..config
        }
    }

    /// A quadratic `1/2 Σ_i m_ii (x_i - t_i)^2` with `M` its own metric converges in one step.
    #[test]
    fn descent_with_the_exact_hessian_as_metric_converges_in_one_step() {
        let n = 6;
        let mut m = BandedSymmetric::zeros(n - 1, 2);
        for i in 0..n - 1 {
            m.add(i, i, 2.0 + i as f64);
        }
        let metric = BandedCholesky::factor(&m).unwrap();
        let target: Vec<f64> = (0..3 * n).map(|k| k as f64 * 0.5).collect();
        let mut xi = vec![0.0; 3 * n];
        let mut objective = |x: &[f64], g: &mut [f64]| {
            let mut v = 0.0;
            for k in 3..x.len() {
                let w = 2.0 + (k / 3 - 1) as f64;
                v += 0.5 * w * (x[k] - target[k]).powi(2);
                g[k] += w * (x[k] - target[k]);
            }
            v
        };
        let out = Descent {
            metric: &metric,
            config: &OptimizerConfig {
                eta: 1.0,
                ..OptimizerConfig::default()
            },
            deadline: None,
        }
        .run(&mut xi, &mut DescentBuffers::new(n), &mut objective);
        assert!(out.cost < 1e-20, "{out:?}");
        assert!(out.iterations <= 2, "{out:?}");
        assert!(xi[..3].iter().all(|&x| x == 0.0), "pinned point moved");
    }

    #[test]
    fn steps_that_raise_the_cost_are_undone_so_the_descent_never_gets_worse() {
        let n = 5;
        let mut m = BandedSymmetric::zeros(n - 1, 2);
        for i in 0..n - 1 {
            m.add(i, i, 1e-3);
        }
        let metric = BandedCholesky::factor(&m).unwrap();
        // A stiff quartic: the first full steps overshoot wildly.
        let mut objective = |x: &[f64], g: &mut [f64]| {
            let mut v = 0.0;
            for k in 3..x.len() {
                v += (x[k] - 1.0).powi(4);
                g[k] += 4.0 * (x[k] - 1.0).powi(3);
            }
            v
        };
        let mut xi = vec![3.0; 3 * n];
        let start = objective(&xi, &mut vec![0.0; 3 * n]);
        let out = without_deadline(&metric, &OptimizerConfig::default()).run(
            &mut xi,
            &mut DescentBuffers::new(n),
            &mut objective,
        );
        assert!(out.cost < 1e-2 * start, "{out:?}");
        assert!((objective(&xi, &mut vec![0.0; 3 * n]) - out.cost).abs() < 1e-12);
    }

    #[test]
    fn a_spent_budget_stops_the_descent_before_its_next_step() {
        let n = 5;
        let mut m = BandedSymmetric::zeros(n - 1, 2);
        for i in 0..n - 1 {
            m.add(i, i, 1.0);
        }
        let metric = BandedCholesky::factor(&m).unwrap();
        let mut objective = |x: &[f64], g: &mut [f64]| {
            let mut v = 0.0;
            for k in 3..x.len() {
                v += 0.5 * (x[k] - 1.0).powi(2);
                g[k] += x[k] - 1.0;
            }
            v
        };
        let mut xi = vec![3.0; 3 * n];
        let out = Descent {
            metric: &metric,
            config: &OptimizerConfig::default(),
            deadline: Some(Instant::now()),
        }
        .run(&mut xi, &mut DescentBuffers::new(n), &mut objective);
        assert_eq!((out.stop, out.iterations), (StopReason::Budget, 0));
        assert!(xi.iter().all(|&x| x == 3.0), "no step past the deadline");
    }

    /// A slowly converging problem: a quadratic whose metric underestimates its curvature on
    /// the later points by 100x, so the descent sheds a small share of the cost per step.
    fn slow_quadratic() -> (BandedCholesky, impl FnMut(&[f64], &mut [f64]) -> f64) {
        let n = 8;
        let mut m = BandedSymmetric::zeros(n - 1, 2);
        for i in 0..n - 1 {
            m.add(i, i, 1.0);
        }
        let metric = BandedCholesky::factor(&m).unwrap();
        let objective = |x: &[f64], g: &mut [f64]| {
            let mut v = 0.0;
            for k in 3..x.len() {
                let w = if k < 12 { 4.0 } else { 0.04 };
                v += 0.5 * w * (x[k] - 1.0).powi(2) + 0.5 * (x[k] - 1.0).powi(4);
                g[k] += w * (x[k] - 1.0) + 2.0 * (x[k] - 1.0).powi(3);
            }
            v + 1.0
        };
        (metric, objective)
    }

    fn descend(config: &OptimizerConfig, xi: &mut [f64]) -> DescentOutcome {
        let (metric, mut objective) = slow_quadratic();
        let mut buffers = DescentBuffers::new(xi.len() / 3);
        Descent {
            metric: &metric,
            config,
            deadline: None,
        }
        .run(xi, &mut buffers, &mut objective)
    }

    #[test]
    fn the_relative_rule_ends_a_slow_tail_early_within_a_percent_of_the_cost_at_the_cap() {
        let capped = only_the_cap(300);
        let relative = with_the_relative_rule(capped);
        let (mut a, mut b) = (vec![3.0; 24], vec![3.0; 24]);
        let full = descend(&capped, &mut a);
        let early = descend(&relative, &mut b);
        assert_eq!(full.stop, StopReason::IterationCap, "{full:?}");
        assert_eq!(early.stop, StopReason::RelativeCostConverged, "{early:?}");
        assert!(
            early.iterations < full.iterations / 2,
            "{early:?} vs {full:?}"
        );
        assert!(early.cost <= full.cost * 1.01, "{early:?} vs {full:?}");
    }

    #[test]
    fn a_converged_warm_start_stops_after_one_window_with_the_relative_rule_only() {
        let config = only_the_cap(300);
        let mut xi = vec![3.0; 24];
        descend(&config, &mut xi);
        let warm = xi.clone();
        let again = descend(&config, &mut xi);
        assert_eq!(again.stop, StopReason::IterationCap, "{again:?}");
        let mut xi = warm;
        let relative = with_the_relative_rule(config);
        let early = descend(&relative, &mut xi);
        assert_eq!(
            (early.stop, early.iterations),
            (StopReason::RelativeCostConverged, 5),
            "{early:?}"
        );
        assert!(early.cost <= again.cost * 1.001, "{early:?} vs {again:?}");
    }

    #[test]
    fn a_relative_stop_resumed_without_the_rule_takes_the_steps_the_rule_cut_off() {
        let (metric, mut objective) = slow_quadratic();
        let capped = only_the_cap(200);
        let mut full = vec![3.0; 24];
        let mut buffers = DescentBuffers::new(8);
        let whole = without_deadline(&metric, &capped).run(&mut full, &mut buffers, &mut objective);
        let relative = OptimizerConfig {
            min_relative_decrease: 1e-4,
            ..capped
        };
        let mut xi = vec![3.0; 24];
        let mut buffers = DescentBuffers::new(8);
        let early = without_deadline(&metric, &relative).run(&mut xi, &mut buffers, &mut objective);
        assert_eq!(early.stop, StopReason::RelativeCostConverged, "{early:?}");
        let rest = OptimizerConfig {
            max_iterations: capped.max_iterations - early.iterations,
            ..capped
        };
        let resumed = without_deadline(&metric, &rest).run_evaluated(
            &mut xi,
            early.cost,
            StepSize::Reached,
            &mut buffers,
            &mut objective,
        );
        assert_eq!(early.iterations + resumed.iterations, whole.iterations);
        assert_eq!((resumed.stop, resumed.cost), (whole.stop, whole.cost));
        assert_eq!(xi, full, "the resumed descent ended elsewhere");
    }
}

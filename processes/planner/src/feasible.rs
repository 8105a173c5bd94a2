//! Making a plan flyable: the projection the planner runs after the descent, and the braking
//! trajectory it publishes when no plan is both collision-free and within the limits.
//!
//! The limit cost (`cost::limits`) steers the descent toward plans within the vehicle's
//! speed, acceleration and jerk, but a penalty only discourages: where the occlusion or the
//! shot term pull harder (typically in the first few tenths of a second, turning away from
//! the drone's velocity), a little excess is left. [`project`] removes it by re-integrating the
//! plan from the drone's position and velocity with a tracking law whose acceleration is clamped
//! to the limits at every step, so its output is within them by construction and equal to the
//! plan wherever the plan already was.

use nalgebra::Vector3;

use crate::cost::point;
use crate::trajectory::{DynamicLimits, TimedTrajectory};

/// [s] time constant of the tracking law's return to the plan after a clamp: short enough that
/// the projected plan rejoins the descent's within about a second, long enough that the return
/// itself does not hit the acceleration limit for deviations of a few decimetres.
const TRACKING_TIME_CONSTANT_S: f64 = 0.3;

/// The projection and the braking profile aim this far inside the limits, so the check's
/// rounding never fails a trajectory built to be within them.
const INSIDE_LIMITS: f64 = 0.999;

/// Alternating projections of one acceleration onto the limits' balls, at most.
const CLAMP_ROUNDS: usize = 30;

/// Re-integrates the plan `xi` (flat, point 0 the drone's position) from the drone's velocity
/// `start_velocity` into `out` (the same length), each point's acceleration clamped to `limits`.
///
/// Step `i` chooses the acceleration `a_i` between the segments into and out of point `i`
/// (the check's second difference, `a₀` from the drone's velocity): the plan's own
/// acceleration there plus a critically damped correction of the position and velocity error,
/// both poles at `exp(-dt/τ)`, then clamped to `|a| <= a_max`, `|a - a_{i-1}| <= j_max dt` and
/// `|u_{i-1} + a dt| <= v_max`, three balls in acceleration space (alternating projections).
/// Where no clamp acts the correction is zero and `out` is `xi`. The speed limit is
/// anticipated: an acceleration that still pushes the speed up must be ramped down at the jerk
/// limit, which adds `a_r²/(2 j_max)` of speed on the way, so that margin is kept below the
/// limit (else a plan at full speed and full acceleration leaves no acceleration within all
/// three balls, and the projection would break the jerk limit).
pub fn project(
    xi: &[f64],
    start_velocity: Vector3<f64>,
    dt: f64,
    limits: &DynamicLimits,
    out: &mut [f64],
) {
    let n = xi.len() / 3;
    let lim = limits.scaled(INSIDE_LIMITS);
    let lambda = (-dt / TRACKING_TIME_CONSTANT_S).exp();
    let (kp, kd) = (
        (1.0 - lambda).powi(2) / (dt * dt),
        (1.0 - lambda * lambda) / dt,
    );
    out[..3].copy_from_slice(&xi[..3]);
    let mut q = point(xi, 0);
    let (mut u_prev, mut w_prev) = (start_velocity, start_velocity);
    let mut a_prev: Option<Vector3<f64>> = None;
    for i in 0..n - 1 {
        let w = (point(xi, i + 1) - point(xi, i)) / dt;
        let wanted = (w - w_prev) / dt - (q - point(xi, i)) * kp - (u_prev - w_prev) * kd;
        let a = clamp(wanted, a_prev, u_prev, dt, &lim);
        let u = u_prev + a * dt;
        q += u * dt;
        out[3 * (i + 1)..3 * (i + 1) + 3].copy_from_slice(q.as_slice());
        (u_prev, w_prev, a_prev) = (u, w, Some(a));
    }
}

/// The acceleration nearest `wanted` (as alternating projections find it) within the
/// acceleration limit, the jerk limit from `previous` (none at the first point: the drone's
/// acceleration is not known) and the speed limit after a step from `velocity`.
fn clamp(
    wanted: Vector3<f64>,
    previous: Option<Vector3<f64>>,
    velocity: Vector3<f64>,
    dt: f64,
    lim: &DynamicLimits,
) -> Vector3<f64> {
    let mut balls = [
        (-velocity / dt, lim.max_speed_m_s / dt),
        (Vector3::zeros(), lim.max_acceleration_m_s2),
        (previous.unwrap_or_default(), lim.max_jerk_m_s3 * dt),
    ];
    if previous.is_none() {
        balls[2].1 = f64::INFINITY;
    }
    let inside = |a: &Vector3<f64>| balls.iter().all(|(c, r)| (a - c).norm() <= *r);
    let mut a = wanted;
    for _ in 0..CLAMP_ROUNDS {
        if inside(&a) {
            break;
        }
        for (centre, radius) in &balls {
            let d = a - centre;
            let norm = d.norm();
            if norm > *radius {
                a = centre + d * (radius / norm);
            }
        }
    }
    // The speed after this step plus what ramping its outward acceleration down adds.
    let reserve = |a: &Vector3<f64>| {
        let u = velocity + a * dt;
        let outward = a.dot(&u.try_normalize(1e-12).unwrap_or_default()).max(0.0);
        u.norm() + outward * outward / (2.0 * lim.max_jerk_m_s3)
    };
    let (Some(previous), Some(along)) = (previous, velocity.try_normalize(1e-12)) else {
        return a;
    };
    if reserve(&a) <= lim.max_speed_m_s {
        return a;
    }
    // Blend toward the previous acceleration turned inward as far as the jerk limit allows
    // (within the jerk and acceleration balls, as `a` is), keeping as much of `a` as the
    // reserve allows.
    let safe = previous - along * balls[2].1;
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..CLAMP_ROUNDS {
        let mid = 0.5 * (lo + hi);
        if reserve(&safe.lerp(&a, mid)) <= lim.max_speed_m_s {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    safe.lerp(&a, lo)
}

/// A stop from the drone's position and velocity: straight along the velocity, the
/// deceleration ramped up and down at the jerk limit and held at most at the acceleration
/// limit (an S-curve), then at rest where it stopped for the rest of the `n` points.
///
/// The profile is continuous and within the limits at every instant, with zero acceleration
/// before the start; the trajectory's finite differences are weighted averages of its
/// derivatives over neighbouring points, so they are within the limits too (a drone faster than
/// the speed limit only slows down).
pub fn braking(
    t0: f64,
    dt: f64,
    n: usize,
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    limits: &DynamicLimits,
) -> TimedTrajectory {
    let lim = limits.scaled(INSIDE_LIMITS);
    let speed = velocity.norm();
    let direction = if speed > 0.0 {
        velocity / speed
    } else {
        Vector3::zeros()
    };
    let (a_max, j_max) = (lim.max_acceleration_m_s2, lim.max_jerk_m_s3);
    // Ramp time and constant-deceleration time.
    let (ramp, hold) = if speed >= a_max * a_max / j_max {
        (a_max / j_max, speed / a_max - a_max / j_max)
    } else {
        ((speed / j_max).sqrt(), 0.0)
    };
    let phases = [(ramp, -j_max), (hold, 0.0), (ramp, j_max)];
    let distance = |t: f64| {
        // Along the direction: (distance, speed, acceleration) integrated phase by phase.
        let (mut x, mut v, mut a, mut left) = (0.0, speed, 0.0, t);
        for (duration, jerk) in phases {
            let tau = left.min(duration);
            x += v * tau + a * tau * tau / 2.0 + jerk * tau.powi(3) / 6.0;
            v += a * tau + jerk * tau * tau / 2.0;
            a += jerk * tau;
            left -= tau;
            if left <= 0.0 {
                break;
            }
        }
        x
    };
    let positions = (0..n)
        .map(|i| position + direction * distance(i as f64 * dt))
        .collect();
    TimedTrajectory::from_start(t0, dt, velocity, positions)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `xi` projected, as a trajectory from `v0`.
    fn projected(xi: &[f64], v0: Vector3<f64>, dt: f64, limits: &DynamicLimits) -> TimedTrajectory {
        let mut out = vec![0.0; xi.len()];
        project(xi, v0, dt, limits, &mut out);
        let positions = out
            .chunks_exact(3)
            .map(Vector3::from_column_slice)
            .collect();
        TimedTrajectory::from_start(0.0, dt, v0, positions)
    }

    #[test]
    fn a_plan_within_the_limits_is_projected_onto_itself() {
        let (dt, v0) = (0.1, Vector3::new(2.0, 0.0, 0.0));
        let xi: Vec<f64> = (0..50)
            .flat_map(|i| {
                let t = i as f64 * dt;
                [2.0 * t, 0.3 * t * t, 1.0]
            })
            .collect();
        let mut out = vec![0.0; xi.len()];
        project(&xi, v0, dt, &DynamicLimits::default(), &mut out);
        for (a, b) in xi.iter().zip(&out) {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
    }

    #[test]
    fn a_sharp_turn_at_the_start_is_projected_within_the_limits() {
        // The drone flies east at 5 m/s; the plan goes north at once.
        let (dt, v0) = (0.1, Vector3::new(5.0, 0.0, 0.0));
        let xi: Vec<f64> = (0..101)
            .flat_map(|i| [0.0, 3.0 * i as f64 * dt, 2.0])
            .collect();
        let limits = DynamicLimits::default();
        let tr = projected(&xi, v0, dt, &limits);
        let check = tr.check_limits(&limits);
        assert!(check.within_limits, "{check:?}");
        assert_eq!(tr.positions[0], Vector3::new(0.0, 0.0, 2.0));
        assert_eq!(tr.velocities[0], v0);
        // It rejoins the plan.
        assert!((tr.positions[100] - point(&xi, 100)).norm() < 0.05);
    }

    #[test]
    fn a_plan_faster_than_the_speed_limit_is_projected_within_all_limits() {
        // The plan accelerates at 5 m/s² from 5 m/s to 10 m/s and holds it: the projection
        // must ease off before the speed limit, not hit it at full acceleration.
        let (dt, v0) = (0.1, Vector3::new(5.0, 0.0, 0.0));
        let xi: Vec<f64> = (0..101)
            .flat_map(|i| {
                let t = i as f64 * dt;
                let x = if t < 1.0 {
                    5.0 * t + 2.5 * t * t
                } else {
                    7.5 + 10.0 * (t - 1.0)
                };
                [x, 0.0, 2.0]
            })
            .collect();
        let limits = DynamicLimits::default();
        let check = projected(&xi, v0, dt, &limits).check_limits(&limits);
        assert!(check.within_limits, "{check:?}");
        assert!(check.max_speed_m_s > 7.0, "{check:?}");
    }

    #[test]
    fn braking_stops_within_the_limits_and_stays_stopped() {
        let limits = DynamicLimits::default();
        for speed in [0.0, 0.3, 2.0, 7.0, 9.0] {
            let v0 = Vector3::new(0.6, -0.8, 0.0) * speed;
            let tr = braking(5.0, 0.1, 101, Vector3::new(1.0, 2.0, 3.0), v0, &limits);
            let check = tr.check_limits(&limits);
            let last = tr.positions[100];
            assert!(
                tr.velocities[100].norm() < 1e-9,
                "{speed} m/s: still moving"
            );
            assert_eq!(tr.velocities[0], v0);
            assert_eq!(tr.positions[0], Vector3::new(1.0, 2.0, 3.0));
            assert!(
                check.max_acceleration_m_s2 <= limits.max_acceleration_m_s2
                    && check.max_jerk_m_s3 <= limits.max_jerk_m_s3,
                "{speed} m/s: {check:?}"
            );
            if speed <= limits.max_speed_m_s {
                assert!(check.within_limits, "{speed} m/s: {check:?}");
            }
            assert!((tr.positions[60] - last).norm() < 1e-9, "stopped by 6 s");
        }
    }
}

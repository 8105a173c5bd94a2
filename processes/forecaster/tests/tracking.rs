//! Behaviour of the forecaster on noisy synthetic tracks (seeded, so every run is the same).
//!
//! Unless a test says otherwise the fixes come at 5 Hz with white noise of 1.5 m per
//! horizontal axis and 3 m vertically (the simulator's consumer-GPS defaults), and the filter
//! runs with its default configuration (constant velocity, 0.1 m²/s³ horizontal white
//! acceleration, gate chi² 16.27, re-initialisation after 5 rejections, 5 s max gap).

use forecaster::{Fix, FixOutcome, Forecaster, ForecasterConfig, InvalidFix, MotionModel};
use nalgebra::Vector3;
use rand::{rngs::StdRng, SeedableRng};
use rand_distr::{Distribution, Normal};

const DT: f64 = 0.2;
const H_STD: f64 = 1.5;
const V_STD: f64 = 3.0;

/// Truth of an actor: position and velocity at time t.
type Truth = dyn Fn(f64) -> (Vector3<f64>, Vector3<f64>);

struct Gps {
    rng: StdRng,
    h: Normal<f64>,
    v: Normal<f64>,
}

impl Gps {
    fn new(seed: u64, h_std: f64) -> Self {
        Self {
            rng: StdRng::seed_from_u64(seed),
            h: Normal::new(0.0, h_std).unwrap(),
            v: Normal::new(0.0, V_STD).unwrap(),
        }
    }

    fn fix(&mut self, t: f64, p: Vector3<f64>, h_std: f64) -> Fix {
        let noise = Vector3::new(
            self.h.sample(&mut self.rng),
            self.h.sample(&mut self.rng),
            self.v.sample(&mut self.rng),
        );
        Fix {
            t_s: t,
            pos_enu_m: p + noise,
            h_std_m: h_std,
            v_std_m: V_STD,
        }
    }
}

/// Runs the default forecaster over `duration` s of `truth` and calls `check(t, truth_vel,
/// forecaster)` after every fix.
fn run(
    config: &ForecasterConfig,
    seed: u64,
    duration: f64,
    truth: &Truth,
    mut check: impl FnMut(f64, Vector3<f64>, &Forecaster),
) -> Forecaster {
    let mut f = Forecaster::new(config);
    let mut gps = Gps::new(seed, H_STD);
    let steps = (duration / DT).round() as usize;
    for k in 0..=steps {
        let t = k as f64 * DT;
        let (p, v) = truth(t);
        f.on_fix(&gps.fix(t, p, H_STD)).unwrap();
        check(t, v, &f);
    }
    f
}

/// The default configuration with the GPS taken as unbiased, as these fixes are.
fn unbiased_gps() -> ForecasterConfig {
    let mut config = ForecasterConfig::default();
    config.gps_bias.estimate = false;
    config
}

fn straight_walk(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let v = Vector3::new(
        1.5 * 30f64.to_radians().cos(),
        1.5 * 30f64.to_radians().sin(),
        0.0,
    );
    (Vector3::new(10.0, -5.0, 2.0) + v * t, v)
}

fn heading_error_deg(estimate: &Vector3<f64>, truth: &Vector3<f64>) -> f64 {
    let d = estimate.y.atan2(estimate.x) - truth.y.atan2(truth.x);
    d.sin().atan2(d.cos()).abs().to_degrees()
}

#[test]
fn filtered_velocity_converges_on_noisy_straight_walk() {
    // Bound: from 15 s on, the horizontal velocity error stays below 1 m/s at every fix, its
    // RMS is below 0.45 m/s and its mean (the bias a forecast would integrate) below 0.1 m/s
    // per axis. (Over 16 seeds: worst 0.63..0.86, RMS 0.30..0.36, mean under 0.05.)
    let config = ForecasterConfig::default();
    let (mut sum, mut sum_sq, mut n, mut worst) = (Vector3::zeros(), 0.0, 0.0, 0.0f64);
    let f = run(&config, 1, 60.0, &straight_walk, |t, v, f| {
        if t >= 15.0 {
            let err = f.estimate().unwrap().vel_enu_m_s - v;
            sum += err;
            sum_sq += err.xy().norm_squared();
            n += 1.0;
            worst = worst.max(err.xy().norm());
        }
    });
    let mean = sum / n;
    let rms = (sum_sq / n).sqrt();
    assert!(worst < 1.0, "worst velocity error {worst} m/s");
    assert!(rms < 0.45, "rms velocity error {rms} m/s");
    assert!(
        mean.x.abs() < 0.1 && mean.y.abs() < 0.1,
        "mean velocity error {mean:?}"
    );
    assert_eq!(f.counters().updated, 300);
}

#[test]
fn reported_covariance_is_consistent_with_actual_error() {
    // Normalised estimation error squared of the horizontal position, averaged over 45 s: 2
    // for a perfectly matched filter. A straight walk has no acceleration, so the filter's
    // process noise makes it a little conservative (1.1..1.8 over 16 seeds); accept 0.8..3.
    // These fixes have no bias, and the filter is told so (by default it allows a consumer
    // GPS's bias in the covariance: tests/fusion.rs checks that against a biased GPS).
    let config = unbiased_gps();
    let (mut nees, mut n) = (0.0, 0.0);
    run(&config, 2, 60.0, &straight_walk, |t, _, f| {
        if t >= 15.0 {
            let e = f.estimate().unwrap();
            let err = e.pos_enu_m.xy() - straight_walk(t).0.xy();
            let cov = e.pos_cov_m2.fixed_view::<2, 2>(0, 0).into_owned();
            nees += err.dot(&(cov.try_inverse().unwrap() * err));
            n += 1.0;
        }
    });
    let nees = nees / n;
    assert!((0.8..3.0).contains(&nees), "mean horizontal NEES {nees}");
}

#[test]
fn fifty_metre_outlier_is_rejected_and_counted() {
    let config = ForecasterConfig::default();
    let mut f = Forecaster::new(&config);
    let mut gps = Gps::new(3, H_STD);
    for k in 0..=150 {
        let t = k as f64 * DT;
        let (p, _) = straight_walk(t);
        let mut fix = gps.fix(t, p, H_STD);
        if k == 100 {
            fix.pos_enu_m += Vector3::new(50.0, 0.0, 0.0);
            assert_eq!(f.on_fix(&fix), Ok(FixOutcome::RejectedOutlier));
        } else {
            let expected = if k == 0 {
                FixOutcome::Initialised
            } else {
                FixOutcome::Updated
            };
            assert_eq!(f.on_fix(&fix), Ok(expected));
        }
        if k == 100 {
            // The rejected fix did not pull the estimate: it stays within 3 m of the truth.
            let err = (f.estimate().unwrap().pos_enu_m - p).xy().norm();
            assert!(err < 3.0, "position error after outlier {err} m");
        }
    }
    let c = f.counters();
    assert_eq!(c.rejected_outliers, 1);
    assert_eq!(c.updated, 149);
    assert_eq!(c.reinitialised_after_outliers, 0);
}

#[test]
fn persistent_jump_reinitialises_after_consecutive_rejections() {
    // The actor "teleports" 50 m at 20 s (for example a receiver re-acquisition that moves the
    // solution): the first 4 fixes after it are rejected, the 5th re-initialises the filter
    // there, and from then on it tracks again.
    let config = ForecasterConfig::default();
    let mut f = Forecaster::new(&config);
    let mut gps = Gps::new(4, H_STD);
    let mut outcomes = Vec::new();
    for k in 0..=200 {
        let t = k as f64 * DT;
        let (mut p, _) = straight_walk(t);
        if t >= 20.0 {
            p.y += 50.0;
        }
        outcomes.push(f.on_fix(&gps.fix(t, p, H_STD)).unwrap());
    }
    assert!(outcomes[101..104]
        .iter()
        .all(|o| *o == FixOutcome::RejectedOutlier));
    assert_eq!(outcomes[104], FixOutcome::ReinitialisedAfterOutliers);
    assert!(outcomes[105..].iter().all(|o| *o == FixOutcome::Updated));
    assert_eq!(f.counters().rejected_outliers, 4);
    let (mut truth, _) = straight_walk(40.0);
    truth.y += 50.0;
    let err = (f.estimate().unwrap().pos_enu_m - truth).xy().norm();
    assert!(err < 2.0, "position error 20 s after the jump {err} m");
}

fn walk_then_stop(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let v = Vector3::new(1.5, 0.0, 0.0);
    if t < 30.0 {
        (v * t, v)
    } else {
        (v * 30.0, Vector3::zeros())
    }
}

#[test]
fn stopped_actor_velocity_decays_to_near_zero() {
    // Bound: from 6 s after the stop the estimated horizontal speed averages below 0.4 m/s
    // and stays below 1 m/s at every fix, which is the filter's steady-state velocity noise
    // at this fix noise: the stop itself has been absorbed. (16 seeds: mean 0.24..0.35,
    // worst 0.54..0.85.)
    let config = ForecasterConfig::default();
    let (mut sum, mut n, mut worst) = (0.0, 0.0, 0.0f64);
    run(&config, 5, 60.0, &walk_then_stop, |t, _, f| {
        if t >= 36.0 {
            let speed = f.estimate().unwrap().vel_enu_m_s.xy().norm();
            sum += speed;
            n += 1.0;
            worst = worst.max(speed);
        }
    });
    assert!(worst < 1.0, "worst speed after stopping {worst} m/s");
    assert!(sum / n < 0.4, "mean speed after stopping {} m/s", sum / n);
}

fn walk_then_turn_left(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    if t < 30.0 {
        (Vector3::new(1.5 * t, 0.0, 0.0), Vector3::new(1.5, 0.0, 0.0))
    } else {
        (
            Vector3::new(45.0, 1.5 * (t - 30.0), 0.0),
            Vector3::new(0.0, 1.5, 0.0),
        )
    }
}

#[test]
fn ninety_degree_turn_is_followed() {
    // Bound: from 6 s after a sharp 90° turn at 1.5 m/s the heading error averages below 12°
    // and stays below 45° at every fix. (16 seeds: mean 5..9°, worst 15..37°; at 1.5 m/s a
    // 0.3 m/s velocity error is already 11°.)
    let config = ForecasterConfig::default();
    let (mut sum, mut n, mut worst) = (0.0, 0.0, 0.0f64);
    run(&config, 6, 60.0, &walk_then_turn_left, |t, v, f| {
        if t >= 36.0 {
            let err = heading_error_deg(&f.estimate().unwrap().vel_enu_m_s, &v);
            sum += err;
            n += 1.0;
            worst = worst.max(err);
        }
    });
    assert!(
        worst < 45.0,
        "worst heading error after the turn {worst} deg"
    );
    assert!(
        sum / n < 12.0,
        "mean heading error after the turn {} deg",
        sum / n
    );
}

#[test]
fn short_gap_is_bridged_by_prediction() {
    // 3 s without fixes (under the 5 s limit): the filter predicts across and keeps its
    // velocity, so the first fix after the gap is an ordinary update.
    let config = ForecasterConfig::default();
    let mut f = Forecaster::new(&config);
    let mut gps = Gps::new(7, H_STD);
    for k in (0..=100).chain(115..=150) {
        let t = k as f64 * DT;
        let outcome = f.on_fix(&gps.fix(t, straight_walk(t).0, H_STD)).unwrap();
        if k == 115 {
            assert_eq!(outcome, FixOutcome::Updated);
        }
    }
    assert_eq!(f.counters().reset_after_gap, 0);
    let err = (f.estimate().unwrap().vel_enu_m_s - straight_walk(0.0).1).norm();
    assert!(err < 0.6, "velocity error after the gap {err} m/s");
}

#[test]
fn long_gap_resets_the_filter() {
    let config = ForecasterConfig::default();
    let mut f = Forecaster::new(&config);
    let mut gps = Gps::new(8, H_STD);
    for k in 0..=100 {
        let t = k as f64 * DT;
        f.on_fix(&gps.fix(t, straight_walk(t).0, H_STD)).unwrap();
    }
    assert!(f.estimate().unwrap().vel_enu_m_s.norm() > 1.0);
    let t = 20.0 + 6.0;
    let outcome = f.on_fix(&gps.fix(t, straight_walk(t).0, H_STD)).unwrap();
    assert_eq!(outcome, FixOutcome::ResetAfterGap);
    assert_eq!(f.counters().reset_after_gap, 1);
    let e = f.estimate().unwrap();
    assert_eq!(e.t_s, t);
    assert_eq!(e.vel_enu_m_s, Vector3::zeros(), "a reset starts at rest");
    assert!(
        e.vel_cov_m2ps2[(0, 0)] >= 25.0,
        "a reset forgets the velocity"
    );
}

#[test]
fn non_finite_fixes_are_refused_and_counted() {
    let config = ForecasterConfig::default();
    let mut f = Forecaster::new(&config);
    let good = Fix {
        t_s: 1.0,
        pos_enu_m: Vector3::new(1.0, 2.0, 3.0),
        h_std_m: 1.0,
        v_std_m: 2.0,
    };
    f.on_fix(&good).unwrap();
    let before = f.estimate().unwrap();

    let mut nan_pos = good;
    nan_pos.t_s = 1.2;
    nan_pos.pos_enu_m.y = f64::NAN;
    assert!(matches!(
        f.on_fix(&nan_pos),
        Err(InvalidFix::NonFinitePosition(_))
    ));
    let mut nan_time = good;
    nan_time.t_s = f64::NAN;
    assert!(matches!(
        f.on_fix(&nan_time),
        Err(InvalidFix::NonFiniteTime(_))
    ));
    let mut bad_acc = good;
    bad_acc.t_s = 1.2;
    bad_acc.h_std_m = -1.0;
    assert!(matches!(
        f.on_fix(&bad_acc),
        Err(InvalidFix::BadAccuracy { .. })
    ));
    bad_acc.h_std_m = f64::INFINITY;
    assert!(matches!(
        f.on_fix(&bad_acc),
        Err(InvalidFix::BadAccuracy { .. })
    ));

    assert_eq!(f.counters().invalid, 4);
    assert_eq!(
        f.estimate().unwrap(),
        before,
        "refused fixes leave the state alone"
    );
}

#[test]
fn duplicate_and_out_of_order_fixes_are_dropped_and_counted() {
    let config = ForecasterConfig::default();
    let mut f = Forecaster::new(&config);
    let fix = |t: f64| Fix {
        t_s: t,
        pos_enu_m: Vector3::new(t, 0.0, 0.0),
        h_std_m: 1.0,
        v_std_m: 2.0,
    };
    assert_eq!(f.on_fix(&fix(1.0)), Ok(FixOutcome::Initialised));
    assert_eq!(f.on_fix(&fix(1.2)), Ok(FixOutcome::Updated));
    assert_eq!(f.on_fix(&fix(1.2)), Ok(FixOutcome::DroppedDuplicate));
    assert_eq!(f.on_fix(&fix(1.1)), Ok(FixOutcome::DroppedOutOfOrder));
    assert_eq!(f.on_fix(&fix(1.4)), Ok(FixOutcome::Updated));
    let c = f.counters();
    assert_eq!(
        (c.dropped_duplicates, c.dropped_out_of_order, c.updated),
        (1, 1, 2)
    );
    assert_eq!(f.estimate().unwrap().t_s, 1.4);
}

#[test]
fn unreported_accuracy_falls_back_and_tiny_accuracy_is_floored() {
    // The GPS taken as unbiased, so that the covariance is the fix's own.
    let config = unbiased_gps();
    let at = |h: f64, v: f64| {
        let mut f = Forecaster::new(&config);
        f.on_fix(&Fix {
            t_s: 0.0,
            pos_enu_m: Vector3::zeros(),
            h_std_m: h,
            v_std_m: v,
        })
        .unwrap();
        f.estimate().unwrap().pos_cov_m2
    };
    let unknown = at(0.0, 0.0);
    assert_eq!((unknown[(0, 0)], unknown[(2, 2)]), (9.0, 25.0));
    let optimistic = at(0.01, 0.01);
    assert!((optimistic[(0, 0)] - 0.09).abs() < 1e-12);
    assert!((optimistic[(2, 2)] - 0.25).abs() < 1e-12);
}

#[test]
fn forecast_spans_ten_seconds_from_the_fix_with_growing_uncertainty() {
    let config = ForecasterConfig::default();
    let f = run(&config, 9, 40.0, &straight_walk, |_, _, _| {});
    let forecast = f.forecast().unwrap();
    assert_eq!(forecast.len(), 101);
    assert_eq!(forecast[0].t_s, 40.0);
    assert!((forecast[100].t_s - 50.0).abs() < 1e-9);
    let e = f.estimate().unwrap();
    assert_eq!(forecast[0].pos_enu_m, e.pos_enu_m);
    let extrapolated = e.pos_enu_m + e.vel_enu_m_s * 10.0;
    assert!((forecast[100].pos_enu_m - extrapolated).norm() < 1e-9);
    // Against the truth: 10 s ahead the forecast is within 9 m, about three times the velocity
    // error's RMS times 10 s (16 seeds: 0.7..7.3 m); the covariance grows monotonically.
    let err = (forecast[100].pos_enu_m - straight_walk(50.0).0)
        .xy()
        .norm();
    assert!(err < 9.0, "10 s forecast error {err} m");
    for w in forecast.windows(2) {
        assert!(w[1].pos_cov_m2.trace() > w[0].pos_cov_m2.trace());
    }
}

#[test]
fn forecast_is_empty_before_the_first_fix() {
    let f = Forecaster::new(&ForecasterConfig::default());
    assert!(f.forecast().is_none());
    assert!(f.estimate().is_none());
}

#[test]
fn forecast_speed_is_clamped_to_the_configured_maximum() {
    let mut config = ForecasterConfig::default();
    config.forecast.max_speed_m_s = 1.0;
    let f = run(&config, 10, 30.0, &straight_walk, |_, _, _| {});
    let forecast = f.forecast().unwrap();
    for s in &forecast {
        assert!(s.vel_enu_m_s.norm() <= 1.0 + 1e-12);
    }
    let travelled = (forecast[100].pos_enu_m - forecast[0].pos_enu_m).norm();
    assert!(travelled <= 10.0 + 1e-9, "travelled {travelled} m in 10 s");
}

#[test]
fn constant_acceleration_model_follows_an_accelerating_car_with_less_lag() {
    // A car at 5 m/s pulls away at 2 m/s² for 8 s. Averaged over the last 6 s of the
    // manoeuvre, the CA model's speed lags the truth by less than the CV model's, and by under
    // 0.6 m/s. Both run with car-like driving noise, 2 m²/s³ (CV) and 1 m²/s⁵ (CA), so
    // neither gates out more than the odd fix during the manoeuvre nor has to re-initialise.
    let car = |t: f64| {
        let s = (t - 20.0).clamp(0.0, 8.0);
        let x = 5.0 * t + s * s + (t - 28.0).max(0.0) * 16.0;
        (
            Vector3::new(x, 0.0, 0.0),
            Vector3::new(5.0 + 2.0 * s, 0.0, 0.0),
        )
    };
    let mean_lag = |model: MotionModel| {
        let mut config = ForecasterConfig::default();
        config.filter.model = model;
        config.filter.accel_psd_h = 2.0;
        config.filter.jerk_psd_h = 1.0;
        let (mut sum, mut n) = (0.0, 0.0);
        let f = run(&config, 11, 28.0, &car, |t, v, f| {
            if t >= 22.0 {
                sum += v.x - f.estimate().unwrap().vel_enu_m_s.x;
                n += 1.0;
            }
        });
        let c = f.counters();
        assert!(
            c.rejected_outliers <= 2 && c.reinitialised_after_outliers == 0,
            "{model:?} {c:?}"
        );
        sum / n
    };
    let (cv, ca) = (
        mean_lag(MotionModel::ConstantVelocity),
        mean_lag(MotionModel::ConstantAcceleration),
    );
    assert!(ca.abs() < cv.abs(), "CA lag {ca} m/s vs CV lag {cv} m/s");
    assert!(ca.abs() < 0.6, "CA lag {ca} m/s");
}

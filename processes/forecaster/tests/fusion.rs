//! GPS fixes and vision sightings fused in one filter (seeded synthetic tracks): either alone,
//! both, one dropping out, and a sighting of the wrong person.
//!
//! The GPS is a consumer module at 5 Hz: 1.5 m white noise per horizontal axis plus a bias that
//! wanders (a random walk, about 2 m after a minute), arriving 50 ms after its fix time. Vision
//! sightings come at 15 Hz, arriving 120 ms after the frame's capture (detector and tracker),
//! so they interleave out of order with the fixes; each carries the covariance the
//! localisation gives: 0.4 m across the line of sight, 1.2 m along it.
//!
//! With vision the filter learns the GPS's bias (`[gps_bias]`): fused is as good as vision
//! alone, the bias estimate follows the true one, and it keeps correcting the GPS for a while
//! after vision drops out; GPS alone is what it was without the bias state, but for a
//! covariance that owns up to the bias. The same with a constant bias of (2, -1.5, 3) m.

use forecaster::{Fix, FixOutcome, Forecaster, ForecasterConfig, GpsBiasConfig, Source, VisionFix};
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{rngs::StdRng, SeedableRng};
use rand_distr::{Distribution, Normal};

const GPS_DT: f64 = 0.2;
const GPS_DELAY: f64 = 0.05;
const VISION_DT: f64 = 1.0 / 15.0;
const VISION_DELAY: f64 = 0.12;
const DURATION: f64 = 60.0;

/// A person walking a wide curve at 1.4 m/s.
fn truth(t: f64) -> Vector3<f64> {
    let w = 0.05;
    Vector3::new(28.0 * (w * t).sin(), 28.0 * (1.0 - (w * t).cos()), 0.9)
}

/// The camera follows 12 m behind-left; the line of sight is from there.
fn camera(t: f64) -> Vector3<f64> {
    truth(t) + Vector3::new(-8.0, 9.0, 6.0)
}

/// Each sensor draws from its own generator, so a run with vision sees the same GPS fixes as
/// the run without.
struct Sensors {
    rng: StdRng,
    vision_rng: StdRng,
    unit: Normal<f64>,
    bias: Vector3<f64>,
    /// [m/sqrt(s)] how fast the horizontal bias walks.
    walk: f64,
    /// [m] the receiver's claimed vertical std dev.
    v_claim_m: f64,
}

impl Sensors {
    fn gps(&mut self, t: f64) -> Fix {
        let step = self.walk * GPS_DT.sqrt();
        self.bias.x += step * self.unit.sample(&mut self.rng);
        self.bias.y += step * self.unit.sample(&mut self.rng);
        let n = |s: &mut Self, sd: f64| sd * s.unit.sample(&mut s.rng);
        let noise = Vector3::new(n(self, 1.5), n(self, 1.5), n(self, 3.0));
        Fix {
            t_s: t,
            pos_enu_m: truth(t) + self.bias + noise,
            h_std_m: 2.5, // the receiver's claim covers noise and a typical bias
            v_std_m: self.v_claim_m,
        }
    }

    fn vision(&mut self, t: f64, offset: Vector3<f64>) -> VisionFix {
        let los = (truth(t) - camera(t)).normalize();
        let r = Rotation3::rotation_between(&Vector3::x(), &los).unwrap();
        let std = Vector3::new(1.2, 0.4, 0.4);
        let local = Vector3::from_fn(|i, _| std[i] * self.unit.sample(&mut self.vision_rng));
        let cov =
            r.matrix() * Matrix3::from_diagonal(&std.component_mul(&std)) * r.matrix().transpose();
        VisionFix {
            t_s: t,
            pos_enu_m: truth(t) + offset + r * local,
            cov_m2: cov,
        }
    }
}

/// Which measurements a run gets.
#[derive(Clone, Copy)]
struct Feed {
    gps: bool,
    vision: bool,
    /// [s] vision is lost during this window.
    vision_gap: (f64, f64),
    /// Vision sees someone else this far away during this window.
    wrong_person: (f64, f64, Vector3<f64>),
    /// The GPS's bias.
    bias: TrueBias,
}

/// The GPS's true bias.
#[derive(Clone, Copy)]
enum TrueBias {
    /// From (1, -1, 0) m, a horizontal random walk of 0.25 m/sqrt(s) (about 2 m after a
    /// minute); the receiver claims 2.5 m / 3 m.
    Walking,
    /// This many metres all flight; the receiver claims 2.5 m / 4.2 m (noise and a typical
    /// bias, as the simulator's does).
    Constant(Vector3<f64>),
}

const BOTH: Feed = Feed {
    gps: true,
    vision: true,
    vision_gap: (0.0, 0.0),
    wrong_person: (0.0, 0.0, Vector3::new(0.0, 0.0, 0.0)),
    bias: TrueBias::Walking,
};

/// What the filter's estimate was after one arrival.
struct Sample {
    /// [s] the estimate's time.
    t_s: f64,
    /// [m] horizontal error of the position.
    error_m: f64,
    /// [m] horizontal error of the GPS bias estimate (against the bias of the last fix).
    bias_error_m: f64,
    /// [m] the position's error, ENU.
    error_enu_m: Vector3<f64>,
    /// [m²] the reported horizontal position covariance.
    cov_h_m2: nalgebra::Matrix2<f64>,
    /// [m] the estimated bias.
    bias_enu_m: Vector3<f64>,
}

/// Runs the filter on `feed` in arrival order; returns the filter and the horizontal error of
/// its estimate at each arrival after the first 10 s.
fn run(feed: Feed, seed: u64) -> (Forecaster, Vec<f64>) {
    let (f, samples) = run_with(&ForecasterConfig::default(), feed, seed);
    (f, samples.iter().map(|s| s.error_m).collect())
}

/// [`run`] with `config`, every sample after the first 10 s.
fn run_with(config: &ForecasterConfig, feed: Feed, seed: u64) -> (Forecaster, Vec<Sample>) {
    let (bias, walk, v_claim_m) = match feed.bias {
        TrueBias::Walking => (Vector3::new(1.0, -1.0, 0.0), 0.25, 3.0),
        TrueBias::Constant(b) => (b, 0.0, 4.2),
    };
    let mut s = Sensors {
        rng: StdRng::seed_from_u64(seed),
        vision_rng: StdRng::seed_from_u64(seed + 1000),
        unit: Normal::new(0.0, 1.0).unwrap(),
        bias,
        walk,
        v_claim_m,
    };
    // (arrival time, measurement)
    enum M {
        G(Fix),
        V(VisionFix),
    }
    let mut arrivals: Vec<(f64, M)> = Vec::new();
    // (fix time, the bias in that fix)
    let mut true_bias: Vec<(f64, Vector3<f64>)> = Vec::new();
    if feed.gps {
        let mut t = 0.0;
        while t < DURATION {
            arrivals.push((t + GPS_DELAY, M::G(s.gps(t))));
            true_bias.push((t, s.bias));
            t += GPS_DT;
        }
    }
    if feed.vision {
        let mut t = 0.0;
        while t < DURATION {
            let lost = (feed.vision_gap.0..feed.vision_gap.1).contains(&t);
            let (a, b, off) = feed.wrong_person;
            let offset = if (a..b).contains(&t) {
                off
            } else {
                Vector3::zeros()
            };
            if !lost {
                arrivals.push((t + VISION_DELAY, M::V(s.vision(t, offset))));
            }
            t += VISION_DT;
        }
    }
    arrivals.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut f = Forecaster::new(config);
    let mut samples = Vec::new();
    for (arrival, m) in arrivals {
        match m {
            M::G(g) => f.on_fix(&g).unwrap(),
            M::V(v) => f.on_vision(&v).unwrap(),
        };
        if arrival > 10.0 {
            let e = f.estimate().unwrap();
            let last_fix = true_bias.partition_point(|(t, _)| *t <= e.t_s);
            let bias = match last_fix {
                0 => Vector3::zeros(),
                k => true_bias[k - 1].1,
            };
            samples.push(Sample {
                t_s: e.t_s,
                error_m: (e.pos_enu_m - truth(e.t_s)).xy().norm(),
                bias_error_m: (e.gps_bias_enu_m - bias).xy().norm(),
                error_enu_m: e.pos_enu_m - truth(e.t_s),
                cov_h_m2: e.pos_cov_m2.fixed_view::<2, 2>(0, 0).into_owned(),
                bias_enu_m: e.gps_bias_enu_m,
            });
        }
    }
    (f, samples)
}

/// The default configuration without the bias state: the filter as it was before it.
fn without_bias_state() -> ForecasterConfig {
    ForecasterConfig {
        gps_bias: GpsBiasConfig {
            estimate: false,
            ..GpsBiasConfig::default()
        },
        ..ForecasterConfig::default()
    }
}

fn errors_between(samples: &[Sample], from_s: f64, to_s: f64) -> Vec<f64> {
    samples
        .iter()
        .filter(|s| (from_s..to_s).contains(&s.t_s))
        .map(|s| s.error_m)
        .collect()
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn vision_alone_tracks_the_actor_within_a_metre() {
    let (f, e) = run(Feed { gps: false, ..BOTH }, 1);
    let m = median(e);
    eprintln!("vision alone: median error {m:.2} m");
    assert!(m < 1.0, "median error {m:.2} m");
    assert_eq!(f.counters().updated, 0, "no GPS");
    assert!(f.vision_counters().updated > 800);
}

#[test]
fn gps_and_vision_together_beat_gps_alone() {
    for seed in [2, 3, 4] {
        let gps = median(
            run(
                Feed {
                    vision: false,
                    ..BOTH
                },
                seed,
            )
            .1,
        );
        let (f, both) = run(BOTH, seed);
        let both = median(both);
        eprintln!("seed {seed}: median error fused {both:.2} m, GPS alone {gps:.2} m");
        assert!(
            both < 0.7 * gps,
            "seed {seed}: fused {both:.2} m vs GPS alone {gps:.2} m"
        );
        let (g, v) = (f.counters(), f.vision_counters());
        // The sightings arrive after GPS fixes stamped later: used, carried forward.
        assert!(v.updated_late > 100, "{v:?}");
        assert!(g.updated + g.updated_late > 250, "{g:?}");
        assert_eq!(
            g.reinitialised_after_outliers + v.reinitialised_after_outliers,
            0
        );
    }
}

#[test]
fn when_vision_drops_out_gps_carries_the_track_and_vision_is_taken_back() {
    let (f, e) = run(
        Feed {
            vision_gap: (25.0, 35.0),
            ..BOTH
        },
        5,
    );
    let v = f.vision_counters();
    assert_eq!(f.counters().reset_after_gap + v.reset_after_gap, 0);
    assert_eq!(v.reinitialised_after_outliers, 0);
    assert!(
        f.last_accepted(Source::Vision).unwrap() > 59.0,
        "vision back after the gap"
    );
    assert!(median(e) < 1.2);
}

#[test]
fn sightings_of_the_wrong_person_are_rejected_while_gps_agrees() {
    let (f, e) = run(
        Feed {
            // Someone across the square, 25 m away. (Closer than a few GPS standard deviations,
            // a person cannot be told from the actor by position alone.)
            wrong_person: (30.0, 40.0, Vector3::new(15.0, -20.0, 0.0)),
            ..BOTH
        },
        6,
    );
    let v = f.vision_counters();
    assert!(v.rejected_outliers > 100, "{v:?}");
    assert_eq!(
        v.reinitialised_after_outliers, 0,
        "the track is not handed to the wrong person"
    );
    // On GPS alone meanwhile: its bias (metres), not the other person's 25 m.
    let worst = e.iter().cloned().fold(0.0, f64::max);
    let gps_alone = run(
        Feed {
            vision: false,
            ..BOTH
        },
        6,
    )
    .1;
    let gps_worst = gps_alone.iter().cloned().fold(0.0, f64::max);
    assert!(
        worst < gps_worst + 1.0,
        "worst {worst:.2} m, GPS alone at worst {gps_worst:.2} m"
    );
}

#[test]
fn a_sighting_with_a_broken_covariance_is_refused_and_counted() {
    let mut f = Forecaster::new(&ForecasterConfig::default());
    let mut v = VisionFix {
        t_s: 1.0,
        pos_enu_m: Vector3::new(1.0, 2.0, 0.0),
        cov_m2: Matrix3::from_diagonal_element(-1.0),
    };
    assert!(f.on_vision(&v).is_err());
    v.cov_m2 = Matrix3::new(1.0, 5.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
    assert!(f.on_vision(&v).is_err(), "not symmetric");
    v.cov_m2 = Matrix3::identity();
    assert_eq!(f.on_vision(&v), Ok(FixOutcome::Initialised));
    assert_eq!(f.vision_counters().invalid, 2);
}

#[test]
fn fused_is_as_good_as_vision_alone_and_far_better_than_gps_alone() {
    let config = ForecasterConfig::default();
    let median_of = |feed: Feed, seed: u64| {
        let (_, samples) = run_with(&config, feed, seed);
        median(samples.iter().map(|s| s.error_m).collect())
    };
    for seed in [2, 3, 4] {
        let gps = median_of(
            Feed {
                vision: false,
                ..BOTH
            },
            seed,
        );
        let vision = median_of(Feed { gps: false, ..BOTH }, seed);
        let fused = median_of(BOTH, seed);
        let (_, old) = run_with(&without_bias_state(), BOTH, seed);
        let old = median(old.iter().map(|s| s.error_m).collect());
        eprintln!(
            "seed {seed}: median error fused {fused:.2} m (without the bias state {old:.2} m), \
             vision alone {vision:.2} m, GPS alone {gps:.2} m"
        );
        assert!(
            fused <= vision + 0.05,
            "seed {seed}: fused {fused:.2} m vs vision alone {vision:.2} m"
        );
        assert!(
            fused < 0.4 * gps,
            "seed {seed}: fused {fused:.2} m vs GPS alone {gps:.2} m"
        );
    }
}

#[test]
fn gps_bias_estimate_follows_the_true_bias_while_vision_sees_the_actor() {
    let (f, samples) = run_with(&ForecasterConfig::default(), BOTH, 7);
    // After 20 s of both. The true bias keeps walking, 0.25 m/sqrt(s), and only the fixes'
    // 1.5 m noise at 5 Hz see it move, so no filter follows it to centimetres: within half a
    // metre (median) and a metre (p90) of it (seed 7: 0.42 m, 0.82 m), several times closer
    // than the bias itself.
    let bias_errors: Vec<f64> = samples
        .iter()
        .filter(|s| s.t_s > 20.0)
        .map(|s| s.bias_error_m)
        .collect();
    let (med, p90) = (
        percentile(bias_errors.clone(), 0.5),
        percentile(bias_errors, 0.9),
    );
    eprintln!("bias error after 20 s: median {med:.2} m, p90 {p90:.2} m");
    assert!(
        med < 0.5 && p90 < 1.0,
        "bias error median {med:.2} m, p90 {p90:.2} m"
    );
    let g = f.counters();
    assert!(
        g.rejected_outliers < 5,
        "the gate allows for the bias: {g:?}"
    );
}

#[test]
fn after_vision_drops_out_the_learnt_bias_keeps_correcting_the_gps() {
    // Vision for 30 s, then lost for 20 s, then back.
    let feed = Feed {
        vision_gap: (30.0, 50.0),
        ..BOTH
    };
    let gps_only = Feed {
        vision: false,
        ..BOTH
    };
    for seed in [8, 9, 10] {
        let (_, with_bias) = run_with(&ForecasterConfig::default(), feed, seed);
        let (_, without) = run_with(&without_bias_state(), feed, seed);
        let (_, alone) = run_with(&without_bias_state(), gps_only, seed);
        for (from, to) in [(30.0, 40.0), (30.0, 50.0)] {
            let new = median(errors_between(&with_bias, from, to));
            let old = median(errors_between(&without, from, to));
            let gps = median(errors_between(&alone, from, to));
            eprintln!(
                "seed {seed}, {from}..{to} s without vision: median error {new:.2} m with the \
                 bias state, {old:.2} m without, GPS alone {gps:.2} m"
            );
            assert!(
                new < old && new < gps,
                "seed {seed}, {from}..{to} s: {new:.2} m with the bias state, {old:.2} m \
                 without, {gps:.2} m GPS alone"
            );
        }
    }
}

#[test]
fn gps_alone_is_no_worse_with_the_bias_state() {
    let gps_only = Feed {
        vision: false,
        ..BOTH
    };
    for seed in [2, 3, 4] {
        let (f, new) = run_with(&ForecasterConfig::default(), gps_only, seed);
        let (_, old) = run_with(&without_bias_state(), gps_only, seed);
        let errors = |v: &[Sample]| v.iter().map(|s| s.error_m).collect::<Vec<_>>();
        for q in [0.5, 0.9] {
            let (new, old) = (percentile(errors(&new), q), percentile(errors(&old), q));
            eprintln!(
                "seed {seed}: GPS alone, error q{q}: {new:.3} m with the bias state, {old:.3} m \
                 without"
            );
            assert!(
                new <= old + 1e-9,
                "seed {seed}: q{q} {new:.3} m vs {old:.3} m"
            );
        }
        let e = f.estimate().unwrap();
        assert_eq!(
            e.gps_bias_enu_m,
            Vector3::zeros(),
            "not observable: not estimated"
        );
    }
}

/// The brief's case: a constant bias of (2, -1.5, 3) m under 1.5 m / 3 m white noise.
const CONSTANT: Feed = Feed {
    bias: TrueBias::Constant(Vector3::new(2.0, -1.5, 3.0)),
    ..BOTH
};

/// [m] the constant bias's horizontal size.
const CONSTANT_H_M: f64 = 2.5;

/// Mean horizontal NEES of `samples` (2 for a matched filter; far above: overconfident).
fn mean_nees_h(samples: &[&Sample]) -> f64 {
    let sum: f64 = samples
        .iter()
        .map(|s| {
            let e = s.error_enu_m.xy();
            e.dot(&(s.cov_h_m2.try_inverse().unwrap() * e))
        })
        .sum();
    sum / samples.len() as f64
}

#[test]
fn with_both_a_constant_gps_bias_is_learnt_and_the_estimate_stays_well_under_it() {
    for seed in [11, 12, 13] {
        let (f, samples) = run_with(&ForecasterConfig::default(), CONSTANT, seed);
        let late: Vec<&Sample> = samples.iter().filter(|s| s.t_s > 20.0).collect();
        let errors: Vec<f64> = late.iter().map(|s| s.error_m).collect();
        let (med, p90) = (percentile(errors.clone(), 0.5), percentile(errors, 0.9));
        let learnt = f.estimate().unwrap().gps_bias_enu_m;
        let nees = mean_nees_h(&late);
        eprintln!(
            "seed {seed}: after 20 s, error median {med:.2} m, p90 {p90:.2} m; bias learnt \
             {:.2} {:.2} {:.2} m; horizontal NEES {nees:.2}",
            learnt.x, learnt.y, learnt.z
        );
        assert!(med < 0.25 * CONSTANT_H_M, "seed {seed}: median {med:.2} m");
        assert!(p90 < 0.5 * CONSTANT_H_M, "seed {seed}: p90 {p90:.2} m");
        let truth = Vector3::new(2.0, -1.5, 3.0);
        assert!(
            (learnt - truth).xy().norm() < 0.6 && (learnt.z - truth.z).abs() < 1.0,
            "seed {seed}: learnt {learnt:?}"
        );
        assert!(
            nees < 6.0,
            "seed {seed}: overconfident, horizontal NEES {nees:.2}"
        );
    }
}

#[test]
fn after_vision_drops_out_a_learnt_constant_bias_keeps_the_error_below_it() {
    // Vision for the first 30 s, then GPS alone to the end.
    let feed = Feed {
        vision_gap: (30.0, DURATION),
        ..CONSTANT
    };
    for seed in [14, 15, 16] {
        let (f, samples) = run_with(&ForecasterConfig::default(), feed, seed);
        let (_, raw) = run_with(
            &without_bias_state(),
            Feed {
                vision: false,
                ..CONSTANT
            },
            seed,
        );
        let blind: Vec<&Sample> = samples.iter().filter(|s| s.t_s > 30.5).collect();
        let errors: Vec<f64> = blind.iter().map(|s| s.error_m).collect();
        let (med, p90) = (percentile(errors.clone(), 0.5), percentile(errors, 0.9));
        let gps = median(errors_between(&raw, 30.5, DURATION));
        let nees = mean_nees_h(&blind);
        eprintln!(
            "seed {seed}: 30..60 s on GPS alone after vision, error median {med:.2} m, p90 \
             {p90:.2} m (the filter without the bias state on GPS alone: {gps:.2} m); \
             horizontal NEES {nees:.2}"
        );
        assert!(med < 0.5 * CONSTANT_H_M, "seed {seed}: median {med:.2} m");
        assert!(p90 < 0.8 * CONSTANT_H_M, "seed {seed}: p90 {p90:.2} m");
        assert!(
            med < 0.5 * gps,
            "seed {seed}: {med:.2} m vs raw GPS {gps:.2} m"
        );
        assert!(
            nees < 6.0,
            "seed {seed}: overconfident, horizontal NEES {nees:.2}"
        );
        assert!(
            f.estimate().unwrap().gps_bias_enu_m.xy().norm() > 1.0,
            "still learnt"
        );
    }
}

#[test]
fn on_gps_alone_a_constant_bias_neither_moves_the_estimate_nor_hides_in_its_covariance() {
    let gps_only = Feed {
        vision: false,
        ..CONSTANT
    };
    for seed in [17, 18, 19] {
        let (f, samples) = run_with(&ForecasterConfig::default(), gps_only, seed);
        let (_, old) = run_with(&without_bias_state(), gps_only, seed);
        let all: Vec<&Sample> = samples.iter().collect();
        let worst = samples.iter().map(|s| s.error_m).fold(0.0, f64::max);
        let (nees, nees_old) = (
            mean_nees_h(&all),
            mean_nees_h(&old.iter().collect::<Vec<_>>()),
        );
        eprintln!(
            "seed {seed}: GPS alone, worst error {worst:.2} m; horizontal NEES {nees:.2} \
             (taken as unbiased: {nees_old:.2})"
        );
        // The same estimate as the plain filter: the fixes, bias and all, nothing invented.
        for (new, old) in samples.iter().zip(&old) {
            assert!((new.error_enu_m - old.error_enu_m).norm() < 1e-9);
            assert_eq!(new.bias_enu_m, Vector3::zeros());
        }
        assert!(
            worst < CONSTANT_H_M + 2.0,
            "seed {seed}: worst {worst:.2} m"
        );
        // Its covariance owns up to the bias; the unbiased filter's is far too confident.
        assert!((0.5..4.0).contains(&nees), "seed {seed}: NEES {nees:.2}");
        assert!(
            nees_old > 3.0 * nees,
            "seed {seed}: {nees_old:.2} vs {nees:.2}"
        );
        let e = f.estimate().unwrap();
        assert!((e.gps_bias_cov_m2[(0, 0)] - 4.0).abs() < 1e-9, "the prior");
    }
}

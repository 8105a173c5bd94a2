//! GPS fixes and vision sightings fused in one filter (seeded synthetic tracks): either alone,
//! both, one dropping out, and a sighting of the wrong person.
//!
//! The GPS is a consumer module at 5 Hz: 1.5 m white noise per horizontal axis plus a bias that
//! wanders (a random walk, about 2 m after a minute), arriving 50 ms after its fix time. Vision
//! sightings come at 15 Hz, arriving 120 ms after the frame's capture (detector and tracker),
//! so they interleave out of order with the fixes; each carries the covariance the
//! localisation gives: 0.4 m across the line of sight, 1.2 m along it.

use cinepilot_forecaster::{Fix, FixOutcome, Forecaster, ForecasterConfig, Source, VisionFix};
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
}

impl Sensors {
    fn gps(&mut self, t: f64) -> Fix {
        // The bias walks 0.25 m/sqrt(s) horizontally.
        let step = 0.25 * GPS_DT.sqrt();
        self.bias.x += step * self.unit.sample(&mut self.rng);
        self.bias.y += step * self.unit.sample(&mut self.rng);
        let n = |s: &mut Self, sd: f64| sd * s.unit.sample(&mut s.rng);
        let noise = Vector3::new(n(self, 1.5), n(self, 1.5), n(self, 3.0));
        Fix {
            t_s: t,
            pos_enu_m: truth(t) + self.bias + noise,
            h_std_m: 2.5, // the receiver's claim covers noise and a typical bias
            v_std_m: 3.0,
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
}

const BOTH: Feed = Feed {
    gps: true,
    vision: true,
    vision_gap: (0.0, 0.0),
    wrong_person: (0.0, 0.0, Vector3::new(0.0, 0.0, 0.0)),
};

/// Runs the filter on `feed` in arrival order; returns the filter and the horizontal error of
/// its estimate at each arrival after the first 10 s.
fn run(feed: Feed, seed: u64) -> (Forecaster, Vec<f64>) {
    let mut s = Sensors {
        rng: StdRng::seed_from_u64(seed),
        vision_rng: StdRng::seed_from_u64(seed + 1000),
        unit: Normal::new(0.0, 1.0).unwrap(),
        bias: Vector3::new(1.0, -1.0, 0.0),
    };
    // (arrival time, measurement)
    enum M {
        G(Fix),
        V(VisionFix),
    }
    let mut arrivals: Vec<(f64, M)> = Vec::new();
    if feed.gps {
        let mut t = 0.0;
        while t < DURATION {
            arrivals.push((t + GPS_DELAY, M::G(s.gps(t))));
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
    let mut f = Forecaster::new(&ForecasterConfig::default());
    let mut errors = Vec::new();
    for (arrival, m) in arrivals {
        match m {
            M::G(g) => f.on_fix(&g).unwrap(),
            M::V(v) => f.on_vision(&v).unwrap(),
        };
        if arrival > 10.0 {
            let e = f.estimate().unwrap();
            errors.push((e.pos_enu_m - truth(e.t_s)).xy().norm());
        }
    }
    (f, errors)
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

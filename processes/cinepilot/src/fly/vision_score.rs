//! How well the flight knew where the actor was: every forecast against the truth at its
//! look-aheads (0, 2 and 5 s), and every localiser sighting against the truth at its frame's
//! time, both as horizontal distances (the forecast's height comes from the terrain).

use eval::metrics::Spread;
use nalgebra::Vector2;
use serde::Serialize;
use shared_types::{FORECAST_FROM_GPS, FORECAST_FROM_VISION};

use super::record::{Recording, LOOK_AHEADS_S};

/// [s] a truth sample this close to a sighting counts as the actor's position then.
const TRUTH_MATCH_S: f64 = 0.05;
/// [s] a moment counts as localised when a sighting came this close to it.
const LOCALISED_WITHIN_S: f64 = 0.5;

/// The forecast's error against truth (`forecast` in the report).
#[derive(Debug, Clone, Serialize)]
pub struct ForecastScore {
    pub forecasts: usize,
    /// [m] horizontal, at 0 s (the filter's estimate), 2 s and 5 s ahead.
    pub error_m: LookAheads,
    /// Share of forecasts that rested on the GPS, and on vision (within the last second).
    pub from_gps: f64,
    pub from_vision: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct LookAheads {
    pub at_0s: Spread,
    pub at_2s: Spread,
    pub at_5s: Spread,
}

/// The localiser's sightings against truth (`localisation` in the report).
#[derive(Debug, Clone, Serialize)]
pub struct LocalisationScore {
    pub sightings: usize,
    pub per_s: f64,
    /// [m] horizontal, against the actor's true ground point at the frame's time.
    pub error_m: Spread,
    /// Share of the scored time with a sighting within 0.5 s.
    pub localised_share: f64,
}

/// The item of `items` (sorted by `time`) nearest to `t`, if within `tolerance`.
fn nearest<T>(items: &[T], time: impl Fn(&T) -> f64, t: f64, tolerance: f64) -> Option<&T> {
    let i = items.partition_point(|x| time(x) < t);
    [i.checked_sub(1), Some(i)]
        .into_iter()
        .flatten()
        .filter_map(|k| items.get(k))
        .filter(|x| (time(x) - t).abs() <= tolerance)
        .min_by(|a, b| (time(a) - t).abs().total_cmp(&(time(b) - t).abs()))
}

/// The actor's true ground point at flight time `t`, from the nearest truth sample within
/// `tolerance`.
fn truth_at(rec: &Recording, t: f64, tolerance: f64) -> Option<Vector2<f64>> {
    nearest(&rec.truth, |(ts, _)| *ts, t, tolerance)
        .map(|(_, m)| Vector2::new(m.actor_pos_enu_m[0], m.actor_pos_enu_m[1]))
}

/// Scores the forecasts made from `from_s` on (None without any).
pub fn forecast(rec: &Recording, from_s: f64) -> Option<ForecastScore> {
    let checks: Vec<_> = rec
        .forecast_checks
        .iter()
        .filter(|c| c.t0_s >= from_s)
        .collect();
    if checks.is_empty() {
        return None;
    }
    let errors = |k: usize| -> Vec<f64> {
        checks
            .iter()
            .filter_map(|c| {
                let p = c.at[k]?;
                let truth = truth_at(rec, c.t0_s + LOOK_AHEADS_S[k], TRUTH_MATCH_S)?;
                Some((Vector2::new(p[0], p[1]) - truth).norm())
            })
            .collect()
    };
    let share = |bit: u8| {
        checks.iter().filter(|c| c.sources & bit != 0).count() as f64 / checks.len() as f64
    };
    Some(ForecastScore {
        forecasts: checks.len(),
        error_m: LookAheads {
            at_0s: Spread::of(&errors(0)),
            at_2s: Spread::of(&errors(1)),
            at_5s: Spread::of(&errors(2)),
        },
        from_gps: share(FORECAST_FROM_GPS),
        from_vision: share(FORECAST_FROM_VISION),
    })
}

/// Scores the sightings from `from_s` to `to_s` (None without any).
pub fn localisation(rec: &Recording, from_s: f64, to_s: f64) -> Option<LocalisationScore> {
    let seen: Vec<_> = rec
        .sightings
        .iter()
        .filter(|(t, _)| (from_s..to_s).contains(t))
        .collect();
    if seen.is_empty() {
        return None;
    }
    let errors: Vec<f64> = seen
        .iter()
        .filter_map(|(t, p)| {
            let truth = truth_at(rec, *t, TRUTH_MATCH_S)?;
            Some((Vector2::new(p[0], p[1]) - truth).norm())
        })
        .collect();
    let times: Vec<f64> = seen.iter().map(|(t, _)| *t).collect();
    let scored: Vec<f64> = rec
        .truth
        .iter()
        .map(|(t, _)| *t)
        .filter(|t| (from_s..to_s).contains(t))
        .collect();
    let localised = scored
        .iter()
        .filter(|t| nearest(&times, |s| *s, **t, LOCALISED_WITHIN_S).is_some())
        .count();
    Some(LocalisationScore {
        sightings: seen.len(),
        per_s: seen.len() as f64 / (to_s - from_s).max(1e-9),
        error_m: Spread::of(&errors),
        localised_share: localised as f64 / scored.len().max(1) as f64,
    })
}

/// Prints both for a person at the terminal.
pub fn print(f: Option<&ForecastScore>, l: Option<&LocalisationScore>) {
    if let Some(f) = f {
        println!(
            "  forecast vs truth ({} forecasts; on GPS {:.0} %, on vision {:.0} %): error median {:.2} / p90 {:.2} m now, {:.2} / {:.2} m at 2 s, {:.2} / {:.2} m at 5 s",
            f.forecasts,
            100.0 * f.from_gps,
            100.0 * f.from_vision,
            f.error_m.at_0s.median,
            f.error_m.at_0s.p90,
            f.error_m.at_2s.median,
            f.error_m.at_2s.p90,
            f.error_m.at_5s.median,
            f.error_m.at_5s.p90
        );
    }
    match l {
        Some(l) => println!(
            "  localisation (vision): {} sightings, {:.1}/s, error median {:.2} / p90 {:.2} m, actor localised {:.1} % of the time",
            l.sightings,
            l.per_s,
            l.error_m.median,
            l.error_m.p90,
            100.0 * l.localised_share
        ),
        None => println!("  localisation (vision): no sighting"),
    }
}

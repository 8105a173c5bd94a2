//! Where the actor is vertically. A person, a bicycle or a car moves on the ground, and a
//! consumer GPS's altitude is off by metres (white noise plus a wandering bias), so by default
//! for ground actors the forecast takes its height from the terrain instead: the ground under
//! each forecast position plus the height of the actor's centre.

use serde::Deserialize;
use world::map::heightmap::HeightMap;
use world::HeightMapSpec;

use crate::ForecastSample;

/// `[forecaster.params.altitude]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(tag = "source", rename_all = "snake_case", deny_unknown_fields)]
pub enum ActorAltitude {
    /// The filtered GPS altitude (for an actor that leaves the ground).
    #[default]
    Gps,
    /// The ground below the actor: the height map (relative to the config file), or flat at the
    /// origin's altitude without one, plus `above_ground_m`.
    Ground {
        #[serde(default)]
        height_map: Option<HeightMapSpec>,
        /// [m] height of the actor's centre above the ground (a person's ~0.9 m).
        #[serde(default = "default_centre")]
        above_ground_m: f64,
    },
}

fn default_centre() -> f64 {
    0.9
}

/// [m²] vertical variance reported for a ground-following forecast: the terrain is known.
const GROUND_VAR_M2: f64 = 0.25;

/// Puts every sample `above` the ground given by `ground(x, y)`, with the vertical velocity the
/// slope implies along the forecast (differences of successive heights).
pub fn follow_ground(samples: &mut [ForecastSample], ground: &dyn Fn(f64, f64) -> f64, above: f64) {
    for s in samples.iter_mut() {
        s.pos_enu_m.z = ground(s.pos_enu_m.x, s.pos_enu_m.y) + above;
        s.pos_cov_m2[(2, 2)] = GROUND_VAR_M2;
    }
    let n = samples.len();
    for i in 0..n {
        let (a, b) = if i + 1 < n {
            (i, i + 1)
        } else {
            (i.saturating_sub(1), i)
        };
        let dt = samples[b].t_s - samples[a].t_s;
        samples[i].vel_enu_m_s.z = if a != b && dt > 1e-9 {
            (samples[b].pos_enu_m.z - samples[a].pos_enu_m.z) / dt
        } else {
            0.0
        };
    }
}

/// The terrain height at `(x, y)` from a height map, flat at 0 (the origin's altitude) outside
/// it or without one.
pub fn terrain_height(map: Option<&HeightMap>, x: f64, y: f64) -> f64 {
    map.and_then(|m| m.height_at(x, y)).unwrap_or(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn a_forecast_over_a_slope_follows_the_ground_not_the_gps_altitude() {
        let mut samples: Vec<ForecastSample> = (0..11)
            .map(|i| ForecastSample {
                t_s: i as f64 * 0.1,
                pos_enu_m: Vector3::new(i as f64 * 0.2, 0.0, 7.5), // a GPS altitude 7 m off
                vel_enu_m_s: Vector3::new(2.0, 0.0, 0.3),
                ..ForecastSample::default()
            })
            .collect();
        // Ground rising 0.5 m per m east.
        follow_ground(&mut samples, &|x, _| 0.5 * x, 0.9);
        for s in &samples {
            assert!((s.pos_enu_m.z - (0.5 * s.pos_enu_m.x + 0.9)).abs() < 1e-12);
            assert!((s.vel_enu_m_s.z - 1.0).abs() < 1e-9, "2 m/s up a 0.5 slope");
            assert_eq!(s.pos_cov_m2[(2, 2)], GROUND_VAR_M2);
        }
    }

    #[test]
    fn ground_altitude_is_configured_by_source() {
        let a: ActorAltitude = toml::from_str("source = \"ground\"").unwrap();
        assert_eq!(
            a,
            ActorAltitude::Ground {
                height_map: None,
                above_ground_m: 0.9
            }
        );
        assert!(toml::from_str::<ActorAltitude>("source = \"ground\"\nabove = 1").is_err());
        assert_eq!(terrain_height(None, 5.0, 5.0), 0.0);
    }
}

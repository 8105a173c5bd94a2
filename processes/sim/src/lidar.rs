//! The simulator's spinning LiDAR (`[sim.params.lidar]`): rows of beams at fixed elevations
//! swept through a full turn, cast against the static world ([`raycast`]) from a mount on the
//! drone, one sweep per `point_scan` message ([`PointScan`]), so the mapper can learn a world
//! the planner has not been given.
//!
//! The sensor is levelled (gimballed): its mount offset and its azimuth follow the drone's yaw
//! only, never its roll and pitch, so its rows stay at their elevations while the drone tilts.
//! A sweep is taken at one instant (no motion distortion). Ranges carry seeded Gaussian noise,
//! the same sequence for the same seed and world. The actor is not in the scan: the world here
//! is the static one, as a real system's would be once it removes the returns around the
//! actor's forecast before mapping.

mod cloud_cache;
pub mod raycast;
pub mod worker;

use nalgebra::Vector3;
use rand::{rngs::StdRng, Rng, SeedableRng};
use rand_distr::StandardNormal;
use rt_config::ParamError;
use serde::Deserialize;
use shared_types::{PointScan, MAX_SCAN_POINTS};
use world::WorldMap;

use self::raycast::Ray;

/// [m] a noisy return is never closer than this (a beam must be a non-zero vector).
pub const MIN_RANGE_M: f64 = 0.01;
/// [m] the sensor is never lower than this above the ground: the simulated vehicle rests with
/// its position on the ground, where a real one stands on its landing gear with the sensor
/// above it, so a drone on the ground still scans (the mapper can start before take-off).
pub const MIN_SENSOR_HEIGHT_M: f64 = 0.1;

/// `[sim.params.lidar]`: the sensor's rows, sweep, range, noise and mount.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// Scan and publish `point_scan` (when the sim's outputs declare it).
    pub enabled: bool,
    /// [Hz] sweeps per second; at most the sim loop's 100 Hz.
    pub rate_hz: f64,
    /// Rows of beams, evenly spread from `min_elevation_deg` to `max_elevation_deg`.
    pub beams: u32,
    /// [deg] elevation of the lowest row above the horizontal.
    pub min_elevation_deg: f64,
    /// [deg] elevation of the highest row.
    pub max_elevation_deg: f64,
    /// [deg] azimuth between beams of a row (360 / step, rounded, beams per row).
    pub azimuth_step_deg: f64,
    /// [m] beyond this a beam returns nothing.
    pub max_range_m: f64,
    /// [m] standard deviation of the Gaussian range noise.
    pub range_noise_std_m: f64,
    /// [m] the sensor's position on the drone, body frame FLU (rotated by the yaw only).
    pub mount_offset_m: [f64; 3],
    /// Seed of the range noise.
    pub seed: u64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            rate_hz: 10.0,
            beams: 16,
            min_elevation_deg: -45.0,
            max_elevation_deg: 15.0,
            azimuth_step_deg: 1.0,
            max_range_m: 30.0,
            range_noise_std_m: 0.02,
            mount_offset_m: [0.0, 0.0, -0.1],
            seed: 16,
        }
    }
}

impl LidarConfig {
    /// Beams per row.
    pub fn azimuth_columns(&self) -> usize {
        (360.0 / self.azimuth_step_deg).round().max(1.0) as usize
    }

    /// Beams per sweep.
    pub fn beams_per_scan(&self) -> usize {
        self.beams as usize * self.azimuth_columns()
    }

    /// `Err` naming the key below `sim.params` (`lidar.<key>`) that is wrong, and why.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |key: &str, why: String| Err(ParamError::new(format!("lidar.{key}"), why));
        let r = self.rate_hz;
        if !(r.is_finite() && r > 0.0 && r <= 100.0) {
            return bad(
                "rate_hz",
                format!("{r} is outside (0, 100] (the sim steps at 100 Hz)"),
            );
        }
        if self.beams == 0 {
            return bad("beams", "needs at least one row".into());
        }
        for (key, e) in [
            ("min_elevation_deg", self.min_elevation_deg),
            ("max_elevation_deg", self.max_elevation_deg),
        ] {
            if !(e.is_finite() && (-90.0..=90.0).contains(&e)) {
                return bad(key, format!("{e} is outside [-90, 90] degrees"));
            }
        }
        if self.min_elevation_deg > self.max_elevation_deg {
            return bad(
                "min_elevation_deg",
                format!(
                    "{} is above max_elevation_deg {}",
                    self.min_elevation_deg, self.max_elevation_deg
                ),
            );
        }
        let s = self.azimuth_step_deg;
        if !(s.is_finite() && s > 0.0 && s <= 360.0) {
            return bad(
                "azimuth_step_deg",
                format!("{s} is outside (0, 360] degrees"),
            );
        }
        let m = self.max_range_m;
        if !(m.is_finite() && (0.1..=1000.0).contains(&m)) {
            return bad("max_range_m", format!("{m} is outside [0.1, 1000] m"));
        }
        let n = self.range_noise_std_m;
        if !(n.is_finite() && (0.0..=1.0).contains(&n)) {
            return bad("range_noise_std_m", format!("{n} is outside [0, 1] m"));
        }
        if !self
            .mount_offset_m
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 10.0)
        {
            return bad(
                "mount_offset_m",
                format!(
                    "{:?} must be finite metres within 10 m of the body",
                    self.mount_offset_m
                ),
            );
        }
        if self.beams_per_scan() > MAX_SCAN_POINTS {
            return bad(
                "beams",
                format!(
                    "beams {} x azimuth_step_deg {} (360 / step = {} per row) is {} beams, more \
                     than a point_scan carries ({MAX_SCAN_POINTS})",
                    self.beams,
                    s,
                    self.azimuth_columns(),
                    self.beams_per_scan()
                ),
            );
        }
        Ok(())
    }
}

/// What one sweep saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanCounts {
    pub beams: usize,
    pub returns: usize,
}

/// The sensor: its beam directions (cosine, sine of each row's elevation and each column's
/// azimuth, worked out once) and its noise stream.
#[derive(Debug, Clone)]
pub struct Lidar {
    config: LidarConfig,
    rows: Vec<(f64, f64)>,
    columns: Vec<(f64, f64)>,
    rng: StdRng,
    cache: raycast::CloudCache,
}

impl Lidar {
    /// The sensor of a validated `config`.
    pub fn new(config: &LidarConfig) -> Self {
        let n = config.beams as usize;
        let (lo, hi) = (config.min_elevation_deg, config.max_elevation_deg);
        let rows = (0..n)
            .map(|k| {
                let f = if n > 1 {
                    k as f64 / (n - 1) as f64
                } else {
                    0.0
                };
                let e = (lo + f * (hi - lo)).to_radians();
                (e.cos(), e.sin())
            })
            .collect();
        let m = config.azimuth_columns();
        let columns = (0..m)
            .map(|j| {
                let a = std::f64::consts::TAU * j as f64 / m as f64;
                (a.cos(), a.sin())
            })
            .collect();
        Self {
            config: config.clone(),
            rows,
            columns,
            rng: StdRng::seed_from_u64(config.seed),
            cache: raycast::CloudCache::default(),
        }
    }

    pub fn config(&self) -> &LidarConfig {
        &self.config
    }

    /// [m] the sensor's position, ENU, on a drone at `pos_enu_m` heading `yaw_rad`: the mount
    /// offset turned by the yaw, at least [`MIN_SENSOR_HEIGHT_M`] above the ground.
    pub fn origin(&self, world: &WorldMap, pos_enu_m: &Vector3<f64>, yaw_rad: f64) -> Vector3<f64> {
        let [f, l, u] = self.config.mount_offset_m;
        let (s, c) = yaw_rad.sin_cos();
        let mut p = pos_enu_m + Vector3::new(c * f - s * l, s * f + c * l, u);
        p.z = p.z.max(world.ground(p.x, p.y) + MIN_SENSOR_HEIGHT_M);
        p
    }

    /// Whether the sensor is inside an obstacle (the drone crashed into it): its sweep would be
    /// nothing but zero-range returns, so the simulator does not publish it.
    pub fn is_buried(&self, world: &WorldMap, pos_enu_m: &Vector3<f64>, yaw_rad: f64) -> bool {
        raycast::inside_solid(world, &self.origin(world, pos_enu_m, yaw_rad))
    }

    /// Casts one sweep from a drone at `pos_enu_m` heading `yaw_rad` into `out` (all but its
    /// stamp): rows lowest first, each row counter-clockwise from the drone's heading.
    pub fn scan_into(
        &mut self,
        world: &WorldMap,
        pos_enu_m: &Vector3<f64>,
        yaw_rad: f64,
        out: &mut PointScan,
    ) -> ScanCounts {
        let origin = self.origin(world, pos_enu_m, yaw_rad);
        let max_m = self.config.max_range_m;
        let sigma = self.config.range_noise_std_m;
        let (sy, cy) = yaw_rad.sin_cos();
        out.origin_enu_m = origin.into();
        out.max_range_m = max_m as f32;
        let mut counts = ScanCounts::default();
        let slots = out.beam_enu_m.iter_mut().zip(out.returned.iter_mut());
        let dirs = self.rows.iter().flat_map(|&(ce, se)| {
            self.columns.iter().map(move |&(ca, sa)| {
                let (c, s) = (ca * cy - sa * sy, sa * cy + ca * sy);
                Vector3::new(ce * c, ce * s, se)
            })
        });
        for ((beam, returned), dir) in slots.zip(dirs) {
            let range =
                raycast::cast(world, &Ray { origin, dir }, max_m, &mut self.cache).map(|t| {
                    let noise: f64 = self.rng.sample(StandardNormal);
                    (t + sigma * noise).clamp(MIN_RANGE_M, max_m)
                });
            *returned = u8::from(range.is_some());
            let v = dir * range.unwrap_or(max_m);
            *beam = [v.x as f32, v.y as f32, v.z as f32];
            counts.beams += 1;
            counts.returns += usize::from(range.is_some());
        }
        out.n = counts.beams as u32;
        counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;
    use shared_types::Message;
    use world::geometry::{AxisAlignedBox, Primitive, Sphere};
    use world::map::heightmap::HeightMap;

    fn scan_of(lidar: &mut Lidar, world: &WorldMap, pos: [f64; 3], yaw: f64) -> Box<PointScan> {
        let mut out = Box::new(PointScan::zeroed());
        lidar.scan_into(world, &Vector3::from(pos), yaw, &mut out);
        out
    }

    fn beams(scan: &PointScan) -> impl Iterator<Item = (Vector3<f64>, bool)> + '_ {
        (0..scan.n as usize).map(|i| {
            let [x, y, z] = scan.beam_enu_m[i];
            (
                Vector3::new(x as f64, y as f64, z as f64),
                scan.returned[i] == 1,
            )
        })
    }

    fn boxed(center: [f64; 3], half: [f64; 3]) -> Primitive {
        Primitive::Box(AxisAlignedBox {
            center: Vector3::from(center),
            half_extents: Vector3::from(half),
        })
    }

    /// `beams` rows from `lo_deg` to `hi_deg`, the rest by default.
    fn rows(beams: u32, lo_deg: f64, hi_deg: f64) -> LidarConfig {
        LidarConfig {
            beams,
            min_elevation_deg: lo_deg,
            max_elevation_deg: hi_deg,
            ..LidarConfig::default()
        }
    }

    /// Three rows at -10, 0, +10 degrees, 20 m range: from 5 m up the ground is out of reach.
    fn three_rows() -> LidarConfig {
        LidarConfig {
            max_range_m: 20.0,
            ..rows(3, -10.0, 10.0)
        }
    }

    #[test]
    fn a_drone_10_m_from_a_wall_sees_it_at_10_m_and_sees_through_everywhere_else() {
        // The wall's face is the plane x = 10; the drone faces north, so the wall is on its right.
        let world = WorldMap {
            primitives: vec![boxed([10.5, 0.0, 10.0], [0.5, 30.0, 10.0])],
            ..WorldMap::default()
        };
        let mut lidar = Lidar::new(&three_rows());
        let scan = scan_of(&mut lidar, &world, [0.0, 0.0, 5.1], 90f64.to_radians());
        let (mut on_wall, mut through) = (0, 0);
        for (b, returned) in beams(&scan) {
            if returned {
                on_wall += 1;
                assert!((b.x - 10.0).abs() < 0.1, "a return off the wall: {b:?}");
            } else {
                through += 1;
                assert!((b.norm() - 20.0).abs() < 1e-3, "{b:?}");
                assert!(b.x < 10.0, "a beam through the wall: {b:?}");
            }
        }
        // The beam straight at the wall: row 0 degrees, 90 degrees clockwise of the heading.
        let i = lidar.config.azimuth_columns() + 270;
        let (b, returned) = beams(&scan).nth(i).unwrap();
        assert!(returned && (b.norm() - 10.0).abs() < 0.1, "{b:?}");
        assert!(on_wall > 300 && through > 600, "{on_wall} {through}");
    }

    #[test]
    fn downward_beams_hit_flat_ground_at_the_range_of_the_height() {
        let mut lidar = Lidar::new(&rows(1, -30.0, -30.0));
        let scan = scan_of(&mut lidar, &WorldMap::default(), [3.0, -2.0, 5.1], 0.3);
        assert_eq!(scan.n, 360);
        for (b, returned) in beams(&scan) {
            assert!(returned && (b.norm() - 10.0).abs() < 0.1, "{b:?}");
        }
    }

    #[test]
    fn downward_beams_hit_a_sloping_height_map_where_it_is() {
        // z = 0.1 x over [-50, 50]^2, flat 0 m beyond.
        let heights = (0..3).flat_map(|_| [-5.0, 0.0, 5.0]).collect::<Vec<f64>>();
        let world = WorldMap {
            terrain: Some(HeightMap {
                origin: Vector2::new(-50.0, -50.0),
                cell_size: 50.0,
                rows: 3,
                cols: 3,
                heights,
            }),
            ..WorldMap::default()
        };
        let mut lidar = Lidar::new(&rows(2, -60.0, -30.0));
        let scan = scan_of(&mut lidar, &world, [4.0, 1.0, 8.1], -1.0);
        let o = Vector3::from(scan.origin_enu_m);
        for (b, returned) in beams(&scan) {
            let d = b.normalize();
            let expected = (o.z - 0.1 * o.x) / (0.1 * d.x - d.z);
            assert!(
                returned && (b.norm() - expected).abs() < 0.1,
                "{b:?} {expected}"
            );
        }
    }

    #[test]
    fn a_drone_standing_on_the_ground_scans_from_above_it_and_one_in_a_box_is_blind() {
        let world = WorldMap {
            primitives: vec![boxed([10.0, 0.0, 2.0], [1.0, 1.0, 2.0])],
            ..WorldMap::default()
        };
        let mut lidar = Lidar::new(&LidarConfig::default());
        let on_ground = Vector3::new(0.0, 0.0, 0.0);
        assert!(!lidar.is_buried(&world, &on_ground, 0.0));
        let scan = scan_of(&mut lidar, &world, [0.0, 0.0, 0.0], 0.0);
        assert_eq!(scan.origin_enu_m, [0.0, 0.0, MIN_SENSOR_HEIGHT_M]);
        scan.validate().unwrap();
        assert!(lidar.is_buried(&world, &Vector3::new(10.0, 0.0, 1.0), 0.0));
    }

    #[test]
    fn a_box_behind_a_sphere_is_hidden_by_it() {
        let world = WorldMap {
            primitives: vec![
                boxed([10.0, 0.0, 5.0], [1.0, 1.0, 1.0]),
                Primitive::Sphere(Sphere {
                    center: Vector3::new(5.0, 0.0, 5.0),
                    radius: 1.0,
                }),
            ],
            ..WorldMap::default()
        };
        let mut lidar = Lidar::new(&three_rows());
        let scan = scan_of(&mut lidar, &world, [0.0, 0.0, 5.1], 0.0);
        let ahead = lidar.config.azimuth_columns();
        let (b, returned) = beams(&scan).nth(ahead).unwrap();
        assert!(returned && (b.norm() - 4.0).abs() < 0.1, "{b:?}");
        assert!(
            beams(&scan).all(|(b, r)| !r || b.norm() < 5.5),
            "no beam reaches the box"
        );
    }

    #[test]
    fn config_errors_name_the_lidar_key() {
        let key = |toml_text: &str| {
            toml::from_str::<LidarConfig>(toml_text)
                .unwrap()
                .validate()
                .unwrap_err()
        };
        assert_eq!(key("rate_hz = 0").key, "lidar.rate_hz");
        assert_eq!(key("rate_hz = 200").key, "lidar.rate_hz");
        assert_eq!(key("beams = 0").key, "lidar.beams");
        assert_eq!(key("min_elevation_deg = 20").key, "lidar.min_elevation_deg");
        assert_eq!(key("max_elevation_deg = 95").key, "lidar.max_elevation_deg");
        assert_eq!(key("azimuth_step_deg = 0").key, "lidar.azimuth_step_deg");
        assert_eq!(key("max_range_m = -1").key, "lidar.max_range_m");
        assert_eq!(
            key("range_noise_std_m = nan").key,
            "lidar.range_noise_std_m"
        );
        assert_eq!(
            key("mount_offset_m = [0, 0, 99]").key,
            "lidar.mount_offset_m"
        );
        let too_many = key("beams = 32\nazimuth_step_deg = 0.5");
        assert_eq!(too_many.key, "lidar.beams");
        assert!(too_many.why.contains("azimuth_step_deg") && too_many.why.contains("8192"));
        let typo = toml::from_str::<LidarConfig>("beam = 8")
            .unwrap_err()
            .to_string();
        assert!(typo.contains("beam"), "{typo}");
        LidarConfig::default().validate().unwrap();
    }

    #[test]
    fn the_default_scan_and_the_largest_one_fit_the_message() {
        let world = WorldMap {
            primitives: vec![boxed([10.5, 0.0, 10.0], [0.5, 30.0, 10.0])],
            ..WorldMap::default()
        };
        let largest = LidarConfig {
            beams: 8,
            azimuth_step_deg: 360.0 / 1024.0,
            ..LidarConfig::default()
        };
        for (config, n) in [(LidarConfig::default(), 5760), (largest, MAX_SCAN_POINTS)] {
            config.validate().unwrap();
            let scan = scan_of(&mut Lidar::new(&config), &world, [0.0, 0.0, 5.1], 0.0);
            assert_eq!(scan.n as usize, n);
            scan.validate().unwrap();
            assert!(scan.returned[..n].contains(&0) && scan.returned[..n].contains(&1));
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_scan_and_another_seed_other_noise() {
        let config = LidarConfig {
            seed: 3,
            ..LidarConfig::default()
        };
        let world = WorldMap::default();
        let scan = |config: &LidarConfig| {
            let mut lidar = Lidar::new(config);
            scan_of(&mut lidar, &world, [1.0, 2.0, 5.1], 0.5);
            scan_of(&mut lidar, &world, [1.0, 2.0, 5.1], 0.5)
        };
        assert_eq!(scan(&config), scan(&config));
        let other = LidarConfig {
            seed: 4,
            ..config.clone()
        };
        assert_ne!(scan(&config).beam_enu_m, scan(&other).beam_enu_m);
    }
}

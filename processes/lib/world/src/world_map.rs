//! The obstacles and the terrain of a scenario in exact geometry, read from the same map
//! specification the planner reads ([`MapSpec`]): the simulator's ground and collision watch, the
//! camera's rendered view and the flight's scoring all ask this one world.
//!
//! Primitives are exact. The height map, or the surface through the `terrain` point clouds, is the
//! terrain (bilinear, flat at 0 m outside it and when there is none). Other point clouds have no
//! exact surface: each point is a ball of half the map's voxel size ([`PointCloudObstacle`]), and
//! the report says the geometry is approximate.

use std::path::Path;

use nalgebra::Vector3;

use crate::cloud::PointCloudObstacle;
use crate::error::MapError;
use crate::geometry::{self, Primitive};
use crate::map::heightmap::HeightMap;
use crate::spec::{CloudKind, MapSpec};

/// Step along a segment when testing it against the terrain and point clouds, m.
const SEGMENT_STEP_M: f64 = 0.1;

/// A scenario's world in exact geometry.
#[derive(Debug, Clone, Default)]
pub struct WorldMap {
    pub primitives: Vec<Primitive>,
    pub terrain: Option<HeightMap>,
    /// Only when the spec has point clouds: all of them, as one obstacle.
    pub clouds: Option<std::sync::Arc<PointCloudObstacle>>,
}

impl WorldMap {
    /// The world of `spec`; relative paths are resolved against `file` (the scenario or
    /// config file), errors name `map.<field>` and the file.
    pub fn from_spec(spec: &MapSpec, file: &Path) -> Result<Self, MapError> {
        let primitives = spec.primitives(file)?;
        let clouds = spec.load_clouds(file)?;
        let terrain = spec.terrain(file, &clouds)?;
        let obstacle_points: Vec<Vector3<f64>> = clouds
            .into_iter()
            .filter(|c| c.kind != CloudKind::Terrain)
            .flat_map(|c| c.points)
            .collect();
        let clouds = (!obstacle_points.is_empty()).then(|| {
            std::sync::Arc::new(PointCloudObstacle::new(
                obstacle_points,
                0.5 * spec.voxel_size_m,
            ))
        });
        Ok(Self {
            primitives,
            terrain,
            clouds,
        })
    }

    /// Ground height at `(x, y)`, m.
    pub fn ground(&self, x: f64, y: f64) -> f64 {
        self.terrain
            .as_ref()
            .and_then(|t| t.height_at(x, y))
            .unwrap_or(0.0)
    }

    /// Distance from `p` to the nearest obstacle (primitives and point clouds; not the ground),
    /// negative inside one, m. Infinity in an empty world.
    pub fn obstacle_distance(&self, p: &Vector3<f64>) -> f64 {
        let d = geometry::signed_distance(&self.primitives, p);
        match &self.clouds {
            Some(c) => d.min(c.distance(p)),
            None => d,
        }
    }

    /// Height of `p` above the ground, m.
    pub fn height_above_ground(&self, p: &Vector3<f64>) -> f64 {
        p.z - self.ground(p.x, p.y)
    }

    /// Whether the segment `a`–`b` meets no obstacle and stays above the ground (the ground is
    /// checked every 0.1 m; the segment's ends themselves may touch it).
    pub fn segment_is_clear(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        if !geometry::segment_is_clear(&self.primitives, a, b) {
            return false;
        }
        if self.terrain.is_none() && self.clouds.is_none() {
            return true;
        }
        let d = b - a;
        let n = (d.norm() / SEGMENT_STEP_M).ceil().max(1.0) as usize;
        (1..n).all(|i| {
            let p = a + d * (i as f64 / n as f64);
            self.height_above_ground(&p) > 0.0
                && self.clouds.as_ref().is_none_or(|c| c.distance(&p) > 0.0)
        })
    }

    /// Whether the world is empty (no primitive, terrain or point cloud).
    pub fn is_empty(&self) -> bool {
        self.primitives.is_empty() && self.terrain.is_none() && self.clouds.is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(json: &str) -> MapSpec {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn a_box_blocks_the_line_of_sight_and_is_at_its_distance() {
        let m = WorldMap::from_spec(
            &spec(
                r#"{"bounds":{"min":[-10,-10,0],"max":[10,10,10]},"voxel_size_m":0.5,
                "primitives":[{"type":"box","center":[0,0,2],"half_extents":[1,1,2]}]}"#,
            ),
            Path::new("x.toml"),
        )
        .unwrap();
        let (a, b) = (Vector3::new(-5.0, 0.0, 1.0), Vector3::new(5.0, 0.0, 1.0));
        assert!(!m.segment_is_clear(&a, &b));
        assert!(m.segment_is_clear(&a, &Vector3::new(-5.0, 5.0, 1.0)));
        assert!((m.obstacle_distance(&a) - 4.0).abs() < 1e-9);
        assert_eq!(m.ground(3.0, 3.0), 0.0);
    }

    #[test]
    fn a_hill_of_the_height_map_raises_the_ground_and_hides_what_is_behind_it() {
        let dir = tempfile::tempdir().unwrap();
        let hm = dir.path().join("hill.txt");
        // 3 x 3 samples 10 m apart, 8 m high in the middle.
        std::fs::write(&hm, "cell_size 10\norigin -10 -10\n0 0 0\n0 8 0\n0 0 0\n").unwrap();
        let file = dir.path().join("scenario.toml");
        let m = WorldMap::from_spec(
            &spec(&format!(
                r#"{{"bounds":{{"min":[-10,-10,0],"max":[10,10,10]}},"voxel_size_m":0.5,
                "height_map":{{"file":"{}"}}}}"#,
                hm.display()
            )),
            &file,
        )
        .unwrap();
        assert!((m.ground(0.0, 0.0) - 8.0).abs() < 1e-9);
        assert!((m.ground(-5.0, 0.0) - 4.0).abs() < 1e-9);
        let (a, b) = (Vector3::new(-9.0, 0.0, 1.0), Vector3::new(9.0, 0.0, 1.0));
        assert!(!m.segment_is_clear(&a, &b), "the hill hides b from a");
        let (a, b) = (Vector3::new(-9.0, 0.0, 12.0), Vector3::new(9.0, 0.0, 12.0));
        assert!(m.segment_is_clear(&a, &b));
    }

    #[test]
    fn a_wall_of_cloud_points_blocks_the_line_of_sight_and_is_at_its_distance() {
        let dir = tempfile::tempdir().unwrap();
        // A wall of points 0.2 m apart in the plane x = 0.
        let mut xyz = String::new();
        for i in -10..=10 {
            for k in 0..=20 {
                xyz += &format!("0 {} {}\n", i as f64 * 0.2, k as f64 * 0.2);
            }
        }
        std::fs::write(dir.path().join("wall.xyz"), xyz).unwrap();
        let m = WorldMap::from_spec(
            &spec(
                r#"{"bounds":{"min":[-10,-10,0],"max":[10,10,10]},"voxel_size_m":0.2,
                "point_clouds":["wall.xyz"]}"#,
            ),
            &dir.path().join("scenario.json"),
        )
        .unwrap();
        let (a, b) = (Vector3::new(-5.0, 0.0, 1.0), Vector3::new(5.0, 0.0, 1.0));
        assert!(!m.segment_is_clear(&a, &b), "the wall hides b from a");
        assert!(m.segment_is_clear(&a, &Vector3::new(-5.0, 5.0, 1.0)));
        assert!((m.obstacle_distance(&a) - 4.9).abs() < 1e-9);
        assert!(!m.is_empty());
    }

    #[test]
    fn a_terrain_cloud_is_the_ground_and_a_map_takes_one_ground_only() {
        let dir = tempfile::tempdir().unwrap();
        // A ramp z = 0.2 x sampled every 2 m.
        let mut xyz = String::new();
        for j in -5..=5 {
            for i in -5..=5 {
                xyz += &format!("{} {} {}\n", 2 * i, 2 * j, 0.4 * i as f64);
            }
        }
        std::fs::write(dir.path().join("dem.xyz"), xyz).unwrap();
        std::fs::write(dir.path().join("hill.csv"), "0,0\n0,0\n").unwrap();
        let file = dir.path().join("scenario.json");
        let m = WorldMap::from_spec(
            &spec(
                r#"{"bounds":{"min":[-10,-10,-3],"max":[10,10,10]},"voxel_size_m":0.25,
                "point_clouds":[{"file":"dem.xyz","kind":"terrain"}]}"#,
            ),
            &file,
        )
        .unwrap();
        assert!(
            m.clouds.is_none(),
            "terrain points are ground, not obstacles"
        );
        assert!(
            (m.ground(3.3, -1.7) - 0.66).abs() < 1e-9,
            "{}",
            m.ground(3.3, -1.7)
        );
        let both = WorldMap::from_spec(
            &spec(
                r#"{"bounds":{"min":[-10,-10,-3],"max":[10,10,10]},"voxel_size_m":0.25,
                "height_map":{"file":"hill.csv"},
                "point_clouds":[{"file":"dem.xyz","kind":"terrain"}]}"#,
            ),
            &file,
        )
        .unwrap_err()
        .to_string();
        assert!(both.contains("map.point_clouds[0].kind"), "{both}");
        let no_origin = WorldMap::from_spec(
            &spec(
                r#"{"bounds":{"min":[-10,-10,-3],"max":[10,10,10]},"voxel_size_m":0.25,
                "point_clouds":["dem.xyz",{"file":"dem.xyz","kind":"surface"}]}"#,
            ),
            &file,
        )
        .unwrap_err()
        .to_string();
        assert!(
            no_origin.contains("map.point_clouds[1].origin") && no_origin.contains("VIEWPOINT"),
            "{no_origin}"
        );
        let typo = serde_json::from_str::<MapSpec>(
            r#"{"bounds":{"min":[0,0,0],"max":[1,1,1]},"voxel_size_m":0.25,
            "point_clouds":[{"file":"a.xyz","knd":"terrain"}]}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(typo.contains("knd"), "{typo}");
    }
}

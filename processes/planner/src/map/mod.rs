//! The planner's distance map of a world [`MapSpec`]: primitives (exact distances or rasterised),
//! point clouds and the height map go into a [`SignedDistanceMap`], read from or written to the
//! [`cache`] when the spec names one.

pub mod cache;

use std::path::Path;
use std::time::Instant;

use serde::Serialize;
use world::spec::{MapSpec, PrimitiveDistance};
use world::MapError;

use crate::error::ScenarioError;
use crate::grid::GridSpec;
use crate::occupancy::OccupancyGrid;
use crate::sdf::SignedDistanceMap;
use cache::CacheOutcome;

/// How a map was obtained.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MapReport {
    pub dims: [usize; 3],
    pub voxel_size_m: f64,
    pub occupied_voxels: Option<usize>,
    pub build_time_s: f64,
    /// `"hit"`, `"rebuilt: <reason>"`, or absent without a cache.
    pub cache: Option<String>,
}

/// Building the planner's distance map from a map specification (a trait because the spec is the
/// world's type and the distance map the planner's).
pub trait BuildDistanceMap {
    /// Builds (or reads from the cache) the distance map. `file` is the scenario or config
    /// file the relative paths are resolved against.
    fn build(&self, file: &Path) -> Result<(SignedDistanceMap, MapReport), ScenarioError>;
}

impl BuildDistanceMap for MapSpec {
    fn build(&self, file: &Path) -> Result<(SignedDistanceMap, MapReport), ScenarioError> {
        let started = Instant::now();
        let base = file.parent().unwrap_or(Path::new("."));
        let primitives = self.primitives(file)?;
        let grid = GridSpec::from_bounds(
            self.bounds.min.into(),
            self.bounds.max.into(),
            self.voxel_size_m,
        )
        .map_err(|e| ScenarioError::Field {
            path: file.into(),
            field: "map.bounds".into(),
            message: e.to_string(),
        })?;
        let mut occupied = None;
        let mut build = || -> Result<SignedDistanceMap, MapError> {
            let primitives_only = self.point_clouds.is_empty() && self.height_map.is_none();
            if primitives_only && self.primitive_distance == PrimitiveDistance::Analytic {
                return SignedDistanceMap::from_primitives(grid, &primitives, self.truncation_m);
            }
            let mut occ = OccupancyGrid::new(grid);
            for p in &primitives {
                occ.insert_primitive(p);
            }
            for cloud in &self.point_clouds {
                occ.insert_points(&world::map::load_point_cloud(&base.join(cloud))?);
            }
            if let Some(hm) = &self.height_map {
                occ.insert_height_map(&hm.load(base)?);
            }
            occupied = Some(occ.count_occupied());
            SignedDistanceMap::from_occupancy(&occ, self.truncation_m)
        };
        let (map, cache) = match &self.cache {
            None => (build()?, None),
            Some(cache_file) => {
                let key = source_key(self, base)?;
                let (map, outcome) = cache::load_or_build(&base.join(cache_file), key, build)?;
                let note = match outcome {
                    CacheOutcome::Hit => "hit".to_string(),
                    CacheOutcome::Rebuilt { reason } => format!("rebuilt: {reason}"),
                };
                (map, Some(note))
            }
        };
        let report = MapReport {
            dims: map.grid().dims,
            voxel_size_m: map.grid().voxel_size,
            occupied_voxels: occupied,
            build_time_s: started.elapsed().as_secs_f64(),
            cache,
        };
        Ok((map, report))
    }
}

/// The cache key: the spec and the bytes of every file it reads.
fn source_key(spec: &MapSpec, base: &Path) -> Result<u32, MapError> {
    let spec_bytes = serde_json::to_vec(spec).unwrap_or_default();
    let mut files = Vec::new();
    let paths = spec
        .point_clouds
        .iter()
        .chain(spec.height_map.as_ref().map(|h| &h.file));
    for p in paths {
        let path = base.join(p);
        files.push(std::fs::read(&path).map_err(|source| MapError::Io { path, source })?);
    }
    let mut parts: Vec<&[u8]> = vec![&spec_bytes];
    parts.extend(files.iter().map(Vec::as_slice));
    Ok(cache::source_key(&parts))
}

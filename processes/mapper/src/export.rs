//! What a flight leaves behind: the surface as a PLY point cloud (the world crate's loader reads
//! it, so a learnt map can be given as a map next time), the fields as a planner map cache, and
//! the measures of the map against a known truth for the flight report.

use std::path::Path;

use nalgebra::Vector3;

use crate::error::MapperError;
use crate::mapper::Mapper;
use crate::tsdf::VoxelState;

/// The weight both voxels of a surface crossing need: one full observation.
const SURFACE_WEIGHT: f32 = 1.0;

/// How far the mapped surface lies from the true one, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceError {
    /// Surface points measured.
    pub points: usize,
    pub median_m: f64,
    pub p90_m: f64,
    pub max_m: f64,
}

impl Mapper {
    /// The surface: a point wherever the TSDF changes sign between two neighbouring voxels that
    /// each carry at least one full observation's weight, interpolated linearly between their
    /// centres. A voxel with less was only ever seen well behind a return (the drop-off's weight):
    /// typically just past a grazing surface's edge, where views disagree and no surface was
    /// measured.
    pub fn surface_points(&self) -> Vec<Vector3<f64>> {
        let g = self.tsdf.grid;
        let (d, w) = (&self.tsdf.distance_m, &self.tsdf.weight);
        let strides = [1, g.dims[0], g.dims[0] * g.dims[1]];
        let mut out = Vec::new();
        for k in 0..g.dims[2] {
            for j in 0..g.dims[1] {
                for i in 0..g.dims[0] {
                    let a = g.index(i, j, k);
                    if w[a] < SURFACE_WEIGHT {
                        continue;
                    }
                    let v = [i, j, k];
                    for axis in 0..3 {
                        if v[axis] + 1 >= g.dims[axis] {
                            continue;
                        }
                        let b = a + strides[axis];
                        if w[b] < SURFACE_WEIGHT || (d[a] >= 0.0) == (d[b] >= 0.0) {
                            continue;
                        }
                        let s = (d[a] / (d[a] - d[b])) as f64;
                        let mut p = g.center(i, j, k);
                        p[axis] += s * g.voxel_size;
                        out.push(p);
                    }
                }
            }
        }
        out
    }

    /// Writes [`Mapper::surface_points`] as a binary little-endian PLY file of `double` x, y, z
    /// vertices.
    pub fn write_surface_ply(&self, path: &Path) -> Result<(), MapperError> {
        let points = self.surface_points();
        let mut bytes = format!(
            "ply\nformat binary_little_endian 1.0\ncomment CinePilot mapper surface, ENU m\nelement vertex {}\nproperty double x\nproperty double y\nproperty double z\nend_header\n",
            points.len()
        )
        .into_bytes();
        bytes.reserve(24 * points.len());
        for p in &points {
            for v in p.iter() {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
        Ok(world::map::write_atomically(path, &bytes)?)
    }

    /// Writes the planner map ([`Mapper::to_planner_map`]) as a `planner::map::cache` file of
    /// source key `key`, so the learnt map is a given map next time.
    pub fn write_cache(&self, path: &Path, key: u32) -> Result<(), MapperError> {
        let bytes = planner::map::cache::encode(&self.to_planner_map(), key);
        Ok(world::map::write_atomically(path, &bytes)?)
    }

    /// The error of the surface points against `truth` (the true signed distance at a point),
    /// `None` without surface points.
    pub fn surface_error(&self, truth: impl Fn(&Vector3<f64>) -> f64) -> Option<SurfaceError> {
        let mut errors: Vec<f64> = self
            .surface_points()
            .iter()
            .map(|p| truth(p).abs())
            .collect();
        if errors.is_empty() {
            return None;
        }
        errors.sort_by(f64::total_cmp);
        let at = |q: f64| errors[((errors.len() - 1) as f64 * q).round() as usize];
        Some(SurfaceError {
            points: errors.len(),
            median_m: at(0.5),
            p90_m: at(0.9),
            max_m: errors[errors.len() - 1],
        })
    }

    /// Share of the voxels whose centres lie within `within_m` of the true surface (|`truth`| at
    /// most that) that have been observed; 1 when there are none.
    pub fn coverage(&self, truth: impl Fn(&Vector3<f64>) -> f64, within_m: f64) -> f64 {
        let g = self.tsdf.grid;
        let (mut near, mut known) = (0usize, 0usize);
        for k in 0..g.dims[2] {
            for j in 0..g.dims[1] {
                for i in 0..g.dims[0] {
                    if truth(&g.center(i, j, k)).abs() <= within_m {
                        near += 1;
                        known += usize::from(self.voxel_state([i, j, k]) != VoxelState::Unknown);
                    }
                }
            }
        }
        if near == 0 {
            1.0
        } else {
            known as f64 / near as f64
        }
    }
}

//! The learnt map against the world (`map` in the report of a `--unknown-map` flight): how far
//! the mapper's surface points lie from the true surface, and how much of the true surface
//! near the flight the map came to know.
//!
//! The truth at a point is its signed distance to the world: the nearer of the obstacles
//! (exact for primitives) and the ground. Coverage counts the voxels within one voxel of the
//! true surface and within the sensor's range of the drone's path; a voxel is known unless its
//! collision field is solid while its sight field is clear (the mark of unknown space). Parts
//! of the surface no viewpoint of the flight could see (the far sides of buildings) count
//! against it, so it is a floor on what was seen, not a percentage of the visible.

use std::path::Path;

use eval::metrics::Spread;
use nalgebra::Vector3;
use serde::Serialize;
use world::WorldMap;

use super::record::Recording;

/// The learnt map's score.
#[derive(Debug, Clone, Serialize)]
pub struct MapScore {
    pub surface_points: usize,
    /// [m] |true signed distance| at each surface point.
    pub surface_error_m: Spread,
    /// Share of the true surface near the path that the map knows.
    pub coverage_near_path: f64,
    /// [m] the range the coverage is counted within.
    pub range_m: f64,
    /// Voxels the map knows (free or occupied), of the whole grid.
    pub known_voxels: usize,
    pub grid_voxels: usize,
    pub files: Vec<std::path::PathBuf>,
}

/// The true signed distance to `world` at `p`.
fn truth(world: &WorldMap, p: &Vector3<f64>) -> f64 {
    world.obstacle_distance(p).min(world.height_above_ground(p))
}

/// Scores the map in `dir` (`surface.ply`, `map.sdf`); `Err` says what is missing.
pub fn score(
    dir: &Path,
    world: &WorldMap,
    rec: &Recording,
    range_m: f64,
) -> Result<MapScore, String> {
    let ply = dir.join("surface.ply");
    let sdf = dir.join("map.sdf");
    let points = world::map::ply::load(&ply).map_err(|e| format!("{}: {e}", ply.display()))?;
    let errors: Vec<f64> = points.iter().map(|p| truth(world, p).abs()).collect();
    let (map, _) = planner::map::cache::load_or_build(&sdf, mapper::CACHE_KEY, || {
        Err(world::MapError::Grid("not the mapper's learnt map".into()))
    })
    .map_err(|e| format!("{}: {e}", sdf.display()))?;
    let g = *map.grid();
    let (collision, sight) = (map.values(), map.sight().values());
    let unknown = |i: usize| collision[i] < 0.0 && sight[i] > 0.0;
    let known_voxels = (0..g.len()).filter(|&i| !unknown(i)).count();
    // The path every 2 m, to keep the range test cheap.
    let mut path: Vec<Vector3<f64>> = Vec::new();
    for (_, m) in &rec.truth {
        let p = Vector3::from(m.drone_pos_enu_m);
        if path.last().is_none_or(|q| (p - q).norm() >= 2.0) {
            path.push(p);
        }
    }
    let h = g.voxel_size;
    let (mut near, mut known) = (0usize, 0usize);
    for k in 0..g.dims[2] {
        for j in 0..g.dims[1] {
            for i in 0..g.dims[0] {
                let c = g.center(i, j, k);
                if truth(world, &c).abs() > h || !path.iter().any(|q| (c - q).norm() <= range_m) {
                    continue;
                }
                near += 1;
                known += !unknown(g.index(i, j, k)) as usize;
            }
        }
    }
    Ok(MapScore {
        surface_points: points.len(),
        surface_error_m: Spread::of(&errors),
        coverage_near_path: known as f64 / near.max(1) as f64,
        range_m,
        known_voxels,
        grid_voxels: g.len(),
        files: vec![ply, sdf],
    })
}

/// One line for the terminal.
pub fn print(m: &MapScore) {
    println!(
        "  learnt map: {} surface points, error from the true surface median {:.2} / p90 {:.2} / max {:.2} m; {:.1} % of the true surface within {:.0} m of the path known; {} of {} voxels known",
        m.surface_points,
        m.surface_error_m.median,
        m.surface_error_m.p90,
        m.surface_error_m.max,
        100.0 * m.coverage_near_path,
        m.range_m,
        m.known_voxels,
        m.grid_voxels
    );
}

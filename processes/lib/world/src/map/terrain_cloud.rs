//! A ground surface from scattered samples (a `terrain` point cloud: a DEM exported as points, an
//! aerial LiDAR ground class), as a [`HeightMap`] at the map's voxel size.
//!
//! Samples are usually coarser than the voxels (a 1–2 m DEM under 0.25 m voxels), and a surface
//! that fills only the voxels its samples fall in is a sieve the planner flies through. So the
//! samples are triangulated (Delaunay, in the horizontal plane) and each node of the height grid
//! takes the height of the triangle above it: exact at the samples and on every plane between
//! them. A triangle steeper than 63° (a cliff, a wall) stands at its highest corner instead, so
//! the ground never sinks below a cliff's top near its edge; a triangle with an edge longer than
//! three sample spacings spans a gap in the data and fills nothing. A node no triangle covers
//! (outside the samples' hull, in a gap) is unknown ground and stands at the cloud's highest
//! sample: the drone may fly over it, never into it.

use std::path::Path;

use nalgebra::{Vector2, Vector3};

use super::heightmap::HeightMap;
use crate::cloud::PointCloudObstacle;
use crate::error::MapError;

/// A triangle rising more than this per metre across is a cliff or a wall (63°), not a slope.
const CLIFF_SLOPE: f64 = 2.0;

/// A triangle with an edge longer than this many sample spacings spans a gap in the data.
const MAX_EDGE_SPACINGS: f64 = 3.0;

/// Most nodes a terrain grid may have (8 bytes each).
const MAX_NODES: f64 = (1u64 << 26) as f64;

/// A terrain cloud turned into a height map, with what it took.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudTerrain {
    pub height_map: HeightMap,
    /// Median horizontal distance between neighbouring samples, m.
    pub spacing_m: f64,
    /// Nodes no sample reached (set to the highest sample).
    pub unknown_nodes: usize,
}

/// The ground through `points` on a grid of `cell_m` spacing covering their horizontal extent.
/// `path` names the cloud in errors.
pub fn terrain_from_points(
    points: &[Vector3<f64>],
    cell_m: f64,
    path: &Path,
) -> Result<CloudTerrain, MapError> {
    let bad = |message: String| MapError::Content {
        path: path.into(),
        message,
    };
    if !(cell_m.is_finite() && cell_m > 0.0) {
        return Err(bad(format!(
            "the terrain's cell must be a positive number of metres, got {cell_m}"
        )));
    }
    let points: Vec<&Vector3<f64>> = points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .collect();
    if points.len() < 3 {
        return Err(bad(format!(
            "a terrain cloud needs at least 3 finite points, found {}",
            points.len()
        )));
    }
    let (mut lo, mut hi) = (
        Vector2::repeat(f64::INFINITY),
        Vector2::repeat(f64::NEG_INFINITY),
    );
    let mut top = f64::NEG_INFINITY;
    for p in &points {
        lo = lo.inf(&p.xy());
        hi = hi.sup(&p.xy());
        top = top.max(p.z);
    }
    let (cols_f, rows_f) = (
        ((hi.x - lo.x) / cell_m).ceil() + 1.0,
        ((hi.y - lo.y) / cell_m).ceil() + 1.0,
    );
    if !(cols_f * rows_f).is_finite() || cols_f * rows_f > MAX_NODES {
        return Err(bad(format!(
            "the terrain spans {:.0} x {:.0} m, {cols_f:.0} x {rows_f:.0} nodes at {cell_m} m: more than {MAX_NODES} nodes; use larger voxels",
            hi.x - lo.x,
            hi.y - lo.y
        )));
    }
    let (cols, rows) = ((cols_f as usize).max(2), (rows_f as usize).max(2));
    let flat: Vec<Vector3<f64>> = points.iter().map(|p| Vector3::new(p.x, p.y, 0.0)).collect();
    let spacing_m = PointCloudObstacle::new(flat, 0.0)
        .median_spacing(4096)
        .ok_or_else(|| bad("a terrain cloud needs points at distinct positions".into()))?;

    let mut heights = vec![f64::NEG_INFINITY; rows * cols];
    let xy: Vec<delaunator::Point> = points
        .iter()
        .map(|p| delaunator::Point { x: p.x, y: p.y })
        .collect();
    let triangulation = delaunator::triangulate(&xy);
    for t in triangulation.triangles.chunks_exact(3) {
        let [a, b, c] = [points[t[0]], points[t[1]], points[t[2]]];
        let longest = [(a, b), (b, c), (c, a)]
            .iter()
            .map(|(p, q)| (p.xy() - q.xy()).norm())
            .fold(0.0, f64::max);
        if longest > MAX_EDGE_SPACINGS * spacing_m {
            continue;
        }
        let (z_lo, z_hi) = (a.z.min(b.z).min(c.z), a.z.max(b.z).max(c.z));
        let steep = z_hi - z_lo > CLIFF_SLOPE * longest;
        let det = (b.x - a.x) * (c.y - a.y) - (c.x - a.x) * (b.y - a.y);
        if det.abs() < 1e-12 {
            continue;
        }
        let node = |v: f64, lo_v: f64| ((v - lo_v) / cell_m).max(0.0);
        let (c0, c1) = (
            node(a.x.min(b.x).min(c.x), lo.x).floor() as usize,
            (node(a.x.max(b.x).max(c.x), lo.x).ceil() as usize).min(cols - 1),
        );
        let (r0, r1) = (
            node(a.y.min(b.y).min(c.y), lo.y).floor() as usize,
            (node(a.y.max(b.y).max(c.y), lo.y).ceil() as usize).min(rows - 1),
        );
        for r in r0..=r1 {
            for col in c0..=c1 {
                let (x, y) = (lo.x + col as f64 * cell_m, lo.y + r as f64 * cell_m);
                let wb = ((x - a.x) * (c.y - a.y) - (c.x - a.x) * (y - a.y)) / det;
                let wc = ((b.x - a.x) * (y - a.y) - (x - a.x) * (b.y - a.y)) / det;
                let wa = 1.0 - wb - wc;
                if wa < -1e-9 || wb < -1e-9 || wc < -1e-9 {
                    continue;
                }
                let z = if steep {
                    z_hi
                } else {
                    wa * a.z + wb * b.z + wc * c.z
                };
                let h = &mut heights[r * cols + col];
                *h = h.max(z);
            }
        }
    }
    let mut unknown_nodes = 0;
    for h in &mut heights {
        if !h.is_finite() {
            *h = top;
            unknown_nodes += 1;
        }
    }
    Ok(CloudTerrain {
        height_map: HeightMap {
            origin: lo,
            cell_size: cell_m,
            rows,
            cols,
            heights,
        },
        spacing_m,
        unknown_nodes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples of `f` on a regular grid of `step` over the square `-half..half`.
    fn grid_samples(f: impl Fn(f64, f64) -> f64, half: f64, step: f64) -> Vec<Vector3<f64>> {
        let n = (2.0 * half / step).round() as usize;
        let mut out = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (-half + i as f64 * step, -half + j as f64 * step);
                out.push(Vector3::new(x, y, f(x, y)));
            }
        }
        out
    }

    #[test]
    fn a_coarse_slope_becomes_a_closed_surface_exactly_on_the_plane() {
        let f = |x: f64, y: f64| 0.3 * x + 0.1 * y + 5.0;
        let t = terrain_from_points(&grid_samples(f, 20.0, 1.5), 0.25, Path::new("t.xyz")).unwrap();
        assert!((t.spacing_m - 1.5).abs() < 1e-9, "{}", t.spacing_m);
        assert_eq!(t.unknown_nodes, 0);
        for k in 0..2000 {
            let (x, y) = (
                ((k * 37) % 397) as f64 / 10.0 - 19.8,
                ((k * 91) % 389) as f64 / 10.0 - 19.4,
            );
            let h = t.height_map.height_at(x, y).unwrap();
            let truth = f(x, y);
            // A plane is interpolated exactly.
            assert!((h - truth).abs() < 1e-6, "({x}, {y}): {h} vs {truth}");
        }
    }

    #[test]
    fn a_cliff_is_kept_at_its_top_and_a_gap_in_the_samples_is_unknown_ground_at_the_top() {
        let cliff = |x: f64, _y: f64| if x > 0.3 { 12.0 } else { 2.0 };
        let mut pts = grid_samples(cliff, 10.0, 2.0);
        // A hole of 8 m in the samples.
        pts.retain(|p| !(p.x.abs() < 4.5 && p.y > 4.0));
        let t = terrain_from_points(&pts, 0.5, Path::new("t.xyz")).unwrap();
        assert!(t.height_map.height_at(0.5, -3.0).unwrap() >= 12.0 - 1e-9);
        assert!((t.height_map.height_at(-3.0, -3.0).unwrap() - 2.0).abs() < 1e-9);
        assert!(t.unknown_nodes > 0);
        assert!((t.height_map.height_at(-1.0, 7.5).unwrap() - 12.0).abs() < 1e-9);
    }

    #[test]
    fn too_few_points_or_too_many_nodes_are_refused_naming_the_file() {
        let two = [Vector3::zeros(), Vector3::x()];
        let e = terrain_from_points(&two, 0.5, Path::new("dem.xyz")).unwrap_err();
        assert!(e.to_string().contains("dem.xyz") && e.to_string().contains("3 finite"));
        let wide = [
            Vector3::zeros(),
            Vector3::new(1e6, 0.0, 0.0),
            Vector3::new(0.0, 1e6, 0.0),
        ];
        let e = terrain_from_points(&wide, 0.01, Path::new("dem.xyz")).unwrap_err();
        assert!(e.to_string().contains("use larger voxels"), "{e}");
    }
}

//! A `surface` point cloud (the returns of a range sensor at a known origin) integrated into the
//! voxel grid projectively, as TSDF integration does: each voxel is looked up in the scan's range
//! image along its direction from the sensor. In front of the return it is free, at the return
//! it is the surface, behind it unknown; a direction with no return is open (the sky, or beyond
//! the sensor's range).
//!
//! The range image's bins are 1.5 times the scan's own angular spacing (the median angle between
//! neighbouring returns), and a bin without a return between bins with returns takes the
//! nearest of theirs: so a scan that is sparse against the voxels never leaves a sieve of empty
//! bins through which free space would leak behind the surface. Each bin keeps its nearest
//! return, which errs toward more unknown (solid) space, never less.

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Vector3;
use world::cloud::PointCloudObstacle;

use crate::grid::GridSpec;
use crate::occupancy::OccupancyGrid;

/// Most bins a range image may have (4 bytes each).
const MAX_BINS: f64 = (1u64 << 24) as f64;
/// Half the diagonal of a unit voxel: the reach of a voxel from its centre, in voxels.
const HALF_DIAGONAL: f64 = 0.866;

/// The nearest return in each direction bin (elevation rows, azimuth columns), m.
#[derive(Debug, Clone)]
pub struct RangeImage {
    origin: Vector3<f64>,
    /// Bin size in elevation and azimuth, rad.
    bin_rad: f64,
    n_el: usize,
    n_az: usize,
    /// `f32::INFINITY` where no return fell.
    range: Vec<f32>,
    /// Median angle between neighbouring returns, rad.
    pub angular_spacing_rad: f64,
}

fn direction(d: &Vector3<f64>) -> (f64, f64, f64) {
    let r = d.norm();
    (r, (d.z / r).clamp(-1.0, 1.0).asin(), d.y.atan2(d.x))
}

impl RangeImage {
    /// The range image of `points` seen from `origin`; `None` when the points have no two
    /// distinct directions.
    pub fn new(origin: Vector3<f64>, points: &[Vector3<f64>]) -> Option<Self> {
        let dirs: Vec<Vector3<f64>> = points
            .iter()
            .map(|p| p - origin)
            .filter(|d| d.iter().all(|v| v.is_finite()) && d.norm() > 1e-6)
            .map(|d| d.normalize())
            .collect();
        // Chords between unit vectors are angles to well within a percent at scan spacings.
        let angular_spacing_rad = PointCloudObstacle::new(dirs, 0.0).median_spacing(4096)?;
        let mut bin_rad = (1.5 * angular_spacing_rad).max(1e-4);
        while (PI / bin_rad).ceil() * (2.0 * PI / bin_rad).ceil() > MAX_BINS {
            bin_rad *= 1.25;
        }
        let (n_el, n_az) = (
            (PI / bin_rad).ceil() as usize,
            (2.0 * PI / bin_rad).ceil() as usize,
        );
        let mut image = Self {
            origin,
            bin_rad,
            n_el,
            n_az,
            range: vec![f32::INFINITY; n_el * n_az],
            angular_spacing_rad,
        };
        for p in points {
            let d = p - origin;
            if !(d.iter().all(|v| v.is_finite()) && d.norm() > 1e-6) {
                continue;
            }
            let (r, el, az) = direction(&d);
            let b = image.bin(el, az);
            image.range[b] = image.range[b].min(r as f32);
        }
        image.fill_holes();
        Some(image)
    }

    fn row(&self, el: f64) -> usize {
        (((el + FRAC_PI_2) / self.bin_rad) as usize).min(self.n_el - 1)
    }

    fn col(&self, az: f64) -> usize {
        (((az + PI) / self.bin_rad) as usize).min(self.n_az - 1)
    }

    fn bin(&self, el: f64, az: f64) -> usize {
        self.row(el) * self.n_az + self.col(az)
    }

    /// Azimuth bins spanning one elevation bin's width at row `row` (more near the poles).
    fn az_reach(&self, row: usize, bins: usize) -> usize {
        let el = -FRAC_PI_2 + (row as f64 + 0.5) * self.bin_rad;
        ((bins as f64 / el.cos().max(1e-3)).ceil() as usize).min(self.n_az / 2)
    }

    /// The nearest return within `bins` bins of (`row`, `col`) (azimuth wraps around).
    fn nearest_around(&self, row: usize, col: usize, bins: usize) -> (f32, usize) {
        let (mut best, mut count) = (f32::INFINITY, 0);
        let reach = self.az_reach(row, bins) as isize;
        for r in row.saturating_sub(bins)..=(row + bins).min(self.n_el - 1) {
            for dc in -reach..=reach {
                let c = (col as isize + dc).rem_euclid(self.n_az as isize) as usize;
                let v = self.range[r * self.n_az + c];
                if v.is_finite() {
                    best = best.min(v);
                    count += 1;
                }
            }
        }
        (best, count)
    }

    /// An empty bin with returns on two sides or more takes the nearest of them.
    fn fill_holes(&mut self) {
        let mut filled = self.range.clone();
        for row in 0..self.n_el {
            for col in 0..self.n_az {
                let b = row * self.n_az + col;
                if self.range[b].is_infinite() {
                    let (best, count) = self.nearest_around(row, col, 1);
                    if count >= 2 {
                        filled[b] = best;
                    }
                }
            }
        }
        self.range = filled;
    }
}

/// What the surface scans say of each voxel, accumulated over scans.
#[derive(Debug, Clone)]
pub struct SurfaceScans {
    grid: GridSpec,
    /// Bits: [`HIT`], [`FREE`], [`BEHIND`].
    state: Vec<u8>,
}

const HIT: u8 = 1;
const FREE: u8 = 2;
const BEHIND: u8 = 4;

impl SurfaceScans {
    pub fn new(grid: GridSpec) -> Self {
        Self {
            grid,
            state: vec![0; grid.len()],
        }
    }

    /// Classifies every voxel against one scan.
    pub fn integrate(&mut self, image: &RangeImage) {
        let g = self.grid;
        let reach = HALF_DIAGONAL * g.voxel_size;
        for k in 0..g.dims[2] {
            for j in 0..g.dims[1] {
                for i in 0..g.dims[0] {
                    let d = g.center(i, j, k) - image.origin;
                    let rho = d.norm();
                    if rho < 1e-9 {
                        self.state[g.index(i, j, k)] |= FREE;
                        continue;
                    }
                    let (_, el, az) = direction(&d);
                    // A voxel wider than a bin is looked up in every bin it covers.
                    let bins = ((reach / rho) / image.bin_rad).floor().min(8.0) as usize;
                    let range = if bins == 0 {
                        image.range[image.bin(el, az)]
                    } else {
                        image.nearest_around(image.row(el), image.col(az), bins).0
                    } as f64;
                    let s = if range.is_infinite() || rho < range - reach {
                        FREE
                    } else if rho <= range + reach {
                        HIT
                    } else {
                        BEHIND
                    };
                    self.state[g.index(i, j, k)] |= s;
                }
            }
        }
    }

    /// Marks occupied every voxel a scan returned from, and with `unknown` every voxel behind a
    /// return that no scan saw free (unknown space is solid for collision, not for sight).
    pub fn apply(&self, occupancy: &mut OccupancyGrid, unknown: bool) {
        for (o, &s) in occupancy.occupied_mut().iter_mut().zip(&self.state) {
            *o |= s & HIT != 0 || (unknown && s & BEHIND != 0 && s & FREE == 0);
        }
    }

    /// Voxels behind a return that no scan saw: unknown.
    pub fn unknown_voxels(&self) -> usize {
        self.state
            .iter()
            .filter(|&&s| s & HIT == 0 && s & BEHIND != 0 && s & FREE == 0)
            .count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::SignedDistanceMap;

    /// A sensor 8 m up scanning a wall at x = 6 m (1.5 m spacing at its range: far coarser than
    /// the 0.25 m voxels) and the ground z = 0.
    fn scan() -> (Vector3<f64>, Vec<Vector3<f64>>) {
        let origin = Vector3::new(0.0, 0.0, 8.0);
        let mut pts = Vec::new();
        for e in 0..60 {
            for a in 0..120 {
                let el = -1.45 + e as f64 * 0.025;
                let az = -1.5 + a as f64 * 0.025;
                let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                // First hit of the wall (x = 6, z < 5) or the ground.
                let t_wall = if dir.x > 1e-9 {
                    6.0 / dir.x
                } else {
                    f64::INFINITY
                };
                let hit_wall = origin.z + t_wall * dir.z;
                let t_ground = -origin.z / dir.z;
                let t = if (0.0..5.0).contains(&hit_wall) {
                    t_wall
                } else {
                    t_ground
                };
                if t.is_finite() && t > 0.0 && t < 60.0 {
                    pts.push(origin + dir * t);
                }
            }
        }
        (origin, pts)
    }

    #[test]
    fn a_sparse_scan_of_a_wall_and_the_ground_is_solid_at_and_behind_them_and_free_in_front() {
        let (origin, pts) = scan();
        let grid = GridSpec::from_bounds(
            Vector3::new(-2.0, -6.0, -1.0),
            Vector3::new(10.0, 6.0, 9.0),
            0.25,
        )
        .unwrap();
        let image = RangeImage::new(origin, &pts).unwrap();
        let mut scans = SurfaceScans::new(grid);
        scans.integrate(&image);
        let mut occ = OccupancyGrid::new(grid);
        scans.apply(&mut occ, true);
        assert!(scans.unknown_voxels() > 0);
        let map = SignedDistanceMap::from_occupancy(&occ, 3.0).unwrap();
        // Free in front of the wall and above the ground on the sensor's side (within two voxels
        // of the truth: a bin keeps its nearest return).
        for p in [[3.0, 0.0, 3.0], [4.5, 1.0, 1.5], [1.0, -2.0, 1.0]] {
            let p = Vector3::from(p);
            let truth = (6.0_f64 - p.x).min(p.z);
            assert!(
                map.distance(&p) > truth - 0.5,
                "{p:?}: {}",
                map.distance(&p)
            );
        }
        // Nowhere through the wall or under the ground, though the returns are 1.5 m apart on it.
        for y in [-2.0, -1.3, -0.4, 0.35, 1.1, 1.9] {
            for z in [0.6, 1.7, 2.9, 4.1] {
                let p = Vector3::new(6.3, y, z);
                assert!(
                    map.distance(&p) < 0.0,
                    "{p:?} in the wall: {}",
                    map.distance(&p)
                );
                let behind = Vector3::new(7.0, y, z);
                assert!(
                    map.distance(&behind) < 0.0,
                    "{behind:?} behind it is unknown"
                );
            }
            let under = Vector3::new(2.0, y, -0.6);
            assert!(map.distance(&under) < 0.0, "{under:?} under the ground");
        }
    }
}

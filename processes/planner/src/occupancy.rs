//! Occupancy grids: which voxels are inside obstacles, rasterised from point clouds, primitives
//! and height maps. The distance map's sign comes from here.

use nalgebra::Vector3;

use crate::geometry::Primitive;
use crate::grid::GridSpec;
use crate::map::heightmap::HeightMap;

/// A boolean voxel grid: `true` where the voxel centre is inside an obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    grid: GridSpec,
    occupied: Vec<bool>,
}

impl OccupancyGrid {
    /// An all-free grid.
    pub fn new(grid: GridSpec) -> Self {
        Self {
            grid,
            occupied: vec![false; grid.len()],
        }
    }

    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// One flag per voxel, x fastest.
    pub fn occupied(&self) -> &[bool] {
        &self.occupied
    }

    /// Number of occupied voxels.
    pub fn count_occupied(&self) -> usize {
        self.occupied.iter().filter(|&&o| o).count()
    }

    /// Marks the voxel nearest to each point (a surface scan fills only its surface voxels).
    /// Returns how many points fell outside the grid and were ignored.
    pub fn insert_points(&mut self, points: &[Vector3<f64>]) -> usize {
        let mut outside = 0;
        for p in points {
            match self.grid.nearest_voxel(p) {
                Some([i, j, k]) => {
                    let idx = self.grid.index(i, j, k);
                    self.occupied[idx] = true;
                }
                None => outside += 1,
            }
        }
        outside
    }

    /// Marks every voxel whose centre is inside the primitive.
    pub fn insert_primitive(&mut self, primitive: &Primitive) {
        let (lo, hi) = primitive.bounds();
        let g = self.grid;
        for k in g.index_range(2, lo.z, hi.z) {
            for j in g.index_range(1, lo.y, hi.y) {
                for i in g.index_range(0, lo.x, hi.x) {
                    if primitive.contains(&g.center(i, j, k)) {
                        self.occupied[g.index(i, j, k)] = true;
                    }
                }
            }
        }
    }

    /// Marks every voxel whose centre is at or below the terrain surface (the ground is solid).
    /// Columns outside the height map are left untouched.
    pub fn insert_height_map(&mut self, terrain: &HeightMap) {
        let g = self.grid;
        for j in 0..g.dims[1] {
            for i in 0..g.dims[0] {
                let c = g.center(i, j, 0);
                let Some(surface) = terrain.height_at(c.x, c.y) else {
                    continue;
                };
                for k in g.index_range(2, f64::NEG_INFINITY, surface) {
                    self.occupied[g.index(i, j, k)] = true;
                }
            }
        }
    }
}

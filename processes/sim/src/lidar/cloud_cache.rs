//! A cache of point-cloud distances for sphere tracing: far from the cloud, a k-d tree query
//! visits most of the tree (thousands of points lie at nearly the same distance), and every
//! beam of a sweep starts from the same place, so the far steps of one sweep and the next ask
//! the same regions again. The cloud's distance is 1-Lipschitz: the distance at a cell's
//! centre less the cell's half-diagonal bounds it from below anywhere in the cell, a safe step.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::Vector3;
use world::cloud::PointCloudObstacle;

/// [m] edge of a cached cell.
const CELL_M: f64 = 0.5;
/// [m] half the diagonal of a cell.
const HALF_DIAGONAL_M: f64 = 0.5 * CELL_M * 1.732_050_807_568_877_2;
/// Cells kept before the cache starts again (about 40 MB).
const MAX_CELLS: usize = 1 << 20;

/// Distances from cell centres to one cloud.
#[derive(Debug, Clone, Default)]
pub struct CloudCache {
    /// The cloud the cells are of (a cache met with another cloud starts again).
    cloud: Option<Arc<PointCloudObstacle>>,
    cells: HashMap<[i64; 3], f64>,
}

impl CloudCache {
    /// [m] a lower bound of `cloud`'s distance at `p` (below zero near the cloud: then ask
    /// the cloud itself).
    pub fn lower_bound(&mut self, cloud: &Arc<PointCloudObstacle>, p: &Vector3<f64>) -> f64 {
        if !self.cloud.as_ref().is_some_and(|c| Arc::ptr_eq(c, cloud))
            || self.cells.len() >= MAX_CELLS
        {
            self.cloud = Some(Arc::clone(cloud));
            self.cells.clear();
        }
        let key = [0, 1, 2].map(|k| (p[k] / CELL_M).floor() as i64);
        let centre = Vector3::from(key.map(|i| (i as f64 + 0.5) * CELL_M));
        let d = *self
            .cells
            .entry(key)
            .or_insert_with(|| cloud.distance(&centre));
        d - HALF_DIAGONAL_M
    }
}

//! Regular voxel grids: the geometry shared by occupancy grids and distance maps.

use nalgebra::Vector3;

use world::MapError;

/// The most voxels a grid may have: three f32 buffers of this size are live while a map is built
/// from occupancy (3 GiB).
pub const MAX_VOXELS: usize = 1 << 28;

/// A regular grid of voxel centres, x fastest in memory (`index = i + nx (j + ny k)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSpec {
    /// Centre of voxel (0, 0, 0), m (ENU).
    pub origin: Vector3<f64>,
    /// Edge length of a voxel, m.
    pub voxel_size: f64,
    /// Number of voxels along x, y, z (at least 2 each, so every point has a cell to interpolate in).
    pub dims: [usize; 3],
}

impl GridSpec {
    /// The smallest grid of `voxel_size` voxels whose centres cover the box `min`..`max`.
    pub fn from_bounds(
        min: Vector3<f64>,
        max: Vector3<f64>,
        voxel_size: f64,
    ) -> Result<Self, MapError> {
        if !(voxel_size.is_finite() && voxel_size > 0.0) {
            return Err(MapError::Grid(format!(
                "voxel size must be a positive number of metres, got {voxel_size}"
            )));
        }
        if !(min.iter().chain(max.iter()).all(|v| v.is_finite())) {
            return Err(MapError::Grid("bounds must be finite".into()));
        }
        // Counted in floating point first: bounds of 1e30 m or a 1e-300 m voxel give counts
        // that no integer holds (they used to wrap to a tiny grid and hang or panic later).
        let mut counts = [0.0; 3];
        for k in 0..3 {
            let extent = max[k] - min[k];
            if extent.is_nan() || extent <= 0.0 {
                return Err(MapError::Grid(format!(
                    "bounds max must exceed min on every axis (axis {k}: {} .. {})",
                    min[k], max[k]
                )));
            }
            counts[k] = ((extent / voxel_size - 1e-9).ceil() + 1.0).max(2.0);
        }
        let total: f64 = counts.iter().product();
        if total.is_nan() || total > MAX_VOXELS as f64 {
            return Err(MapError::Grid(format!(
                "{:.3e} x {:.3e} x {:.3e} voxels of {voxel_size} m exceeds the limit of {MAX_VOXELS} voxels; use larger voxels or smaller bounds",
                counts[0], counts[1], counts[2]
            )));
        }
        Ok(Self {
            origin: min,
            voxel_size,
            dims: counts.map(|c| c as usize),
        })
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Always false: a valid grid has at least 2 x 2 x 2 voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Linear index of voxel `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Centre of voxel `(i, j, k)`, m.
    #[inline]
    pub fn center(&self, i: usize, j: usize, k: usize) -> Vector3<f64> {
        self.origin + Vector3::new(i as f64, j as f64, k as f64) * self.voxel_size
    }

    /// Centre of the last voxel, m: with `origin` it bounds the interpolation box.
    pub fn max_center(&self) -> Vector3<f64> {
        self.center(self.dims[0] - 1, self.dims[1] - 1, self.dims[2] - 1)
    }

    /// The voxel whose centre is nearest to `p`, or `None` outside the grid.
    pub fn nearest_voxel(&self, p: &Vector3<f64>) -> Option<[usize; 3]> {
        let mut out = [0; 3];
        for k in 0..3 {
            let u = ((p[k] - self.origin[k]) / self.voxel_size).round();
            if !(u >= 0.0 && u < self.dims[k] as f64) {
                return None;
            }
            out[k] = u as usize;
        }
        Some(out)
    }

    /// Index range along `axis` of voxel centres within `[lo, hi]`, clamped to the grid.
    pub fn index_range(&self, axis: usize, lo: f64, hi: f64) -> std::ops::Range<usize> {
        let h = self.voxel_size;
        let first = ((lo - self.origin[axis]) / h).ceil().max(0.0);
        let last = ((hi - self.origin[axis]) / h).floor() + 1.0;
        let last = last.clamp(0.0, self.dims[axis] as f64);
        (first.min(last) as usize)..(last as usize)
    }
}

//! The signed distance map the obstacle and occlusion costs read.
//!
//! Values live at voxel centres (negative inside obstacles, truncated to `±truncation`) and are
//! interpolated trilinearly. The gradient returned is the exact derivative of that interpolant
//! (not an interpolated finite difference), so costs built on it have gradients that agree with
//! their own finite differences.
//!
//! Outside the grid the map is extended by clamping: for `p` outside the box of voxel centres
//! and `p_c` its nearest point on that box, `d(p) = d(p_c) + |p - p_c|`. The gradient on the
//! clamped axes then points away from the grid (`(p - p_c) / |p - p_c|`), so a trajectory that
//! wanders off the map is never pulled further out by an obstacle it cannot see, and space beyond
//! the map is treated as free.

use nalgebra::Vector3;

use rayon::prelude::*;

use crate::edt::{squared_distance_transform, zeroed_grid};
use crate::grid::GridSpec;
use crate::occupancy::OccupancyGrid;
use world::geometry::Primitive;
use world::MapError;

/// A voxel grid of truncated signed distance, m.
#[derive(Debug, Clone, PartialEq)]
pub struct SignedDistanceMap {
    grid: GridSpec,
    /// `1 / voxel_size`, kept to spare a division per lookup.
    inv_voxel_size: f64,
    truncation: f64,
    values: Vec<f32>,
    /// The smallest value each block of [`BLOCK`]^3 cells can interpolate to (the minimum over
    /// its voxels and the next layer up on each axis, which the cells' upper corners reach): a
    /// cost that vanishes beyond a margin reads one entry of this small, cache-resident array for
    /// the free space most samples fall in, instead of eight scattered voxels.
    block_min: Vec<f32>,
    /// Blocks along x, y, z.
    block_dims: [usize; 3],
    /// The field lines of sight are judged in, when it differs from this one: a map with
    /// unknown space (behind a surface scan's returns) is solid there for collision but does not
    /// hide the actor (unknown may well be empty).
    sight: Option<Box<SignedDistanceMap>>,
}

fn check_truncation(truncation: f64) -> Result<(), MapError> {
    if truncation.is_finite() && truncation > 0.0 {
        Ok(())
    } else {
        Err(MapError::Grid(format!(
            "truncation must be a positive number of metres, got {truncation}"
        )))
    }
}

/// How far inside the box of voxel centres [`SignedDistanceMap::is_inside`] wants a point, m
/// (far more than the rounding of a point interpolated between two such points).
const INTERIOR_MARGIN_M: f64 = 1e-6;

/// Cells per block edge of [`SignedDistanceMap::block_min`].
const BLOCK: usize = 4;

/// Voxels per edge of the blocks [`SignedDistanceMap::apply_block`] writes (at multiples of it;
/// the blocks at the grid's far edges are partial).
pub const UPDATE_BLOCK: usize = 8;
/// Voxels in one such block.
pub const UPDATE_BLOCK_VOXELS: usize = UPDATE_BLOCK * UPDATE_BLOCK * UPDATE_BLOCK;

impl SignedDistanceMap {
    /// The map of `values` on `grid`, with its block minima.
    fn assemble(grid: GridSpec, truncation: f64, values: Vec<f32>) -> Self {
        let block_dims = grid.dims.map(|d| (d - 1).div_ceil(BLOCK));
        let [bx, by, bz] = block_dims;
        let [nx, ny, nz] = grid.dims;
        // Block `b` along an axis covers the cells b*BLOCK .. b*BLOCK+BLOCK-1, whose corners are
        // the voxels b*BLOCK ..= b*BLOCK+BLOCK (clamped to the grid). The minimum over that box
        // is separable: along x for every row, then along y, then along z.
        let span = |b: usize, n: usize| (b * BLOCK)..=((b + 1) * BLOCK).min(n - 1);
        let min = |a: f32, b: f32| if a < b { a } else { b };
        let mut along_x = vec![f32::INFINITY; bx * ny * nz];
        values
            .par_chunks(nx)
            .zip(along_x.par_chunks_mut(bx))
            .with_min_len(64)
            .for_each(|(row, out)| {
                for (b, o) in out.iter_mut().enumerate() {
                    *o = row[span(b, nx)].iter().copied().fold(f32::INFINITY, min);
                }
            });
        let mut along_y = vec![f32::INFINITY; bx * by * nz];
        along_y
            .par_chunks_mut(bx * by)
            .enumerate()
            .for_each(|(k, plane)| {
                for (b, out) in plane.chunks_exact_mut(bx).enumerate() {
                    for j in span(b, ny) {
                        let row = &along_x[bx * (j + ny * k)..bx * (j + ny * k + 1)];
                        for (o, &v) in out.iter_mut().zip(row) {
                            *o = min(*o, v);
                        }
                    }
                }
            });
        let mut block_min = vec![f32::INFINITY; bx * by * bz];
        let plane = bx * by;
        block_min
            .par_chunks_mut(plane)
            .enumerate()
            .for_each(|(b, out)| {
                for k in span(b, nz) {
                    for (o, &v) in out.iter_mut().zip(&along_y[plane * k..plane * (k + 1)]) {
                        *o = min(*o, v);
                    }
                }
            });
        Self {
            grid,
            inv_voxel_size: 1.0 / grid.voxel_size,
            truncation,
            values,
            block_min,
            block_dims,
            sight: None,
        }
    }

    /// Wraps precomputed values (e.g. read from a cache). `values.len()` must match the grid.
    pub fn from_values(
        grid: GridSpec,
        truncation: f64,
        values: Vec<f32>,
    ) -> Result<Self, MapError> {
        check_truncation(truncation)?;
        if values.len() != grid.len() {
            return Err(MapError::Grid(format!(
                "{} values for a grid of {} voxels",
                values.len(),
                grid.len()
            )));
        }
        Ok(Self::assemble(grid, truncation, values))
    }

    /// Builds the map from occupancy with two exact Euclidean distance transforms: to the nearest
    /// occupied voxel (for free voxels) and to the nearest free voxel (for occupied ones). Half a
    /// voxel is subtracted from both so the zero level lies on the faces between free and
    /// occupied voxels, which bounds the error for a flat surface by half a voxel.
    ///
    /// Only boundary voxels seed each transform (see `boundary_features`), which keeps both
    /// transforms sparse without changing a single value.
    pub fn from_occupancy(occupancy: &OccupancyGrid, truncation: f64) -> Result<Self, MapError> {
        check_truncation(truncation)?;
        let grid = *occupancy.grid();
        let h = grid.voxel_size;
        let cap_vox = truncation / h + 0.5;
        let cap = (cap_vox * cap_vox) as f32;
        let occupied = occupancy.occupied();
        let (mut outside, mut inside) = boundary_features(occupied, grid.dims, cap);
        // The two transforms are independent, and each is parallel within.
        rayon::join(
            || squared_distance_transform(&mut outside, grid.dims, cap),
            || squared_distance_transform(&mut inside, grid.dims, cap),
        );

        let (t, hf) = (truncation as f32, h as f32);
        let slab = grid.dims[0] * grid.dims[1];
        outside
            .par_chunks_mut(slab)
            .zip(inside.par_chunks(slab))
            .zip(occupied.par_chunks(slab))
            .for_each(|((outside, inside), occupied)| {
                for ((out, &ins), &occ) in outside.iter_mut().zip(inside).zip(occupied) {
                    let d = if occ {
                        -(ins.sqrt() - 0.5) * hf
                    } else {
                        (out.sqrt() - 0.5) * hf
                    };
                    *out = d.clamp(-t, t);
                }
            });
        Ok(Self::assemble(grid, truncation, outside))
    }

    /// Builds the map by evaluating the exact signed distance to the union of `primitives` at
    /// every voxel centre (only voxels within `truncation` of a primitive's bounds are visited).
    pub fn from_primitives(
        grid: GridSpec,
        primitives: &[Primitive],
        truncation: f64,
    ) -> Result<Self, MapError> {
        check_truncation(truncation)?;
        let t = truncation as f32;
        let mut values = vec![t; grid.len()];
        let pad = Vector3::repeat(truncation);
        for prim in primitives {
            let (lo, hi) = prim.bounds();
            let (lo, hi) = (lo - pad, hi + pad);
            for k in grid.index_range(2, lo.z, hi.z) {
                for j in grid.index_range(1, lo.y, hi.y) {
                    for i in grid.index_range(0, lo.x, hi.x) {
                        let idx = grid.index(i, j, k);
                        let d = (prim.signed_distance(&grid.center(i, j, k)) as f32).clamp(-t, t);
                        values[idx] = values[idx].min(d);
                    }
                }
            }
        }
        Ok(Self::assemble(grid, truncation, values))
    }

    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// Distances are clamped to `±truncation`, m.
    pub fn truncation(&self) -> f64 {
        self.truncation
    }

    /// This map with `sight` (same grid) as the field lines of sight are judged in.
    pub fn with_sight_field(mut self, sight: SignedDistanceMap) -> Self {
        debug_assert_eq!(self.grid, sight.grid);
        self.sight = Some(Box::new(sight));
        self
    }

    /// The field the occlusion cost and visibility read: the sight field when the map has one
    /// (unknown space transparent), else this map.
    pub fn sight(&self) -> &SignedDistanceMap {
        self.sight.as_deref().unwrap_or(self)
    }

    /// Whether lines of sight use a field of their own.
    pub fn has_sight_field(&self) -> bool {
        self.sight.is_some()
    }

    /// Values at voxel centres, x fastest, m.
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Writes one [`UPDATE_BLOCK`]^3 block of values (x fastest within the block; entries beyond
    /// the grid's edge in a partial block are ignored) into this field, and into the sight field
    /// when `sight` is given, then recomputes only the entries of the block minima the block
    /// reaches: an online map (issue 16) sends the few blocks a sensor frame changed instead of
    /// the whole field.
    ///
    /// A `sight` block for a map without a sight field is refused rather than inventing one (the
    /// rest of such a field would have to be guessed); `None` leaves an existing sight field as it
    /// is.
    pub fn apply_block(
        &mut self,
        block: [u32; 3],
        collision: &[f32; UPDATE_BLOCK_VOXELS],
        sight: Option<&[f32; UPDATE_BLOCK_VOXELS]>,
    ) -> Result<(), MapError> {
        let dims = self.grid.dims;
        let lo = block.map(|b| b as usize * UPDATE_BLOCK);
        if (0..3).any(|a| lo[a] >= dims[a]) {
            return Err(MapError::Grid(format!(
                "block {block:?} lies outside the grid of {dims:?} voxels"
            )));
        }
        if !collision.iter().all(|v| v.is_finite()) {
            return Err(MapError::Grid(format!(
                "block {block:?}: collision values must be finite"
            )));
        }
        match (sight, self.sight.as_deref_mut()) {
            (Some(values), Some(field)) => field.apply_block(block, values, None)?,
            (Some(_), None) => {
                return Err(MapError::Grid(format!(
                    "block {block:?} carries sight values but the map has no sight field"
                )))
            }
            (None, _) => {}
        }
        let hi = [0, 1, 2].map(|a| (lo[a] + UPDATE_BLOCK).min(dims[a]));
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                let src = UPDATE_BLOCK * ((j - lo[1]) + UPDATE_BLOCK * (k - lo[2]));
                let dst = self.grid.index(lo[0], j, k);
                let n = hi[0] - lo[0];
                self.values[dst..dst + n].copy_from_slice(&collision[src..src + n]);
            }
        }
        // Minima block `b` spans the voxels b*BLOCK ..= (b+1)*BLOCK along each axis, so the
        // written voxels lo..hi reach the blocks from ceil((lo - BLOCK) / BLOCK) to (hi - 1) / BLOCK.
        let reach = |a: usize| {
            lo[a].saturating_sub(BLOCK).div_ceil(BLOCK)
                ..((hi[a] - 1) / BLOCK + 1).min(self.block_dims[a])
        };
        let [bx, by, _] = self.block_dims;
        for c in reach(2) {
            for b in reach(1) {
                for a in reach(0) {
                    self.block_min[a + bx * (b + by * c)] = self.voxel_min([a, b, c]);
                }
            }
        }
        Ok(())
    }

    /// The smallest value over the voxels of minima block `b` and the layer above it.
    fn voxel_min(&self, b: [usize; 3]) -> f32 {
        let d = self.grid.dims;
        let span = |a: usize| (b[a] * BLOCK)..=((b[a] + 1) * BLOCK).min(d[a] - 1);
        let mut m = f32::INFINITY;
        for k in span(2) {
            for j in span(1) {
                let row = self.grid.index(0, j, k);
                for &v in
                    &self.values[row + b[0] * BLOCK..=row + ((b[0] + 1) * BLOCK).min(d[0] - 1)]
                {
                    m = if v < m { v } else { m };
                }
            }
        }
        m
    }

    /// Interpolated signed distance at `p`, m.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        self.distance_and_gradient(p).0
    }

    /// Interpolated signed distance at `p` (m) and its exact gradient.
    #[inline]
    pub fn distance_and_gradient(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        self.distance_and_gradient_below(p, f64::INFINITY)
            .unwrap_or((f64::INFINITY, Vector3::zeros()))
    }

    /// As [`Self::distance_and_gradient`], but `None` when the distance is certainly above
    /// `limit` (every corner of the cell is): costs that vanish beyond a margin skip the
    /// interpolation for the free space that most samples fall in.
    #[inline]
    pub fn distance_and_gradient_below(
        &self,
        p: &Vector3<f64>,
        limit: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        let g = &self.grid;
        let lo = g.origin;
        let hi = g.max_center();
        let pc = Vector3::new(
            p.x.clamp(lo.x, hi.x),
            p.y.clamp(lo.y, hi.y),
            p.z.clamp(lo.z, hi.z),
        );
        let (value, mut grad) = self.trilinear(&pc, limit)?;
        let out = p - pc;
        // Inside the box (most lookups) the norm below is 0: skip its square root.
        if out.x == 0.0 && out.y == 0.0 && out.z == 0.0 {
            return Some((value, grad));
        }
        let beyond = out.norm();
        if beyond == 0.0 {
            return Some((value, grad));
        }
        for k in 0..3 {
            if out[k] != 0.0 {
                grad[k] = out[k] / beyond;
            }
        }
        Some((value + beyond, grad))
    }

    /// Whether `p` lies inside the box of voxel centres by more than [`INTERIOR_MARGIN_M`] on
    /// every side: then so does (up to rounding far below that margin) every point between two
    /// such points, and [`Self::distance_and_gradient_below_inside`] holds for all of them.
    #[inline]
    pub fn is_inside(&self, p: &Vector3<f64>) -> bool {
        let lo = self.grid.origin.add_scalar(INTERIOR_MARGIN_M);
        let hi = self.grid.max_center().add_scalar(-INTERIOR_MARGIN_M);
        (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k])
    }

    /// [`Self::distance_and_gradient_below`] for a point inside the box of voxel centres (as
    /// [`Self::is_inside`] finds), where it is the interpolation alone (the clamp changes
    /// nothing): the same values, without the clamp and the outside extension.
    #[inline]
    pub fn distance_and_gradient_below_inside(
        &self,
        p: &Vector3<f64>,
        limit: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        debug_assert!(
            (0..3).all(|k| p[k] >= self.grid.origin[k] && p[k] <= self.grid.max_center()[k])
        );
        self.trilinear(p, limit)
    }

    /// Trilinear interpolation at a point inside the box of voxel centres; `None` if all eight
    /// corners exceed `limit`.
    #[inline(always)]
    fn trilinear(&self, p: &Vector3<f64>, limit: f64) -> Option<(f64, Vector3<f64>)> {
        let cell = self.interior_cell(p);
        if !self.block_reaches(&cell, limit) {
            return None;
        }
        let corners = self.corners(&cell);
        // Distances are never NaN, so the plain comparison (one instruction) replaces
        // `f64::min`'s NaN handling in this, the hottest line of the planner.
        let min = |a: f64, b: f64| if a < b { a } else { b };
        let c = &corners;
        let lowest = min(
            min(min(c[0], c[1]), min(c[2], c[3])),
            min(min(c[4], c[5]), min(c[6], c[7])),
        );
        if lowest > limit {
            return None;
        }
        Some(self.interpolate(&cell, &corners))
    }

    /// The cell of a point inside the box of voxel centres and the point's offsets in it.
    ///
    /// `p` is inside the grid, so `u >= 0` up to rounding, and the truncating cast to `i64`
    /// (one instruction, unlike the saturating cast to `usize`) is the floor; the clamp keeps
    /// every index in the grid whatever `p` is.
    #[inline(always)]
    pub(crate) fn interior_cell(&self, p: &Vector3<f64>) -> InteriorCell {
        let g = &self.grid;
        let u = (p - g.origin) * self.inv_voxel_size;
        let cell = |axis: usize| -> (usize, f64) {
            let i = (u[axis] as i64).clamp(0, g.dims[axis] as i64 - 2) as usize;
            (i, u[axis] - i as f64)
        };
        let ((i, fx), (j, fy), (k, fz)) = (cell(0), cell(1), cell(2));
        InteriorCell {
            index: [i, j, k],
            offset: [fx, fy, fz],
        }
    }

    /// Whether the cell's block of minima reaches down to `limit` (if not, every point of the
    /// cell is farther than `limit`).
    #[inline(always)]
    pub(crate) fn block_reaches(&self, cell: &InteriorCell, limit: f64) -> bool {
        let [i, j, k] = cell.index;
        let [bx, by, _] = self.block_dims;
        self.block_min[i / BLOCK + bx * (j / BLOCK + by * (k / BLOCK))] as f64 <= limit
    }

    /// The cell's eight corner values, `c_xyz` in the order 000, 100, 010, 110, 001, 101, 011,
    /// 111.
    #[inline(always)]
    pub(crate) fn corners(&self, cell: &InteriorCell) -> [f64; 8] {
        let [i, j, k] = cell.index;
        self.corners_at(i + self.grid.dims[0] * (j + self.grid.dims[1] * k))
    }

    /// The eight corner values of the cell whose lowest voxel is `base`.
    #[inline(always)]
    fn corners_at(&self, base: usize) -> [f64; 8] {
        let sy = self.grid.dims[0];
        let sz = self.grid.dims[0] * self.grid.dims[1];
        // Four pairs along x: four bounds checks instead of eight.
        let pair = |at: usize| -> [f64; 2] {
            let r = &self.values[at..at + 2];
            [r[0] as f64, r[1] as f64]
        };
        let ([c000, c100], [c010, c110]) = (pair(base), pair(base + sy));
        let ([c001, c101], [c011, c111]) = (pair(base + sz), pair(base + sy + sz));
        [c000, c100, c010, c110, c001, c101, c011, c111]
    }

    /// The trilinear interpolant of `corners` at the cell's offsets and its exact gradient.
    #[inline(always)]
    pub(crate) fn interpolate(
        &self,
        cell: &InteriorCell,
        corners: &[f64; 8],
    ) -> (f64, Vector3<f64>) {
        let [fx, fy, fz] = cell.offset;
        let [c000, c100, c010, c110, c001, c101, c011, c111] = *corners;
        // Interpolate along x, then y, then z, keeping the partial derivatives.
        let c00 = c000 + fx * (c100 - c000);
        let c10 = c010 + fx * (c110 - c010);
        let c01 = c001 + fx * (c101 - c001);
        let c11 = c011 + fx * (c111 - c011);
        let c0 = c00 + fy * (c10 - c00);
        let c1 = c01 + fy * (c11 - c01);
        let value = c0 + fz * (c1 - c0);

        let dx0 = (c100 - c000) + fy * ((c110 - c010) - (c100 - c000));
        let dx1 = (c101 - c001) + fy * ((c111 - c011) - (c101 - c001));
        let dx = dx0 + fz * (dx1 - dx0);
        let dy = (c10 - c00) + fz * ((c11 - c01) - (c10 - c00));
        let dz = c1 - c0;
        (value, Vector3::new(dx, dy, dz) * self.inv_voxel_size)
    }
}

/// Points looked up together by [`SignedDistanceMap::lookup_batch_below_inside`].
pub(crate) const LOOKUP_BATCH: usize = 32;

/// A batch of up to [`LOOKUP_BATCH`] points inside the box of voxel centres and, after the
/// lookup, the distance and gradient of those within the limit, as structures of arrays: each
/// pass over them is a loop without branches or indexing the compiler can vectorise.
#[derive(Debug, Clone)]
pub(crate) struct LookupBatch {
    /// The points (the first `len` entries), m.
    pub x: [f64; LOOKUP_BATCH],
    pub y: [f64; LOOKUP_BATCH],
    pub z: [f64; LOOKUP_BATCH],
    pub len: usize,
    /// After the lookup: the first `near` entries of the arrays below describe the points
    /// whose cell may come within the limit, in input order.
    pub near: usize,
    /// Which input point each entry is.
    pub which: [usize; LOOKUP_BATCH],
    pub distance: [f64; LOOKUP_BATCH],
    pub gradient: [[f64; LOOKUP_BATCH]; 3],
    /// Scratch: cell indices and offsets per axis, the kept points' offsets, and corner values
    /// per corner (in the batch, so that no lookup zeroes arrays of its own).
    cell: [[usize; LOOKUP_BATCH]; 3],
    offset: [[f64; LOOKUP_BATCH]; 3],
    near_offset: [[f64; LOOKUP_BATCH]; 3],
    corner: [[f64; LOOKUP_BATCH]; 8],
    /// Scratch for the caller: per-point values computed from the lookup's results.
    pub scratch: [[f64; LOOKUP_BATCH]; 4],
}

impl Default for LookupBatch {
    fn default() -> Self {
        Self {
            x: [0.0; LOOKUP_BATCH],
            y: [0.0; LOOKUP_BATCH],
            z: [0.0; LOOKUP_BATCH],
            len: 0,
            near: 0,
            which: [0; LOOKUP_BATCH],
            distance: [0.0; LOOKUP_BATCH],
            gradient: [[0.0; LOOKUP_BATCH]; 3],
            cell: [[0; LOOKUP_BATCH]; 3],
            offset: [[0.0; LOOKUP_BATCH]; 3],
            near_offset: [[0.0; LOOKUP_BATCH]; 3],
            corner: [[0.0; LOOKUP_BATCH]; 8],
            scratch: [[0.0; LOOKUP_BATCH]; 4],
        }
    }
}

impl SignedDistanceMap {
    /// [`Self::distance_and_gradient_below_inside`] for a batch of points: afterwards
    /// `batch.which[..batch.near]` are the points whose block of minima comes within `limit`
    /// and `distance`, `gradient` theirs, the same values bit for bit (a point the per-point
    /// lookup skips by its cell's corners, which this one does not test, is beyond `limit`
    /// here too). Every point must be inside the box of voxel centres ([`Self::is_inside`]).
    #[inline(always)]
    pub(crate) fn lookup_batch_below_inside(&self, batch: &mut LookupBatch, limit: f64) {
        let g = &self.grid;
        let inv_h = self.inv_voxel_size;
        let len = batch.len.min(LOOKUP_BATCH);
        // Cells and offsets, axis by axis, as `interior_cell` computes them.
        for (axis, coords) in [&batch.x, &batch.y, &batch.z].into_iter().enumerate() {
            let (origin, top) = (g.origin[axis], g.dims[axis] as i64 - 2);
            let cells = &mut batch.cell[axis];
            let offsets = &mut batch.offset[axis];
            for m in 0..len {
                let u = (coords[m] - origin) * inv_h;
                let i = (u as i64).clamp(0, top) as usize;
                cells[m] = i;
                offsets[m] = u - i as f64;
            }
        }
        // Keep the points whose block of minima reaches `limit` (write always, advance when kept).
        let [bx, by, _] = self.block_dims;
        let mut near = 0;
        for m in 0..len {
            let [i, j, k] = [0, 1, 2].map(|a| batch.cell[a][m]);
            let reach = self.block_min[i / BLOCK + bx * (j / BLOCK + by * (k / BLOCK))] as f64;
            batch.which[near] = m;
            near += usize::from(reach <= limit);
        }
        batch.near = near;
        // Gather the kept points' corners and offsets, then interpolate them all at once.
        let (sy, sz) = (g.dims[0], g.dims[0] * g.dims[1]);
        let offset = &mut batch.near_offset;
        for n in 0..near {
            let m = batch.which[n];
            let [i, j, k] = [0, 1, 2].map(|a| batch.cell[a][m]);
            let corners = self.corners_at(i + sy * j + sz * k);
            for (c, &v) in batch.corner.iter_mut().zip(&corners) {
                c[n] = v;
            }
            for (dst, src) in offset.iter_mut().zip(&batch.offset) {
                dst[n] = src[m];
            }
        }
        let [c000, c100, c010, c110, c001, c101, c011, c111] = &batch.corner;
        let [fxs, fys, fzs] = &batch.near_offset;
        let [gx, gy, gz] = &mut batch.gradient;
        for n in 0..near {
            let (fx, fy, fz) = (fxs[n], fys[n], fzs[n]);
            let (c000, c100, c010, c110) = (c000[n], c100[n], c010[n], c110[n]);
            let (c001, c101, c011, c111) = (c001[n], c101[n], c011[n], c111[n]);
            let c00 = c000 + fx * (c100 - c000);
            let c10 = c010 + fx * (c110 - c010);
            let c01 = c001 + fx * (c101 - c001);
            let c11 = c011 + fx * (c111 - c011);
            let c0 = c00 + fy * (c10 - c00);
            let c1 = c01 + fy * (c11 - c01);
            batch.distance[n] = c0 + fz * (c1 - c0);
            let dx0 = (c100 - c000) + fy * ((c110 - c010) - (c100 - c000));
            let dx1 = (c101 - c001) + fy * ((c111 - c011) - (c101 - c001));
            gx[n] = (dx0 + fz * (dx1 - dx0)) * inv_h;
            gy[n] = ((c10 - c00) + fz * ((c11 - c01) - (c10 - c00))) * inv_h;
            gz[n] = (c1 - c0) * inv_h;
        }
    }
}

/// A point's cell in a [`SignedDistanceMap`]: its lowest voxel and the point's offsets from it,
/// in voxels (each in `[0, 1]` for a point inside the box of voxel centres).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct InteriorCell {
    index: [usize; 3],
    offset: [f64; 3],
}

/// Seeds of the two transforms: squared distance 0 at occupied voxels with a free 6-neighbour
/// (for the distance outside) and at free voxels with an occupied 6-neighbour (inside), `cap`
/// elsewhere.
///
/// This is exact: if the nearest occupied voxel `o` to a free voxel `f` had only occupied
/// neighbours, its neighbour one step toward `f` along the axis of largest offset would be
/// occupied, inside the grid and closer to `f`. The same holds with the roles swapped.
fn boundary_features(occupied: &[bool], dims: [usize; 3], cap: f32) -> (Vec<f32>, Vec<f32>) {
    fn row_of(plane: &[bool], j: usize, nx: usize) -> &[bool] {
        &plane[j * nx..(j + 1) * nx]
    }
    let [nx, ny, nz] = dims;
    let sz = nx * ny;
    // Zeroed pages come from the OS untouched: the plane tasks below write every value, so the
    // pages are first touched (and their faults taken) on both cores instead of by one fill.
    let mut outside = zeroed_grid(occupied.len());
    let mut inside = zeroed_grid(occupied.len());
    if occupied.is_empty() {
        return (outside, inside);
    }
    outside
        .par_chunks_mut(sz)
        .zip(inside.par_chunks_mut(sz))
        .enumerate()
        .for_each(|(k, (outside, inside))| {
            let plane = |k: usize| &occupied[k * sz..(k + 1) * sz];
            let here = plane(k);
            // A neighbour beyond the grid is taken as equal to the voxel (no boundary there).
            let below = if k > 0 { plane(k - 1) } else { here };
            let above = if k + 1 < nz { plane(k + 1) } else { here };
            for j in 0..ny {
                let row = row_of(here, j, nx);
                let south = if j > 0 { row_of(here, j - 1, nx) } else { row };
                let north = if j + 1 < ny {
                    row_of(here, j + 1, nx)
                } else {
                    row
                };
                let (down, up) = (row_of(below, j, nx), row_of(above, j, nx));
                let out = &mut outside[j * nx..(j + 1) * nx];
                let ins = &mut inside[j * nx..(j + 1) * nx];
                for i in 0..nx {
                    let me = row[i];
                    let west = row[i.saturating_sub(1)];
                    let east = row[(i + 1).min(nx - 1)];
                    // Bitwise, not short-circuit: no branch per neighbour.
                    let differs = (west != me)
                        | (east != me)
                        | (south[i] != me)
                        | (north[i] != me)
                        | (down[i] != me)
                        | (up[i] != me);
                    out[i] = if differs & me { 0.0 } else { cap };
                    ins[i] = if differs & !me { 0.0 } else { cap };
                }
            }
        });
    (outside, inside)
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::geometry::{AxisAlignedBox, Sphere};

    #[test]
    fn a_lookup_skipped_by_the_block_minima_is_truly_beyond_its_limit() {
        let (grid, prims) = world();
        let map = SignedDistanceMap::from_primitives(grid, &prims, 3.0).unwrap();
        let (mut skipped, mut total) = (0, 0);
        for n in 0..20_000 {
            let f = |k: f64| ((n as f64 * k).fract() - 0.5) * 14.0;
            let p = Vector3::new(f(0.754_877_7), f(0.569_840_3), 0.6 * f(0.429_961_6) + 2.0);
            for limit in [0.3, 1.0, 2.0] {
                total += 1;
                if map.distance_and_gradient_below(&p, limit).is_none() {
                    skipped += 1;
                    assert!(map.distance(&p) > limit, "{p:?} skipped below {limit}");
                }
            }
        }
        assert!(skipped > total / 10, "{skipped} of {total} skipped");
    }

    fn world() -> (GridSpec, Vec<Primitive>) {
        let grid = GridSpec::from_bounds(
            Vector3::new(-6.0, -6.0, -2.0),
            Vector3::new(6.0, 6.0, 6.0),
            0.2,
        )
        .unwrap();
        let prims = vec![
            Primitive::Sphere(Sphere {
                center: Vector3::new(-2.03, 0.51, 2.07),
                radius: 1.73,
            }),
            Primitive::Box(AxisAlignedBox {
                center: Vector3::new(2.51, -1.02, 1.49),
                half_extents: Vector3::new(1.13, 2.07, 1.55),
            }),
        ];
        (grid, prims)
    }

    fn probe_points() -> Vec<Vector3<f64>> {
        let mut state = 77_u64;
        let mut next = move |lo: f64, hi: f64| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
        };
        (0..3000)
            .map(|_| Vector3::new(next(-5.5, 5.5), next(-5.5, 5.5), next(-1.5, 5.5)))
            .collect()
    }

    #[test]
    fn the_inside_lookup_is_the_lookup_bit_for_bit_on_segments_between_inside_points() {
        let (grid, prims) = world();
        let map = SignedDistanceMap::from_primitives(grid, &prims, 3.0).unwrap();
        let probes = probe_points();
        let bits =
            |r: Option<(f64, Vector3<f64>)>| r.map(|(d, g)| [d, g.x, g.y, g.z].map(f64::to_bits));
        let mut checked = 0;
        for pair in probes.chunks_exact(2) {
            let (q, a) = (pair[0], pair[1]);
            if !(map.is_inside(&q) && map.is_inside(&a)) {
                continue;
            }
            for k in 0..10 {
                let p = q + (a - q) * ((k as f64 + 0.5) / 10.0);
                for limit in [0.5, 1.5, f64::INFINITY] {
                    assert_eq!(
                        bits(map.distance_and_gradient_below_inside(&p, limit)),
                        bits(map.distance_and_gradient_below(&p, limit))
                    );
                }
                checked += 1;
            }
        }
        assert!(checked > 10_000, "{checked}");
        // A point beyond the grid is not inside.
        assert!(!map.is_inside(&Vector3::new(0.0, 0.0, 7.0)));
    }

    #[test]
    fn edt_map_agrees_with_analytic_distance_to_spheres_and_boxes_at_voxel_centres() {
        let (grid, prims) = world();
        let mut occ = OccupancyGrid::new(grid);
        prims.iter().for_each(|p| occ.insert_primitive(p));
        let map = SignedDistanceMap::from_occupancy(&occ, 3.0).unwrap();
        let h = grid.voxel_size;
        let mut worst = 0.0_f64;
        for k in 0..grid.dims[2] {
            for j in 0..grid.dims[1] {
                for i in 0..grid.dims[0] {
                    let c = grid.center(i, j, k);
                    let exact = world::geometry::signed_distance(&prims, &c);
                    if exact.abs() < 2.5 {
                        let got = map.values()[grid.index(i, j, k)] as f64;
                        worst = worst.max((got - exact).abs());
                    }
                }
            }
        }
        assert!(
            worst <= 0.5 * h + 1e-6,
            "worst error {worst} m, voxel {h} m"
        );
    }

    #[test]
    fn interpolated_analytic_map_is_within_half_a_voxel_and_edt_map_within_three_quarters() {
        let (grid, prims) = world();
        let analytic = SignedDistanceMap::from_primitives(grid, &prims, 3.0).unwrap();
        let mut occ = OccupancyGrid::new(grid);
        prims.iter().for_each(|p| occ.insert_primitive(p));
        let edt = SignedDistanceMap::from_occupancy(&occ, 3.0).unwrap();
        let h = grid.voxel_size;
        let (mut worst_analytic, mut worst_edt) = (0.0_f64, 0.0_f64);
        for p in probe_points() {
            let exact = world::geometry::signed_distance(&prims, &p);
            if exact.abs() < 2.5 {
                worst_analytic = worst_analytic.max((analytic.distance(&p) - exact).abs());
                worst_edt = worst_edt.max((edt.distance(&p) - exact).abs());
            }
        }
        assert!(
            worst_analytic <= 0.5 * h,
            "analytic: worst {worst_analytic} m"
        );
        // The EDT's half-voxel error at the centres and the interpolation error add up.
        assert!(worst_edt <= 0.75 * h, "edt: worst {worst_edt} m");
    }

    #[test]
    fn gradient_is_the_derivative_of_the_interpolated_distance_inside_and_outside_the_grid() {
        let (grid, prims) = world();
        let map = SignedDistanceMap::from_primitives(grid, &prims, 3.0).unwrap();
        let mut pts = probe_points();
        pts.truncate(300);
        pts.push(Vector3::new(8.3, 0.37, 2.11));
        pts.push(Vector3::new(-7.1, -9.2, 7.3));
        for p in pts {
            let (_, g) = map.distance_and_gradient(&p);
            for k in 0..3 {
                let mut e = Vector3::zeros();
                e[k] = 1e-6;
                let fd = (map.distance(&(p + e)) - map.distance(&(p - e))) / 2e-6;
                assert!(
                    (fd - g[k]).abs() < 1e-5,
                    "axis {k} at {p:?}: {fd} vs {}",
                    g[k]
                );
            }
        }
    }

    #[test]
    fn applying_every_block_of_a_field_onto_a_blank_map_reproduces_it_with_its_block_minima() {
        // Dims that are not multiples of the block edge, so the far blocks are partial.
        let grid = GridSpec::from_bounds(
            Vector3::new(-6.0, -6.0, -2.0),
            Vector3::new(5.3, 6.7, 6.1),
            0.3,
        )
        .unwrap();
        let (_, prims) = world();
        let target = SignedDistanceMap::from_primitives(grid, &prims, 3.0).unwrap();
        let sight_target = SignedDistanceMap::from_primitives(grid, &prims[..1], 3.0).unwrap();
        let blank = || SignedDistanceMap::from_values(grid, 3.0, vec![3.0; grid.len()]).unwrap();
        let mut map = blank().with_sight_field(blank());
        let [nx, ny, nz] = grid.dims.map(|d| d.div_ceil(UPDATE_BLOCK));
        let block_of = |field: &SignedDistanceMap, b: [usize; 3]| {
            let mut out = [3.0_f32; UPDATE_BLOCK_VOXELS];
            for (n, v) in out.iter_mut().enumerate() {
                let (i, j, k) = (n % UPDATE_BLOCK, (n / UPDATE_BLOCK) % UPDATE_BLOCK, n / 64);
                let p = [
                    b[0] * UPDATE_BLOCK + i,
                    b[1] * UPDATE_BLOCK + j,
                    b[2] * UPDATE_BLOCK + k,
                ];
                if (0..3).all(|a| p[a] < grid.dims[a]) {
                    *v = field.values()[grid.index(p[0], p[1], p[2])];
                }
            }
            out
        };
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let c = block_of(&target, [i, j, k]);
                    let s = block_of(&sight_target, [i, j, k]);
                    map.apply_block([i as u32, j as u32, k as u32], &c, Some(&s))
                        .unwrap();
                }
            }
        }
        let expected = SignedDistanceMap::from_values(grid, 3.0, target.values().to_vec())
            .unwrap()
            .with_sight_field(
                SignedDistanceMap::from_values(grid, 3.0, sight_target.values().to_vec()).unwrap(),
            );
        assert!(map == expected, "the assembled map differs from the field");
        let outside = [nx as u32, 0, 0];
        assert!(map
            .apply_block(outside, &[0.0; UPDATE_BLOCK_VOXELS], None)
            .is_err());
        let mut plain = blank();
        let err = plain
            .apply_block(
                [0, 0, 0],
                &[0.0; UPDATE_BLOCK_VOXELS],
                Some(&[0.0; UPDATE_BLOCK_VOXELS]),
            )
            .unwrap_err();
        assert!(err.to_string().contains("no sight field"), "{err}");
    }

    #[test]
    fn outside_the_grid_distance_grows_with_distance_from_the_boundary() {
        let (grid, prims) = world();
        let map = SignedDistanceMap::from_primitives(grid, &prims, 3.0).unwrap();
        let edge = Vector3::new(6.0, 0.3, 2.0);
        let beyond = Vector3::new(9.0, 0.3, 2.0);
        assert!((map.distance(&beyond) - map.distance(&edge) - 3.0).abs() < 1e-9);
        assert!((map.distance_and_gradient(&beyond).1.x - 1.0).abs() < 1e-12);
    }
}

//! The signed distance fields, kept equal to what `SignedDistanceMap::from_occupancy` computes
//! from the current obstacles, by recomputing only windows around the blocks whose obstacles
//! changed.
//!
//! A voxel's value depends only on whether it is an obstacle and on the boundary voxels within
//! the truncation (`T / h + 1/2` voxels); a changed voxel changes the boundary within one voxel
//! of itself. So after a change only the voxels within `reach` (that reach plus one) of the
//! changed blocks can change, and their values need only the voxels within another `reach` of
//! them. Each cluster of changed blocks is transformed in that window with the planner's exact
//! distance transform, and the written values are bit for bit those of a transform of the whole
//! grid: the update is exact, and its cost follows what changed, not the map's size.

use planner::edt::{squared_distance_transform, EdtScratch};
use planner::GridSpec;

/// Voxels per edge of a change-tracking block (blocks start at multiples of it; the blocks at
/// the grid's far edges are partial). The planner's [`planner::sdf::UPDATE_BLOCK`].
pub const BLOCK_EDGE: usize = planner::sdf::UPDATE_BLOCK;
/// Voxels in one block.
pub const BLOCK_VOXELS: usize = planner::sdf::UPDATE_BLOCK_VOXELS;

/// A set of blocks (by linear block index), in the order they were first added.
#[derive(Debug, Clone, Default)]
pub(crate) struct BlockSet {
    member: Vec<bool>,
    pub list: Vec<usize>,
}

impl BlockSet {
    pub fn new(blocks: usize) -> Self {
        Self {
            member: vec![false; blocks],
            list: Vec::new(),
        }
    }

    #[inline]
    pub fn insert(&mut self, block: usize) {
        if !self.member[block] {
            self.member[block] = true;
            self.list.push(block);
        }
    }

    pub fn contains(&self, block: usize) -> bool {
        self.member[block]
    }

    /// The blocks added since the last call, in order; the set is left empty.
    pub fn take(&mut self) -> Vec<usize> {
        for &b in &self.list {
            self.member[b] = false;
        }
        std::mem::take(&mut self.list)
    }
}

/// How the grid splits into blocks of [`BLOCK_EDGE`]^3 voxels.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Blocks {
    pub dims: [usize; 3],
}

impl Blocks {
    pub fn of(grid: &GridSpec) -> Self {
        Self {
            dims: grid.dims.map(|d| d.div_ceil(BLOCK_EDGE)),
        }
    }

    pub fn len(&self) -> usize {
        self.dims.iter().product()
    }

    #[inline]
    pub fn of_voxel(&self, v: [usize; 3]) -> usize {
        let b = v.map(|c| c / BLOCK_EDGE);
        b[0] + self.dims[0] * (b[1] + self.dims[1] * b[2])
    }

    pub fn coords(&self, block: usize) -> [usize; 3] {
        let [bx, by, _] = self.dims;
        [block % bx, (block / bx) % by, block / (bx * by)]
    }
}

/// One distance field: which voxels are its obstacles, its values, and the blocks whose
/// obstacles changed since it was last brought up to date.
#[derive(Debug, Clone)]
pub(crate) struct DistanceField {
    pub obstacle: Vec<bool>,
    pub values: Vec<f32>,
    dirty: BlockSet,
    scratch: Window,
}

/// Working memory of one window's transforms, reused across updates.
#[derive(Debug, Clone, Default)]
struct Window {
    obstacle: Vec<bool>,
    outside: Vec<f32>,
    inside: Vec<f32>,
}

/// The transform's constants, as `SignedDistanceMap::from_occupancy` derives them (so the
/// values agree bit for bit).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Truncation {
    /// Squared distance cap, voxels².
    cap: f32,
    /// The cap's reach plus the voxel a change moves the boundary by, voxels.
    reach: usize,
    voxel_m: f32,
    truncation_m: f32,
}

impl Truncation {
    pub fn new(grid: &GridSpec, truncation_m: f64) -> Self {
        let cap_vox = truncation_m / grid.voxel_size + 0.5;
        Self {
            cap: (cap_vox * cap_vox) as f32,
            reach: cap_vox.ceil() as usize + 1,
            voxel_m: grid.voxel_size as f32,
            truncation_m: truncation_m as f32,
        }
    }

    /// The value of a voxel at squared distance `outside` from the nearest obstacle boundary
    /// (when free) or `inside` from the nearest free boundary (when an obstacle).
    #[inline]
    fn value(&self, obstacle: bool, outside: f32, inside: f32) -> f32 {
        let (t, h) = (self.truncation_m, self.voxel_m);
        let d = if obstacle {
            -(inside.sqrt() - 0.5) * h
        } else {
            (outside.sqrt() - 0.5) * h
        };
        d.clamp(-t, t)
    }
}

impl DistanceField {
    /// A field that is all obstacle (`solid`) or all free, with the values the transform gives.
    pub fn uniform(grid: &GridSpec, blocks: &Blocks, solid: bool, t: &Truncation) -> Self {
        let v = t.value(solid, t.cap, t.cap);
        Self {
            obstacle: vec![solid; grid.len()],
            values: vec![v; grid.len()],
            dirty: BlockSet::new(blocks.len()),
            scratch: Window::default(),
        }
    }

    /// Sets voxel `index` (at `voxel`) to be an obstacle or not.
    #[inline]
    pub fn set(&mut self, blocks: &Blocks, index: usize, voxel: [usize; 3], obstacle: bool) {
        if self.obstacle[index] != obstacle {
            self.obstacle[index] = obstacle;
            self.dirty.insert(blocks.of_voxel(voxel));
        }
    }

    /// Recomputes the values around the blocks whose obstacles changed; adds every block whose
    /// values changed to `changed`.
    pub fn update(
        &mut self,
        grid: &GridSpec,
        blocks: &Blocks,
        t: &Truncation,
        changed: &mut BlockSet,
    ) {
        let dirty = self.dirty.take();
        if dirty.is_empty() {
            return;
        }
        // Blocks whose windows would overlap by more than half go into one window.
        let link = (2 * t.reach).div_ceil(BLOCK_EDGE);
        for cluster in clusters(blocks, &dirty, link) {
            let (lo, hi) = cluster;
            let dirty_lo = lo.map(|b| b * BLOCK_EDGE);
            let dirty_hi = [0, 1, 2].map(|a| ((hi[a] + 1) * BLOCK_EDGE).min(grid.dims[a]));
            let write_lo = dirty_lo.map(|v| v.saturating_sub(t.reach));
            let write_hi = [0, 1, 2].map(|a| (dirty_hi[a] + t.reach).min(grid.dims[a]));
            let win_lo = write_lo.map(|v| v.saturating_sub(t.reach));
            let win_hi = [0, 1, 2].map(|a| (write_hi[a] + t.reach).min(grid.dims[a]));
            self.transform_window(
                grid,
                blocks,
                t,
                (win_lo, win_hi),
                (write_lo, write_hi),
                changed,
            );
        }
    }

    /// Transforms the window `win` and writes the values of the voxels in `write` (both as
    /// lower and exclusive upper voxel corners).
    fn transform_window(
        &mut self,
        grid: &GridSpec,
        blocks: &Blocks,
        t: &Truncation,
        win: ([usize; 3], [usize; 3]),
        write: ([usize; 3], [usize; 3]),
        changed: &mut BlockSet,
    ) {
        let (lo, hi) = win;
        let wd = [0, 1, 2].map(|a| hi[a] - lo[a]);
        let w = &mut self.scratch;
        w.obstacle.clear();
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                let row = grid.index(lo[0], j, k);
                w.obstacle
                    .extend_from_slice(&self.obstacle[row..row + wd[0]]);
            }
        }
        seed_boundaries(&w.obstacle, wd, t.cap, &mut w.outside, &mut w.inside);
        debug_assert_eq!(w.outside.len(), wd.iter().product::<usize>());
        let (outside, inside) = (&mut w.outside, &mut w.inside);
        rayon::join(
            || squared_distance_transform(outside, wd, t.cap, &mut EdtScratch::default()),
            || squared_distance_transform(inside, wd, t.cap, &mut EdtScratch::default()),
        );
        let (wlo, whi) = write;
        for k in wlo[2]..whi[2] {
            for j in wlo[1]..whi[1] {
                let local = (wlo[0] - lo[0]) + wd[0] * ((j - lo[1]) + wd[1] * (k - lo[2]));
                let global = grid.index(wlo[0], j, k);
                let mut last_block = usize::MAX;
                for di in 0..whi[0] - wlo[0] {
                    let (l, g) = (local + di, global + di);
                    let v = t.value(w.obstacle[l], w.outside[l], w.inside[l]);
                    if v.to_bits() != self.values[g].to_bits() {
                        self.values[g] = v;
                        let b = blocks.of_voxel([wlo[0] + di, j, k]);
                        if b != last_block {
                            changed.insert(b);
                            last_block = b;
                        }
                    }
                }
            }
        }
    }
}

/// The transforms' inputs over a window of obstacle flags: squared distance 0 at obstacle
/// voxels with a free 6-neighbour (`outside`: what free voxels measure to) and at free voxels
/// with an obstacle 6-neighbour (`inside`), `cap` elsewhere. Only boundary voxels can be the
/// nearest of the other kind, so this is exact (see the planner's `sdf` module).
fn seed_boundaries(
    obstacle: &[bool],
    dims: [usize; 3],
    cap: f32,
    outside: &mut Vec<f32>,
    inside: &mut Vec<f32>,
) {
    let [nx, ny, nz] = dims;
    let (sy, sz) = (nx, nx * ny);
    outside.clear();
    outside.resize(obstacle.len(), cap);
    inside.clear();
    inside.resize(obstacle.len(), cap);
    for (idx, &me) in obstacle.iter().enumerate() {
        let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / sz);
        let neighbours = [
            (i > 0, idx.wrapping_sub(1)),
            (i + 1 < nx, idx + 1),
            (j > 0, idx.wrapping_sub(sy)),
            (j + 1 < ny, idx + sy),
            (k > 0, idx.wrapping_sub(sz)),
            (k + 1 < nz, idx + sz),
        ];
        if neighbours
            .iter()
            .any(|&(inside_grid, n)| inside_grid && obstacle[n] != me)
        {
            if me {
                outside[idx] = 0.0;
            } else {
                inside[idx] = 0.0;
            }
        }
    }
}

/// Groups `dirty` blocks into clusters of blocks within `link` blocks of one another (along
/// every axis); each cluster as its lower and upper block corner (inclusive).
fn clusters(blocks: &Blocks, dirty: &[usize], link: usize) -> Vec<([usize; 3], [usize; 3])> {
    let mut pending = BlockSet::new(blocks.len());
    for &b in dirty {
        pending.insert(b);
    }
    let mut seen = BlockSet::new(blocks.len());
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let d = blocks.dims;
    for &start in dirty {
        if seen.contains(start) {
            continue;
        }
        seen.insert(start);
        stack.push(start);
        let (mut lo, mut hi) = (blocks.coords(start), blocks.coords(start));
        while let Some(b) = stack.pop() {
            let c = blocks.coords(b);
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
            let span = |a: usize| c[a].saturating_sub(link)..(c[a] + link + 1).min(d[a]);
            for z in span(2) {
                for y in span(1) {
                    for x in span(0) {
                        let n = x + d[0] * (y + d[1] * z);
                        if pending.contains(n) && !seen.contains(n) {
                            seen.insert(n);
                            stack.push(n);
                        }
                    }
                }
            }
        }
        out.push((lo, hi));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use planner::{OccupancyGrid, SignedDistanceMap};

    #[test]
    fn scattered_changes_in_rounds_give_the_field_of_the_whole_grid_bit_for_bit() {
        // Dims off the block edge, voxels small against the truncation: windows overlap and
        // reach the grid's faces.
        let grid =
            GridSpec::from_bounds(Vector3::zeros(), Vector3::new(14.1, 9.3, 6.2), 0.3).unwrap();
        let (blocks, t) = (Blocks::of(&grid), Truncation::new(&grid, 2.0));
        let mut field = DistanceField::uniform(&grid, &blocks, true, &t);
        let mut changed = BlockSet::new(blocks.len());
        let mut state = 99_u64;
        let mut next = |n: usize| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as usize % n
        };
        for round in 0..6 {
            // A few boxes of voxels flipped, some at the grid's faces and corners.
            for _ in 0..4 {
                let lo = grid.dims.map(&mut next);
                let size = [next(9) + 1, next(9) + 1, next(5) + 1];
                let obstacle = round % 2 == 1 && next(2) == 0;
                for k in lo[2]..(lo[2] + size[2]).min(grid.dims[2]) {
                    for j in lo[1]..(lo[1] + size[1]).min(grid.dims[1]) {
                        for i in lo[0]..(lo[0] + size[0]).min(grid.dims[0]) {
                            field.set(&blocks, grid.index(i, j, k), [i, j, k], obstacle);
                        }
                    }
                }
            }
            field.update(&grid, &blocks, &t, &mut changed);
            let mut occupancy = OccupancyGrid::new(grid);
            occupancy.occupied_mut().copy_from_slice(&field.obstacle);
            let whole = SignedDistanceMap::from_occupancy(&occupancy, 2.0).unwrap();
            let differing = whole
                .values()
                .iter()
                .zip(&field.values)
                .filter(|(a, b)| a.to_bits() != b.to_bits())
                .count();
            assert_eq!(differing, 0, "round {round}: {differing} voxels differ");
        }
        assert!(!changed.list.is_empty());
    }
}

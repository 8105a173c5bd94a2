//! The signed distance fields, kept within a fraction of a voxel of what
//! `SignedDistanceMap::from_occupancy` computes from the current obstacles, by waves from the
//! voxels whose obstacle flag changed (the incremental Euclidean distance transform of the
//! FIESTA and voxblox papers: each voxel keeps its nearest voxel of the other kind, and a change
//! raises the voxels that lose theirs and lowers those a new one is nearer to). The cost follows
//! the voxels whose distance changes, not the map's size nor how far apart the changes are.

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

    #[cfg(test)]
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

/// No voxel: a voxel with no site within the cap, the end of a list.
const NONE: u32 = u32::MAX;
/// [`DistanceField::state`]: the obstacle flag (the top bit) and the squared distance to the
/// site (the other bits, [`FAR`] without a site), one load for the waves.
const OBSTACLE: u32 = 1 << 31;
const FAR: u32 = OBSTACLE - 1;
/// [`DistanceField::mark`] bits.
const QUEUED: u8 = 1;
const TOUCHED: u8 = 2;

/// One distance field: which voxels are its obstacles, its values, and for every voxel its
/// nearest voxel of the other kind within the cap (its *site*), kept up to date by waves from
/// the voxels that changed kind since the last update.
///
/// A free voxel's value is its distance to the nearest obstacle voxel and an obstacle's to the
/// nearest free voxel, less half a voxel (as `SignedDistanceMap::from_occupancy` measures:
/// the nearest voxel of the other kind is always a boundary voxel). A voxel that changes kind
/// is a new site for its old kind's voxels (a lowering wave spreads it) and no longer a site
/// for its new kind's: those voxels, found by the site's list, lose their site and take the
/// best their neighbours offer (a raising wave). Sites spread from neighbour to neighbour (26),
/// so a voxel may be left with a site a little farther than its nearest voxel of the other kind
/// (the tests hold the values within a voxel of the exact transform); its sign is always exact.
#[derive(Debug, Clone)]
pub(crate) struct DistanceField {
    pub values: Vec<f32>,
    /// Each voxel's obstacle flag and squared distance to its site, voxels² ([`OBSTACLE`],
    /// [`FAR`]).
    state: Vec<u32>,
    /// Each voxel's site, [`NONE`] when none is within the cap.
    site: Vec<u32>,
    /// The voxels whose site is this voxel, as a doubly linked list through `next` and `prev`.
    head: Vec<u32>,
    next: Vec<u32>,
    prev: Vec<u32>,
    /// Voxels that changed kind since the last update (a voxel may be listed more than once).
    flipped: Vec<u32>,
    /// [`QUEUED`] and [`TOUCHED`] bits.
    mark: Vec<u8>,
    queue: std::collections::VecDeque<u32>,
    /// Voxels whose squared distance or kind changed in this update.
    touched: Vec<u32>,
    /// Voxels left without a site in this update: those that changed kind and those whose site
    /// did.
    orphans: Vec<u32>,
}

/// The transform's constants, as `SignedDistanceMap::from_occupancy` derives them (so the
/// values agree bit for bit where the distances do).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Truncation {
    /// Squared distance cap, voxels².
    cap: f32,
    /// The largest squared distance below the cap, voxels²: a site farther than this gives
    /// the same value as none.
    max_d2: u32,
    voxel_m: f32,
    truncation_m: f32,
}

impl Truncation {
    pub fn new(grid: &GridSpec, truncation_m: f64) -> Self {
        let cap_vox = truncation_m / grid.voxel_size + 0.5;
        let cap = (cap_vox * cap_vox) as f32;
        // (A cap beyond 46 000 voxels is cut there.)
        let mut max_d2 = cap.floor().min((FAR - 1) as f32) as u32;
        if max_d2 as f32 >= cap {
            max_d2 -= 1;
        }
        Self {
            cap,
            max_d2,
            voxel_m: grid.voxel_size as f32,
            truncation_m: truncation_m as f32,
        }
    }

    /// The value of a voxel at squared distance `d2` from the nearest voxel of the other kind.
    #[inline]
    fn value(&self, obstacle: bool, d2: f32) -> f32 {
        let (t, h) = (self.truncation_m, self.voxel_m);
        let d = d2.min(self.cap).sqrt() - 0.5;
        let d = if obstacle { -d * h } else { d * h };
        d.clamp(-t, t)
    }
}

/// The 26 neighbour offsets.
const NEIGHBOURS: [[i32; 3]; 26] = {
    let mut out = [[0; 3]; 26];
    let mut n = 0;
    let mut c = 0;
    while c < 27 {
        let o = [c % 3 - 1, (c / 3) % 3 - 1, c / 9 - 1];
        if !(o[0] == 0 && o[1] == 0 && o[2] == 0) {
            out[n] = o;
            n += 1;
        }
        c += 1;
    }
    out
};

/// Index arithmetic on the grid's voxels.
#[derive(Clone, Copy)]
struct Lattice {
    dims: [usize; 3],
    /// The linear offsets of [`NEIGHBOURS`].
    offsets: [isize; 26],
}

impl Lattice {
    fn of(grid: &GridSpec) -> Self {
        let [nx, ny, _] = grid.dims;
        let offsets = NEIGHBOURS
            .map(|o| o[0] as isize + nx as isize * (o[1] as isize + ny as isize * o[2] as isize));
        Self {
            dims: grid.dims,
            offsets,
        }
    }

    #[inline]
    fn coords(&self, index: u32) -> [i32; 3] {
        let i = index as usize;
        let [nx, ny, _] = self.dims;
        [
            (i % nx) as i32,
            ((i / nx) % ny) as i32,
            (i / (nx * ny)) as i32,
        ]
    }

    /// Calls `f(neighbour index, neighbour coords)` for each of `c`'s neighbours in the grid.
    #[inline]
    fn for_neighbours(&self, index: u32, c: [i32; 3], mut f: impl FnMut(u32, [i32; 3])) {
        let interior = (0..3).all(|a| c[a] > 0 && (c[a] as usize) + 1 < self.dims[a]);
        for (o, &off) in NEIGHBOURS.iter().zip(&self.offsets) {
            let n = [c[0] + o[0], c[1] + o[1], c[2] + o[2]];
            if !interior && (0..3).any(|a| n[a] < 0 || n[a] as usize >= self.dims[a]) {
                continue;
            }
            f((index as isize + off) as u32, n);
        }
    }
}

#[inline]
fn squared(a: [i32; 3], b: [i32; 3]) -> u32 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as u32
}

impl DistanceField {
    /// A field that is all obstacle (`solid`) or all free, with the values the transform gives.
    pub fn uniform(grid: &GridSpec, solid: bool, t: &Truncation) -> Self {
        let n = grid.len();
        Self {
            values: vec![t.value(solid, t.cap); n],
            state: vec![if solid { OBSTACLE | FAR } else { FAR }; n],
            site: vec![NONE; n],
            head: vec![NONE; n],
            next: vec![NONE; n],
            prev: vec![NONE; n],
            flipped: Vec::new(),
            mark: vec![0; n],
            queue: Default::default(),
            touched: Vec::new(),
            orphans: Vec::new(),
        }
    }

    /// Sets voxel `index` to be an obstacle or not.
    #[inline]
    pub fn set(&mut self, index: usize, obstacle: bool) {
        if self.obstacle(index as u32) != obstacle {
            self.state[index] ^= OBSTACLE;
            self.flipped.push(index as u32);
        }
    }

    /// Whether voxel `v` is an obstacle.
    #[inline]
    pub fn obstacle(&self, v: u32) -> bool {
        self.state[v as usize] & OBSTACLE != 0
    }

    #[inline]
    fn set_d2(&mut self, v: u32, d2: u32) {
        let s = &mut self.state[v as usize];
        *s = (*s & OBSTACLE) | d2;
    }

    #[inline]
    fn touch(&mut self, v: u32) {
        let m = &mut self.mark[v as usize];
        if *m & TOUCHED == 0 {
            *m |= TOUCHED;
            self.touched.push(v);
        }
    }

    #[inline]
    fn enqueue(&mut self, v: u32) {
        let m = &mut self.mark[v as usize];
        if *m & QUEUED == 0 {
            *m |= QUEUED;
            self.queue.push_back(v);
        }
    }

    /// Takes `v` off its site's list (if it has a site) and leaves it without one.
    #[inline]
    fn unlink(&mut self, v: u32) {
        let s = self.site[v as usize];
        if s == NONE {
            return;
        }
        let (p, n) = (self.prev[v as usize], self.next[v as usize]);
        if p == NONE {
            self.head[s as usize] = n;
        } else {
            self.next[p as usize] = n;
        }
        if n != NONE {
            self.prev[n as usize] = p;
        }
        self.site[v as usize] = NONE;
        self.set_d2(v, FAR);
    }

    /// Gives `v` the site `s` at squared distance `d2`.
    #[inline]
    fn assign(&mut self, v: u32, s: u32, d2: u32) {
        self.unlink(v);
        let h = self.head[s as usize];
        self.next[v as usize] = h;
        self.prev[v as usize] = NONE;
        if h != NONE {
            self.prev[h as usize] = v;
        }
        self.head[s as usize] = v;
        self.site[v as usize] = s;
        self.set_d2(v, d2);
        self.touch(v);
    }

    /// Brings the values up to date with the voxels that changed kind; adds every block whose
    /// values changed to `changed`.
    pub fn update(
        &mut self,
        grid: &GridSpec,
        blocks: &Blocks,
        t: &Truncation,
        changed: &mut BlockSet,
    ) {
        if self.flipped.is_empty() {
            return;
        }
        let lattice = Lattice::of(grid);
        let flips = std::mem::take(&mut self.flipped);
        // The raise: voxels whose site is now of their own kind lose it, and so do the voxels
        // that changed kind.
        for &v in &flips {
            self.touch(v);
            let kind = self.obstacle(v);
            let mut u = self.head[v as usize];
            while u != NONE {
                let after = self.next[u as usize];
                if self.obstacle(u) == kind {
                    self.unlink(u);
                    self.orphans.push(u);
                    self.touch(u);
                }
                u = after;
            }
            // Its own site may still be of the other kind (when it changed kind too), but its
            // neighbours may now offer a nearer one: it takes the best of theirs.
            self.unlink(v);
            self.orphans.push(v);
        }
        // Every site left is of the other kind: each orphan takes the best its neighbours
        // offer, and spreads it.
        let orphans = std::mem::take(&mut self.orphans);
        for &r in &orphans {
            if self.site[r as usize] == NONE && self.adopt(&lattice, t, r) {
                self.enqueue(r);
            }
        }
        self.orphans = orphans;
        self.orphans.clear();
        // The lowering: the voxels that changed kind are new sites, and the orphans' new sites
        // spread.
        for &v in &flips {
            self.enqueue(v);
        }
        self.flipped = flips;
        self.flipped.clear();
        while let Some(u) = self.queue.pop_front() {
            self.mark[u as usize] &= !QUEUED;
            self.spread(&lattice, t, u);
        }
        // The values of the voxels whose distance or kind changed.
        let touched = std::mem::take(&mut self.touched);
        for &v in &touched {
            let i = v as usize;
            self.mark[i] &= !TOUCHED;
            let d2 = match self.state[i] & FAR {
                FAR => t.cap,
                d => d as f32,
            };
            let value = t.value(self.obstacle(v), d2);
            if value.to_bits() != self.values[i].to_bits() {
                self.values[i] = value;
                let c = lattice.coords(v);
                changed.insert(blocks.of_voxel(c.map(|x| x as usize)));
            }
        }
        self.touched = touched;
        self.touched.clear();
    }

    /// Gives `v` (without a site) the nearest site its neighbours offer: themselves when of the
    /// other kind, their sites when of the same. Whether it found one.
    fn adopt(&mut self, lattice: &Lattice, t: &Truncation, v: u32) -> bool {
        let c = lattice.coords(v);
        let kind = self.obstacle(v);
        let (mut best, mut best_d2) = (NONE, t.max_d2 + 1);
        lattice.for_neighbours(v, c, |n, nc| {
            let (s, d2) = if self.obstacle(n) != kind {
                (n, squared(c, nc))
            } else {
                match self.site[n as usize] {
                    NONE => return,
                    s => (s, squared(c, lattice.coords(s))),
                }
            };
            if d2 < best_d2 {
                (best, best_d2) = (s, d2);
            }
        });
        if best == NONE {
            return false;
        }
        self.assign(v, best, best_d2);
        true
    }

    /// Offers `u`'s neighbours `u` itself (to those of the other kind) or `u`'s site (to those
    /// of its kind), queueing those it brings nearer.
    fn spread(&mut self, lattice: &Lattice, t: &Truncation, u: u32) {
        let c = lattice.coords(u);
        let kind = self.state[u as usize] & OBSTACLE;
        let s = self.site[u as usize];
        let sc = if s == NONE { c } else { lattice.coords(s) };
        let mut offers = [(0u32, 0u32, 0u32); 26];
        let mut count = 0;
        lattice.for_neighbours(u, c, |n, nc| {
            let state = self.state[n as usize];
            let (site, d2) = if state & OBSTACLE != kind {
                (u, squared(c, nc))
            } else if s != NONE {
                (s, squared(sc, nc))
            } else {
                return;
            };
            if d2 < state & FAR && d2 <= t.max_d2 {
                offers[count] = (n, site, d2);
                count += 1;
            }
        });
        for &(n, site, d2) in &offers[..count] {
            self.assign(n, site, d2);
            self.enqueue(n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use planner::{OccupancyGrid, SignedDistanceMap};

    /// The largest difference from the transform of the whole grid, m, after checking that every
    /// sign is exact.
    fn error_against_batch(grid: &GridSpec, field: &DistanceField, truncation: f64) -> f32 {
        let mut occupancy = OccupancyGrid::new(*grid);
        for (i, o) in occupancy.occupied_mut().iter_mut().enumerate() {
            *o = field.obstacle(i as u32);
        }
        let whole = SignedDistanceMap::from_occupancy(&occupancy, truncation).unwrap();
        let mut worst = 0.0_f32;
        for (i, (a, b)) in whole.values().iter().zip(&field.values).enumerate() {
            assert_eq!(*b < 0.0, field.obstacle(i as u32), "voxel {i}: value {b}");
            assert_eq!(*a < 0.0, *b < 0.0, "voxel {i}: {b} against {a}");
            worst = worst.max((a - b).abs());
        }
        worst
    }

    #[test]
    fn scattered_changes_in_rounds_stay_within_a_voxel_of_the_whole_grid_and_report_their_blocks() {
        // Dims off the block edge, voxels small against the truncation: waves overlap and reach
        // the grid's faces.
        rounds_of_changes(0.3, 2.0, [14.1, 9.3, 6.2], 4, 20);
    }

    #[test]
    fn sparse_single_voxels_far_from_one_another_stay_within_a_voxel_of_the_whole_grid() {
        // A cap of 20 voxels and lone obstacle voxels: the narrow, long cells where spreading
        // sites from neighbour to neighbour errs most.
        rounds_of_changes(0.1, 2.0, [6.3, 5.9, 4.1], 0, 6);
    }

    /// Rounds of `boxes` random boxes of voxels and `singles` single voxels flipped in a grid of
    /// `size` m, both uniform starts, each round checked against the transform of the whole grid.
    fn rounds_of_changes(h: f64, truncation: f64, size: [f64; 3], boxes: usize, singles: usize) {
        let grid = GridSpec::from_bounds(Vector3::zeros(), Vector3::from(size), h).unwrap();
        let (blocks, t) = (Blocks::of(&grid), Truncation::new(&grid, truncation));
        let mut worst = 0.0_f32;
        for solid in [true, false] {
            let mut field = DistanceField::uniform(&grid, solid, &t);
            let mut changed = BlockSet::new(blocks.len());
            let mut state = 99_u64 + solid as u64;
            let mut next = |n: usize| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 33) as usize % n
            };
            for round in 0..12 {
                let before = field.values.clone();
                // A few boxes of voxels flipped, some at the grid's faces and corners, and
                // single voxels flipped back and forth.
                for _ in 0..boxes {
                    let lo = grid.dims.map(&mut next);
                    let size = [next(9) + 1, next(9) + 1, next(5) + 1];
                    let obstacle = next(2) == 0;
                    for k in lo[2]..(lo[2] + size[2]).min(grid.dims[2]) {
                        for j in lo[1]..(lo[1] + size[1]).min(grid.dims[1]) {
                            for i in lo[0]..(lo[0] + size[0]).min(grid.dims[0]) {
                                field.set(grid.index(i, j, k), obstacle);
                            }
                        }
                    }
                }
                for _ in 0..singles {
                    let v = grid.dims.map(&mut next);
                    let idx = grid.index(v[0], v[1], v[2]);
                    let flag = field.obstacle(idx as u32);
                    field.set(idx, !flag);
                    if next(3) == 0 {
                        field.set(idx, flag);
                    }
                }
                field.update(&grid, &blocks, &t, &mut changed);
                let e = error_against_batch(&grid, &field, truncation);
                assert!(e <= h as f32, "round {round}: off by {e} m");
                worst = worst.max(e);
                let reported = changed.take();
                let mut report = BlockSet::new(blocks.len());
                reported.iter().for_each(|&b| report.insert(b));
                for k in 0..grid.dims[2] {
                    for j in 0..grid.dims[1] {
                        for i in 0..grid.dims[0] {
                            let idx = grid.index(i, j, k);
                            if before[idx].to_bits() != field.values[idx].to_bits() {
                                assert!(
                                    report.contains(blocks.of_voxel([i, j, k])),
                                    "round {round}: voxel {:?} changed, its block not reported",
                                    [i, j, k]
                                );
                            }
                        }
                    }
                }
            }
        }
        eprintln!("largest error: {worst} m ({} voxels)", worst / h as f32);
    }
}

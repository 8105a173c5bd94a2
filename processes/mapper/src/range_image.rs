//! A LiDAR sweep as a spherical range image (elevation rows, azimuth columns, the nearest return
//! in each bin), so point batches are integrated projectively like depth images.
//!
//! Sparse beams must not let free space leak behind a surface: the bins are 1.5 times the
//! sweep's own angular spacing (so neighbouring beams fall in neighbouring bins), an empty bin
//! between two returning bins on opposite sides takes the nearer of them, and a voxel wider
//! than a bin is looked up over every bin it covers, taking the nearest return. Each choice errs
//! toward the surface being nearer, never farther.
//!
//! Beams that saw through (no return within range) mark their bins open: a voxel whose
//! direction falls in an open bin is free out to the range, one in a bin the sweep never
//! sampled is left as it was (unknown at first). Single empty bins between open ones are
//! opened, as gaps between returns are closed, so the sky above a sweep is not a sieve of
//! unknown voxels.

use std::cell::Cell;
use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::Vector3;
use world::cloud::PointCloudObstacle;

use crate::tsdf::{Sample, Sensor};

/// Most bins an image may have (4 bytes each).
const MAX_BINS: f64 = (1u64 << 22) as f64;
/// Most bins a voxel's footprint reaches each way from its centre bin.
const MAX_FOOTPRINT_BINS: usize = 8;
/// Most bins whose footprint minima an image remembers (4 bytes each, for each reach).
const MAX_REMEMBERED_BINS: usize = 1 << 18;

/// The nearest return of one sweep in each direction bin, seen from the sweep's origin.
pub(crate) struct RangeImage {
    bin_rad: f64,
    rows: usize,
    cols: usize,
    /// m; `INFINITY` where no return fell.
    range_m: Vec<f32>,
    /// Bins a beam without a return passed through.
    open: Vec<bool>,
    /// Half the diagonal of a voxel, m: a voxel's reach from its centre.
    voxel_reach_m: f64,
    /// Nothing farther is measured, m.
    max_range_m: f64,
    /// The first and last rows holding a return or an open bin (`rows` and 0 when none do).
    data_rows: (usize, usize),
    /// The sine of each row's lower edge of elevation, and of the last row's upper edge.
    edge_sin: Vec<f64>,
    /// [`RangeImage::nearest_within`] of each bin for each reach from 1 to
    /// [`MAX_FOOTPRINT_BINS`] (reach-major), NaN until first asked; empty for images of more
    /// than [`MAX_REMEMBERED_BINS`] bins. Nearby voxels share footprints.
    footprint_min: Vec<Cell<f32>>,
}

/// Range, elevation and azimuth of a direction.
fn spherical(d: &Vector3<f64>) -> (f64, f64, f64) {
    let r = d.norm();
    (r, (d.z / r).clamp(-1.0, 1.0).asin(), d.y.atan2(d.x))
}

impl RangeImage {
    /// The image of the returns within `max_range_m` of `origin`; `None` when fewer than two
    /// distinct directions returned.
    pub fn new(
        origin: &Vector3<f64>,
        points: &[Vector3<f64>],
        open: &[Vector3<f64>],
        max_range_m: f64,
        voxel_size_m: f64,
    ) -> Option<Self> {
        let rays: Vec<Vector3<f64>> = points
            .iter()
            .map(|p| p - origin)
            .filter(|d| d.norm() > 1e-6 && d.norm() <= max_range_m)
            .collect();
        let open: Vec<Vector3<f64>> = open
            .iter()
            .filter(|d| d.norm() > 1e-9)
            .map(|d| d.normalize())
            .collect();
        let units = rays
            .iter()
            .map(|d| d.normalize())
            .chain(open.iter().copied())
            .collect();
        // The median chord between neighbouring unit directions: the sweep's angular spacing
        // (chord and angle agree to well within a percent at such spacings).
        let spacing_rad = PointCloudObstacle::new(units, 0.0).median_spacing(4096)?;
        // Square bins that tile the sphere exactly: `rows` over the elevation's pi, twice as
        // many columns over the azimuth's 2 pi.
        let max_rows = (MAX_BINS / 2.0).sqrt() as usize;
        let rows = ((PI / (1.5 * spacing_rad)).ceil() as usize).clamp(2, max_rows);
        let (bin_rad, cols) = (PI / rows as f64, 2 * rows);
        let mut image = Self {
            bin_rad,
            rows,
            cols,
            range_m: vec![f32::INFINITY; rows * cols],
            open: vec![false; rows * cols],
            voxel_reach_m: 0.866 * voxel_size_m,
            max_range_m,
            data_rows: (0, 0),
            edge_sin: (0..=rows)
                .map(|r| (-FRAC_PI_2 + r as f64 * bin_rad).sin())
                .collect(),
            footprint_min: if rows * cols <= MAX_REMEMBERED_BINS {
                vec![Cell::new(f32::NAN); MAX_FOOTPRINT_BINS * rows * cols]
            } else {
                Vec::new()
            },
        };
        for d in &rays {
            let (r, el, az) = spherical(d);
            let (row, col) = image.cell(el, az);
            let nearest = &mut image.range_m[row * cols + col];
            *nearest = nearest.min(r as f32);
        }
        for d in &open {
            let (_, el, az) = spherical(d);
            let (row, col) = image.cell(el, az);
            image.open[row * cols + col] = true;
        }
        image.close_gaps();
        image.open_gaps();
        let has_data = |r: &usize| {
            let bins = *r * cols..(*r + 1) * cols;
            image.range_m[bins.clone()].iter().any(|v| v.is_finite())
                || image.open[bins].iter().any(|&o| o)
        };
        image.data_rows = (
            (0..rows).find(has_data).unwrap_or(rows),
            (0..rows).rev().find(has_data).unwrap_or(0),
        );
        Some(image)
    }

    /// The row and column of the bin holding elevation `el` and azimuth `az`.
    fn cell(&self, el: f64, az: f64) -> (usize, usize) {
        let count = |angle: f64, n: usize| ((angle / self.bin_rad) as usize).min(n - 1);
        (count(el + FRAC_PI_2, self.rows), count(az + PI, self.cols))
    }

    /// The range in bin (`row`, `col` wrapped around in azimuth).
    fn at(&self, row: usize, col: isize) -> f32 {
        self.range_m[row * self.cols + col.rem_euclid(self.cols as isize) as usize]
    }

    /// An empty bin between returns on opposite sides (left and right, above and below, or
    /// across a diagonal) takes the nearer of the pair.
    fn close_gaps(&mut self) {
        let mut closed = self.range_m.clone();
        for row in 1..self.rows.saturating_sub(1) {
            for col in 0..self.cols {
                if self.range_m[row * self.cols + col].is_finite() {
                    continue;
                }
                let c = col as isize;
                let pairs = [
                    (self.at(row, c - 1), self.at(row, c + 1)),
                    (self.at(row - 1, c), self.at(row + 1, c)),
                    (self.at(row - 1, c - 1), self.at(row + 1, c + 1)),
                    (self.at(row - 1, c + 1), self.at(row + 1, c - 1)),
                ];
                for (a, b) in pairs {
                    if a.is_finite() && b.is_finite() {
                        let v = &mut closed[row * self.cols + col];
                        *v = v.min(a.min(b));
                    }
                }
            }
        }
        self.range_m = closed;
    }

    /// An empty bin (no return, not open) between open bins on opposite sides is opened.
    fn open_gaps(&mut self) {
        let mut opened = self.open.clone();
        let open_at = |row: usize, col: isize| {
            self.open[row * self.cols + col.rem_euclid(self.cols as isize) as usize]
        };
        for row in 1..self.rows.saturating_sub(1) {
            for col in 0..self.cols {
                let i = row * self.cols + col;
                if self.open[i] || self.range_m[i].is_finite() {
                    continue;
                }
                let c = col as isize;
                opened[i] = [
                    (open_at(row, c - 1), open_at(row, c + 1)),
                    (open_at(row - 1, c), open_at(row + 1, c)),
                    (open_at(row - 1, c - 1), open_at(row + 1, c + 1)),
                    (open_at(row - 1, c + 1), open_at(row + 1, c - 1)),
                ]
                .iter()
                .any(|&(a, b)| a && b);
            }
        }
        self.open = opened;
    }

    /// The nearest return over the bins within `reach` of (`row`, `col`); the azimuth reach
    /// widens toward the poles, where bins narrow.
    fn nearest_within(&self, row: usize, col: usize, reach: usize) -> f32 {
        let el = -FRAC_PI_2 + (row as f64 + 0.5) * self.bin_rad;
        let az_reach = ((reach as f64 / el.cos().max(1e-3)).ceil() as usize).min(self.cols / 2);
        let mut best = f32::INFINITY;
        for r in row.saturating_sub(reach)..=(row + reach).min(self.rows - 1) {
            for dc in -(az_reach as isize)..=az_reach as isize {
                best = best.min(self.at(r, col as isize + dc));
            }
        }
        best
    }
}

impl Sensor for RangeImage {
    /// `p` relative to the sweep's origin (the sensor frame is the world's, moved there).
    fn sample(&self, p: &Vector3<f64>) -> Sample {
        // Beyond the range, or (by a margin of a row) above or below every row the voxel's
        // footprint could reach that holds anything: outside, found without the angles.
        let rho = p.norm();
        if !(1e-9..=self.max_range_m).contains(&rho) {
            return Sample::Outside;
        }
        let reach = ((self.voxel_reach_m / rho) / self.bin_rad) as usize;
        let footprint = if reach == 0 {
            0
        } else {
            reach.min(MAX_FOOTPRINT_BINS)
        };
        let sin_el = p.z / rho;
        let (first, last) = self.data_rows;
        if let Some(below) = first.checked_sub(footprint + 1) {
            if sin_el < self.edge_sin[below] {
                return Sample::Outside;
            }
        }
        if let Some(&above) = self.edge_sin.get(last + footprint + 2) {
            if sin_el >= above {
                return Sample::Outside;
            }
        }
        let (_, el, az) = spherical(p);
        let (row, col) = self.cell(el, az);
        let bin = row * self.cols + col;
        let range = if footprint == 0 {
            self.range_m[bin]
        } else if let Some(known) = self
            .footprint_min
            .get((footprint - 1) * self.rows * self.cols + bin)
        {
            if known.get().is_nan() {
                known.set(self.nearest_within(row, col, footprint));
            }
            known.get()
        } else {
            self.nearest_within(row, col, footprint)
        };
        if range.is_finite() {
            Sample::Return {
                measured_m: range as f64,
                depth_m: rho,
            }
        } else if self.open[bin] {
            Sample::NoReturn { depth_m: rho }
        } else {
            Sample::Outside
        }
    }
}

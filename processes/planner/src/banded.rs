//! Banded symmetric positive-definite matrices and their Cholesky factor.
//!
//! The optimiser's metric `M = A_smooth + λ3 A_shot` couples each trajectory point only with its
//! two neighbours on either side, and it is the same for x, y and z: one `n x n` matrix of
//! bandwidth 2. faer has no band solver; its dense Cholesky costs `O(n^3)` to factor and
//! `O(n^2)` per solve, and its sparse one ties with this band kernel on the solve and is 10-16
//! times slower to factor (`benches/metric.rs`, figures in the README), so the band Cholesky is
//! written here (tested against faer's dense one).

use crate::error::PlanError;

/// A symmetric matrix stored as its lower band: `lower[i * (bw + 1) + d] = A[i][i - d]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedSymmetric {
    n: usize,
    bw: usize,
    lower: Vec<f64>,
}

impl BandedSymmetric {
    /// The `n x n` zero matrix with `bw` sub-diagonals.
    pub fn zeros(n: usize, bw: usize) -> Self {
        Self {
            n,
            bw,
            lower: vec![0.0; n * (bw + 1)],
        }
    }

    /// Adds `v` to `A[i][j]` and `A[j][i]` (once on the diagonal).
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let (r, c) = if i >= j { (i, j) } else { (j, i) };
        assert!(
            r - c <= self.bw && r < self.n,
            "entry ({i}, {j}) outside the band"
        );
        self.lower[r * (self.bw + 1) + (r - c)] += v;
    }

    /// `A[i][j]` (zero outside the band).
    pub fn get(&self, i: usize, j: usize) -> f64 {
        let (r, c) = if i >= j { (i, j) } else { (j, i) };
        if r - c > self.bw {
            0.0
        } else {
            self.lower[r * (self.bw + 1) + (r - c)]
        }
    }

    /// `y = A x` for vectors read and written with `stride` (one axis of an interleaved
    /// `n x 3` trajectory).
    pub fn mul_strided(&self, x: &[f64], y: &mut [f64], stride: usize) {
        for i in 0..self.n {
            let lo = i.saturating_sub(self.bw);
            let hi = (i + self.bw).min(self.n - 1);
            y[i * stride] = (lo..=hi).map(|j| self.get(i, j) * x[j * stride]).sum();
        }
    }
}

/// The Cholesky factor `L` (`A = L L^T`) of a banded SPD matrix, in the same band layout.
#[derive(Debug, Clone, PartialEq)]
pub struct BandedCholesky {
    n: usize,
    bw: usize,
    l: Vec<f64>,
}

impl BandedCholesky {
    /// Factors `a`; fails if it is not positive definite.
    pub fn factor(a: &BandedSymmetric) -> Result<Self, PlanError> {
        let (n, bw) = (a.n, a.bw);
        let w = bw + 1;
        let mut l = vec![0.0; n * w];
        for i in 0..n {
            let lo = i.saturating_sub(bw);
            for j in lo..=i {
                let mut s = a.lower[i * w + (i - j)];
                for k in lo.max(j.saturating_sub(bw))..j {
                    s -= l[i * w + (i - k)] * l[j * w + (j - k)];
                }
                if i == j {
                    if !(s > 0.0 && s.is_finite()) {
                        return Err(PlanError::Config(format!(
                            "metric is not positive definite at row {i} (pivot {s})"
                        )));
                    }
                    l[i * w] = s.sqrt();
                } else {
                    l[i * w + (i - j)] = s / l[j * w];
                }
            }
        }
        Ok(Self { n, bw, l })
    }

    /// Solves `A x = b` in place for a vector stored with `stride` (`b[i * stride]`).
    pub fn solve_strided(&self, b: &mut [f64], stride: usize) {
        let (n, bw, w) = (self.n, self.bw, self.bw + 1);
        for i in 0..n {
            let mut s = b[i * stride];
            for j in i.saturating_sub(bw)..i {
                s -= self.l[i * w + (i - j)] * b[j * stride];
            }
            b[i * stride] = s / self.l[i * w];
        }
        for i in (0..n).rev() {
            let mut s = b[i * stride];
            for j in i + 1..(i + bw + 1).min(n) {
                s -= self.l[j * w + (j - i)] * b[j * stride];
            }
            b[i * stride] = s / self.l[i * w];
        }
    }

    /// Solves `A x = b` for the three axes of an interleaved `n x 3` trajectory at once
    /// (`b[3 * i + axis]`): the same operations, in the same order, as [`Self::solve_strided`] on
    /// each axis, so the results are identical, but the three independent substitutions overlap
    /// instead of each waiting on its own chain of divisions.
    pub fn solve_xyz(&self, b: &mut [f64]) {
        let (n, bw, w) = (self.n, self.bw, self.bw + 1);
        assert!(b.len() >= 3 * n);
        for i in 0..n {
            self.substitute_xyz(b, i, i.saturating_sub(bw)..i, |j| self.l[i * w + (i - j)]);
        }
        for i in (0..n).rev() {
            self.substitute_xyz(b, i, i + 1..(i + bw + 1).min(n), |j| {
                self.l[j * w + (j - i)]
            });
        }
    }

    /// Row `i` of one substitution of [`Self::solve_xyz`] on all three axes:
    /// `b_i = (b_i - Σ_j l(j) b_j) / L_ii`, the sum in the order of `js`.
    #[inline(always)]
    fn substitute_xyz(
        &self,
        b: &mut [f64],
        i: usize,
        js: std::ops::Range<usize>,
        l: impl Fn(usize) -> f64,
    ) {
        let load = |b: &[f64], i: usize| [b[3 * i], b[3 * i + 1], b[3 * i + 2]];
        let mut s = load(b, i);
        for j in js {
            let (l, x) = (l(j), load(b, j));
            for a in 0..3 {
                s[a] -= l * x[a];
            }
        }
        let d = self.l[i * (self.bw + 1)];
        for a in 0..3 {
            b[3 * i + a] = s[a] / d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::{linalg::solvers::Solve, Mat, Side};

    fn pentadiagonal(n: usize) -> BandedSymmetric {
        let mut a = BandedSymmetric::zeros(n, 2);
        for i in 0..n {
            a.add(i, i, 6.0 + (i % 3) as f64);
            if i >= 1 {
                a.add(i, i - 1, -4.0 + 0.1 * (i % 5) as f64);
            }
            if i >= 2 {
                a.add(i, i - 2, 1.0);
            }
        }
        a
    }

    #[test]
    fn band_cholesky_solve_matches_faer_dense_cholesky() {
        let n = 40;
        let a = pentadiagonal(n);
        let dense = Mat::<f64>::from_fn(n, n, |i, j| a.get(i, j));
        let rhs = Mat::<f64>::from_fn(n, 1, |i, _| (i as f64 * 0.7).sin() + 0.3);
        let expected = dense.llt(Side::Lower).unwrap().solve(&rhs);
        // Interleaved like a trajectory: solve the middle of three axes.
        let mut b = vec![0.0; 3 * n];
        for i in 0..n {
            b[3 * i + 1] = rhs[(i, 0)];
        }
        BandedCholesky::factor(&a)
            .unwrap()
            .solve_strided(&mut b[1..], 3);
        for i in 0..n {
            assert!((b[3 * i + 1] - expected[(i, 0)]).abs() < 1e-12);
        }
        let mut y = vec![0.0; 3 * n];
        a.mul_strided(&b[1..], &mut y[1..], 3);
        for i in 0..n {
            assert!((y[3 * i + 1] - rhs[(i, 0)]).abs() < 1e-10);
        }
    }

    #[test]
    fn the_three_axis_solve_equals_three_strided_solves_bit_for_bit() {
        let n = 40;
        let l = BandedCholesky::factor(&pentadiagonal(n)).unwrap();
        let b: Vec<f64> = (0..3 * n).map(|k| (k as f64 * 0.37).sin() * 3.0).collect();
        let mut strided = b.clone();
        for axis in 0..3 {
            l.solve_strided(&mut strided[axis..], 3);
        }
        let mut xyz = b;
        l.solve_xyz(&mut xyz);
        assert!(strided
            .iter()
            .zip(&xyz)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    #[test]
    fn indefinite_matrix_is_rejected() {
        let mut a = BandedSymmetric::zeros(3, 1);
        a.add(0, 0, 1.0);
        a.add(1, 0, 2.0);
        a.add(1, 1, 1.0);
        a.add(2, 2, 1.0);
        assert!(BandedCholesky::factor(&a).is_err());
    }
}

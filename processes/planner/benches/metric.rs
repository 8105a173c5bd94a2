//! The covariant metric `M = A_smooth + λ3 A_shot` (bandwidth 2, over the `n - 1` free points):
//! its factorisation, done once per planner, and the three-axis solve every descent step makes,
//! by the hand-written band Cholesky (`planner::banded`) and by faer's dense and sparse
//! Cholesky (`llt`, `sp_cholesky`). The solve by faer includes copying the interleaved
//! trajectory gradient into its column-major matrix and back, as the descent would have to.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};
use faer::{Mat, Side};
use planner::banded::{BandedCholesky, BandedSymmetric};
use planner::{Planner, PlannerConfig};

/// The metric of a plan of `points` points with the default weights.
fn metric(points: usize) -> BandedSymmetric {
    Planner::metric_matrix(&PlannerConfig {
        points,
        ..PlannerConfig::default()
    })
}

fn dense(m: &BandedSymmetric, n: usize) -> Mat<f64> {
    Mat::from_fn(n, n, |i, j| m.get(i, j))
}

fn sparse(m: &BandedSymmetric, n: usize) -> SparseColMat<usize, f64> {
    let triplets: Vec<Triplet<usize, usize, f64>> = (0..n)
        .flat_map(|j| (j..(j + 3).min(n)).map(move |i| (i, j)))
        .map(|(i, j)| Triplet::new(i, j, m.get(i, j)))
        .collect();
    SparseColMat::try_new_from_triplets(n, n, &triplets).unwrap()
}

/// A gradient-like right-hand side, interleaved `n x 3`.
fn rhs(n: usize) -> Vec<f64> {
    (0..3 * n).map(|k| (k as f64 * 0.37).sin()).collect()
}

/// Solves the interleaved `b` with a faer factor, through a column-major `n x 3` copy.
fn faer_solve_xyz(factor: &impl Solve<f64>, b: &mut [f64], scratch: &mut Mat<f64>) {
    let n = b.len() / 3;
    for i in 0..n {
        for a in 0..3 {
            scratch[(i, a)] = b[3 * i + a];
        }
    }
    factor.solve_in_place(scratch.as_mut());
    for i in 0..n {
        for a in 0..3 {
            b[3 * i + a] = scratch[(i, a)];
        }
    }
}

fn factor(c: &mut Criterion) {
    let mut group = c.benchmark_group("metric_factor");
    for points in [101, 201, 401] {
        let m = metric(points);
        let n = points - 1;
        group.bench_function(BenchmarkId::new("band", points), |b| {
            b.iter(|| black_box(BandedCholesky::factor(&m).unwrap()))
        });
        group.bench_function(BenchmarkId::new("faer_dense_llt", points), |b| {
            b.iter(|| black_box(dense(&m, n).llt(Side::Lower).unwrap()))
        });
        group.bench_function(BenchmarkId::new("faer_sparse_llt", points), |b| {
            b.iter(|| black_box(sparse(&m, n).sp_cholesky(Side::Lower).unwrap()))
        });
    }
    group.finish();
}

fn solve(c: &mut Criterion) {
    let mut group = c.benchmark_group("metric_solve_xyz");
    for points in [101, 201, 401] {
        let m = metric(points);
        let n = points - 1;
        let start = rhs(n);
        let mut b = start.clone();
        let mut scratch = Mat::<f64>::zeros(n, 3);
        let band = BandedCholesky::factor(&m).unwrap();
        group.bench_function(BenchmarkId::new("band", points), |bench| {
            bench.iter(|| {
                b.copy_from_slice(&start);
                band.solve_xyz(&mut b);
                black_box(&b);
            })
        });
        let llt = dense(&m, n).llt(Side::Lower).unwrap();
        group.bench_function(BenchmarkId::new("faer_dense_llt", points), |bench| {
            bench.iter(|| {
                b.copy_from_slice(&start);
                faer_solve_xyz(&llt, &mut b, &mut scratch);
                black_box(&b);
            })
        });
        let sp = sparse(&m, n).sp_cholesky(Side::Lower).unwrap();
        group.bench_function(BenchmarkId::new("faer_sparse_llt", points), |bench| {
            bench.iter(|| {
                b.copy_from_slice(&start);
                faer_solve_xyz(&sp, &mut b, &mut scratch);
                black_box(&b);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, factor, solve);
criterion_main!(benches);

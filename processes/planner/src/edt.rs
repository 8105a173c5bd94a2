//! Exact Euclidean distance transform (Felzenszwalb & Huttenlocher, "Distance Transforms of
//! Sampled Functions", 2012): the squared distance to the nearest feature voxel is the lower
//! envelope of parabolas rooted at the features, which separates into 1D envelopes along x, then
//! y, then z, each linear in the line length.
//!
//! Distances are needed only up to the map's truncation, so every value is capped at `cap`
//! (squared, voxel units). Capping the inputs of a pass never changes an output below the cap,
//! and capped samples never lower an envelope below the cap, so they are left out of the
//! envelope entirely: that makes the passes over empty space almost free.

/// Working memory for [`squared_distance_transform`], reused across transforms.
#[derive(Debug, Default)]
pub struct EdtScratch {
    line: Vec<f32>,
    out: Vec<f32>,
    roots: Vec<usize>,
    bounds: Vec<f64>,
    block: Vec<f32>,
}

/// Number of adjacent lines gathered together in the strided passes: 16 `f32` = one cache line.
const BLOCK: usize = 16;

/// In place, replaces `f` (0 at features, `>= cap` elsewhere) by the squared Euclidean distance
/// to the nearest feature in voxel units, capped at `cap`. `dims` is the grid shape, x fastest.
pub fn squared_distance_transform(
    f: &mut [f32],
    dims: [usize; 3],
    cap: f32,
    scratch: &mut EdtScratch,
) {
    let [nx, ny, nz] = dims;
    assert_eq!(f.len(), nx * ny * nz, "grid shape does not match data");
    let longest = nx.max(ny).max(nz);
    scratch.line.resize(longest, 0.0);
    scratch.out.resize(longest, 0.0);
    scratch.roots.resize(longest, 0);
    scratch.bounds.resize(longest + 1, 0.0);
    scratch.block.resize(longest * BLOCK, 0.0);

    for row in f.chunks_exact_mut(nx) {
        nearest_feature_pass(row, cap);
    }
    for k in 0..nz {
        strided_pass(
            &mut f[k * nx * ny..(k + 1) * nx * ny],
            nx,
            ny,
            nx,
            cap,
            scratch,
        );
    }
    strided_pass(f, nx * ny, nz, nx * ny, cap, scratch);
}

/// The first pass, on a line of binary input (0 at features, `>= cap` elsewhere): the lower
/// envelope of zero-height parabolas is just the squared distance to the nearest feature, found
/// by one sweep each way without the envelope's divisions.
fn nearest_feature_pass(row: &mut [f32], cap: f32) {
    let mut last: Option<usize> = None;
    for (q, v) in row.iter_mut().enumerate() {
        if *v < cap {
            last = Some(q);
            *v = 0.0;
        } else if let Some(p) = last {
            *v = (((q - p) * (q - p)) as f32).min(cap);
        }
    }
    if last.is_none() {
        row.fill(cap);
        return;
    }
    let mut next: Option<usize> = None;
    for (q, v) in row.iter_mut().enumerate().rev() {
        if *v == 0.0 {
            next = Some(q);
        } else if let Some(p) = next {
            *v = v.min((((p - q) * (p - q)) as f32).min(cap));
        }
    }
}

/// Runs the 1D transform along every line of `len` samples spaced `stride` apart whose first
/// samples are `data[base]` for `base` in the first `width` entries of each plane. Adjacent lines
/// are adjacent in memory, so they are gathered [`BLOCK`] at a time to read whole cache lines.
fn strided_pass(
    data: &mut [f32],
    width: usize,
    len: usize,
    stride: usize,
    cap: f32,
    scratch: &mut EdtScratch,
) {
    let planes = data.len() / (stride * len);
    for plane in 0..planes {
        let plane_base = plane * stride * len;
        for start in (0..width).step_by(BLOCK) {
            let count = BLOCK.min(width - start);
            for t in 0..len {
                let src = plane_base + start + t * stride;
                scratch.block[t * BLOCK..t * BLOCK + count]
                    .copy_from_slice(&data[src..src + count]);
            }
            for c in 0..count {
                for t in 0..len {
                    scratch.line[t] = scratch.block[t * BLOCK + c];
                }
                lower_envelope(
                    &scratch.line[..len],
                    &mut scratch.out[..len],
                    cap,
                    &mut scratch.roots,
                    &mut scratch.bounds,
                );
                for t in 0..len {
                    scratch.block[t * BLOCK + c] = scratch.out[t];
                }
            }
            for t in 0..len {
                let dst = plane_base + start + t * stride;
                data[dst..dst + count]
                    .copy_from_slice(&scratch.block[t * BLOCK..t * BLOCK + count]);
            }
        }
    }
}

/// 1D squared distance transform of the sampled function `f`: `d[q] = min_p (q - p)^2 + f[p]`,
/// capped at `cap`. `roots` and `bounds` are the envelope's parabola roots and their ranges.
fn lower_envelope(f: &[f32], d: &mut [f32], cap: f32, roots: &mut [usize], bounds: &mut [f64]) {
    let n = f.len();
    let mut k: usize = 0;
    let mut any = false;
    for q in 0..n {
        let fq = f[q];
        if fq >= cap {
            continue;
        }
        if !any {
            any = true;
            roots[0] = q;
            bounds[0] = f64::NEG_INFINITY;
            bounds[1] = f64::INFINITY;
            continue;
        }
        let qf = q as f64;
        let hq = fq as f64 + qf * qf;
        let s = loop {
            let v = roots[k];
            let vf = v as f64;
            let s = (hq - (f[v] as f64 + vf * vf)) / (2.0 * (qf - vf));
            // bounds[0] is -inf, so this never steps below the first parabola.
            if s <= bounds[k] {
                k -= 1;
            } else {
                break s;
            }
        };
        k += 1;
        roots[k] = q;
        bounds[k] = s;
        bounds[k + 1] = f64::INFINITY;
    }
    if !any {
        d.fill(cap);
        return;
    }
    let mut k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        let qf = q as f64;
        while bounds[k + 1] < qf {
            k += 1;
        }
        let dx = qf - roots[k] as f64;
        *dq = ((dx * dx + f[roots[k]] as f64) as f32).min(cap);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute-force squared distance to the nearest feature, capped.
    fn brute_force(features: &[bool], dims: [usize; 3], cap: f32) -> Vec<f32> {
        let [nx, ny, nz] = dims;
        let feats: Vec<[usize; 3]> = (0..features.len())
            .filter(|&i| features[i])
            .map(|i| [i % nx, (i / nx) % ny, i / (nx * ny)])
            .collect();
        (0..nx * ny * nz)
            .map(|i| {
                let p = [i % nx, (i / nx) % ny, i / (nx * ny)];
                feats
                    .iter()
                    .map(|q| {
                        (0..3)
                            .map(|a| (p[a] as f32 - q[a] as f32).powi(2))
                            .sum::<f32>()
                    })
                    .fold(cap, f32::min)
            })
            .collect()
    }

    #[test]
    fn transform_matches_brute_force_on_random_sparse_features() {
        let dims = [23, 17, 11];
        let mut state = 12345_u32;
        for density in [0.002, 0.02, 0.3] {
            let features: Vec<bool> = (0..dims.iter().product::<usize>())
                .map(|_| {
                    state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                    (state >> 8) as f64 / (1u32 << 24) as f64 <= density
                })
                .collect();
            for cap in [30.0_f32, 1e9] {
                let mut f: Vec<f32> = features
                    .iter()
                    .map(|&x| if x { 0.0 } else { cap })
                    .collect();
                squared_distance_transform(&mut f, dims, cap, &mut EdtScratch::default());
                assert_eq!(f, brute_force(&features, dims, cap), "density {density}");
            }
        }
    }

    #[test]
    fn transform_without_features_is_capped_everywhere() {
        let mut f = vec![7.0_f32; 5 * 4 * 3];
        squared_distance_transform(&mut f, [5, 4, 3], 7.0, &mut EdtScratch::default());
        assert!(f.iter().all(|&v| v == 7.0));
    }
}

//! The truncated signed distance function and its projective integration: every voxel in the
//! sensor's view is looked up in the measurement along its own direction (the pixel it projects
//! to, or the range-image bin it falls in), and the signed distance from it to the return is
//! folded into the voxel's running weighted mean.
//!
//! State rule (see [`VoxelState`]): a voxel is *occupied* once observed with a mean TSDF of at
//! most half a voxel (the surface passes through its extent along the ray, or it lies behind
//! the surface within the band), *free* above that. With the band at least half a voxel wide,
//! every ray that returns leaves an occupied voxel at or behind its return, so free space never
//! runs through a surface.

use std::ops::Range;

use nalgebra::{Isometry3, Vector3};

use planner::GridSpec;

/// What the map knows of a voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VoxelState {
    /// Never observed (weight 0): solid for collision, transparent for sight.
    Unknown,
    /// Observed with a mean TSDF above half a voxel.
    Free,
    /// Observed with a mean TSDF of at most half a voxel: at or behind a surface.
    Occupied,
}

/// What a sensor measured along the direction of one voxel.
pub(crate) enum Sample {
    /// The voxel is outside the sensor's view.
    Outside,
    /// The voxel is in view at `depth_m`, but its direction has no return.
    NoReturn { depth_m: f64 },
    /// A return at `measured_m` in the voxel's direction, the voxel at `depth_m` (both along the
    /// sensor's own measure: z-depth for a camera, range for a LiDAR).
    Return { measured_m: f64, depth_m: f64 },
}

/// A sensor's measurement, looked up at a voxel centre given in the sensor's frame.
pub(crate) trait Sensor {
    fn sample(&self, p_sensor: &Vector3<f64>) -> Sample;
}

/// A voxel whose state an integration changed: its index and both states.
pub(crate) struct Change {
    pub index: usize,
    pub before: VoxelState,
    pub after: VoxelState,
}

/// The TSDF of a grid: mean signed distance to the nearest return along the rays (m, clamped to
/// the band) and the weight of the observations behind it.
#[derive(Debug, Clone)]
pub(crate) struct Tsdf {
    pub grid: GridSpec,
    pub distance_m: Vec<f32>,
    pub weight: Vec<f32>,
    pub truncation_m: f32,
    max_weight: f32,
    half_voxel_m: f32,
}

impl Tsdf {
    pub fn new(grid: GridSpec, truncation_m: f64, max_weight: f32) -> Self {
        Self {
            grid,
            distance_m: vec![0.0; grid.len()],
            weight: vec![0.0; grid.len()],
            truncation_m: truncation_m as f32,
            max_weight,
            half_voxel_m: 0.5 * grid.voxel_size as f32,
        }
    }

    /// The state of voxel `index`.
    #[inline]
    pub fn state(&self, index: usize) -> VoxelState {
        classify(
            self.distance_m[index],
            self.weight[index],
            self.half_voxel_m,
        )
    }

    /// Folds one observation `sample_m` (already clamped to the band) of weight `weight` into
    /// voxel `index`.
    #[inline]
    fn observe(&mut self, index: usize, sample_m: f32, weight: f32) -> (VoxelState, VoxelState) {
        let (d, w) = (self.distance_m[index], self.weight[index]);
        let mean = (d * w + sample_m * weight) / (w + weight);
        self.distance_m[index] = mean;
        self.weight[index] = (w + weight).min(self.max_weight);
        let h = self.half_voxel_m;
        (classify(d, w, h), classify(mean, w + weight, h))
    }

    /// The weight of an observation `sdf_m` from the return: 1 down to a voxel behind it, then
    /// falling linearly to 0 at the band's end (voxblox's drop-off). A voxel just behind a
    /// surface along one ray is often free space beside it, seen from other views; the drop-off
    /// keeps those views in charge of it, and the surface where they agree.
    #[inline]
    fn weight_of(&self, sdf_m: f64) -> f32 {
        let (h, trunc) = (2.0 * self.half_voxel_m as f64, self.truncation_m as f64);
        if sdf_m >= -h || trunc <= h {
            1.0
        } else {
            ((trunc + sdf_m) / (trunc - h)) as f32
        }
    }

    /// Integrates what `sensor` measured into the voxels of `region` (index ranges along x, y,
    /// z) within `max_range_m` of it; `world_to_sensor` takes voxel centres into the sensor's
    /// frame. A direction without a return is free out to the range when `no_return_is_free`.
    /// Calls `changed` for every voxel whose state changed.
    pub fn integrate(
        &mut self,
        region: [Range<usize>; 3],
        world_to_sensor: &Isometry3<f64>,
        sensor: &impl Sensor,
        max_range_m: f64,
        no_return_is_free: bool,
        changed: &mut impl FnMut(Change),
    ) {
        let g = self.grid;
        let trunc = self.truncation_m as f64;
        let step_x =
            world_to_sensor
                .rotation
                .transform_vector(&Vector3::new(g.voxel_size, 0.0, 0.0));
        for k in region[2].clone() {
            for j in region[1].clone() {
                let Some(i0) = region[0].clone().next() else {
                    return;
                };
                let mut p = world_to_sensor * nalgebra::Point3::from(g.center(i0, j, k));
                for i in region[0].clone() {
                    let sample = match sensor.sample(&p.coords) {
                        Sample::Return {
                            measured_m,
                            depth_m,
                        } if depth_m <= max_range_m => {
                            let sdf = measured_m - depth_m;
                            (sdf > -trunc).then(|| (sdf.min(trunc), self.weight_of(sdf)))
                        }
                        Sample::NoReturn { depth_m } if no_return_is_free => {
                            (depth_m <= max_range_m).then_some((trunc, 1.0))
                        }
                        _ => None,
                    };
                    p += step_x;
                    let Some((s, w)) = sample else { continue };
                    let index = g.index(i, j, k);
                    let (before, after) = self.observe(index, s as f32, w);
                    if before != after {
                        changed(Change {
                            index,
                            before,
                            after,
                        });
                    }
                }
            }
        }
    }

    /// Marks the voxels whose centres lie within `radius_m` of `center` observed free (at least
    /// one observation, mean at the band's edge).
    pub fn seed_free(
        &mut self,
        center: &Vector3<f64>,
        radius_m: f64,
        changed: &mut impl FnMut(Change),
    ) {
        let g = self.grid;
        let (lo, hi) = (
            center - Vector3::repeat(radius_m),
            center + Vector3::repeat(radius_m),
        );
        for k in g.index_range(2, lo.z, hi.z) {
            for j in g.index_range(1, lo.y, hi.y) {
                for i in g.index_range(0, lo.x, hi.x) {
                    if (g.center(i, j, k) - center).norm() > radius_m {
                        continue;
                    }
                    let index = g.index(i, j, k);
                    let before = self.state(index);
                    self.distance_m[index] = self.truncation_m;
                    self.weight[index] = self.weight[index].max(1.0);
                    if before != VoxelState::Free {
                        changed(Change {
                            index,
                            before,
                            after: VoxelState::Free,
                        });
                    }
                }
            }
        }
    }
}

#[inline]
fn classify(distance_m: f32, weight: f32, half_voxel_m: f32) -> VoxelState {
    if weight <= 0.0 {
        VoxelState::Unknown
    } else if distance_m > half_voxel_m {
        VoxelState::Free
    } else {
        VoxelState::Occupied
    }
}

/// The index ranges of the voxels whose centres lie in the box `lo`..`hi` (widened by a voxel).
pub(crate) fn region(grid: &GridSpec, lo: &Vector3<f64>, hi: &Vector3<f64>) -> [Range<usize>; 3] {
    let h = grid.voxel_size;
    [0, 1, 2].map(|a| grid.index_range(a, lo[a] - h, hi[a] + h))
}

//! The [`Mapper`]: the TSDF, the voxel states it implies, and the collision and sight fields
//! kept up to date from them, with the blocks that changed for the planner.

use std::time::Instant;

use nalgebra::{Isometry3, Vector3};
use planner::SignedDistanceMap;

use crate::config::MapperConfig;
use crate::error::{invalid, MapperError};
use crate::esdf::{BlockSet, Blocks, DistanceField, Truncation, BLOCK_EDGE, BLOCK_VOXELS};
use crate::input::{view_bounds, Camera, DepthImage, PointBatch};
use crate::range_image::RangeImage;
use crate::tsdf::{region, Change, Tsdf, VoxelState};

/// The values of one changed block of both fields, x fastest within the block; voxels beyond
/// the grid's edge (in the partial blocks at its far faces) hold the clamped truncation.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockUpdate {
    /// Block coordinates: its first voxel is `block * BLOCK_EDGE`.
    pub block: [u32; 3],
    /// Unknown space is an obstacle here.
    pub collision: Box<[f32; BLOCK_VOXELS]>,
    /// Only what was seen occupied is an obstacle here.
    pub sight: Box<[f32; BLOCK_VOXELS]>,
}

/// What the map holds so far, for the operator and the flight report.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MapperStats {
    /// Voxels observed at least once (free or occupied).
    pub known_voxels: usize,
    pub occupied_voxels: usize,
    pub total_voxels: usize,
    /// Inputs integrated (depth images and point batches).
    pub integrations: u64,
    /// The caller's stamp of the last input integrated, ns.
    pub last_stamp_ns: Option<u64>,
    /// Compute time of the last integration (TSDF only), s.
    pub last_integration_s: f64,
    /// Compute time of the last update of the fields, s.
    pub last_field_update_s: f64,
    /// Blocks the last update of the fields changed.
    pub last_blocks_changed: usize,
    /// Blocks changed over all updates (a block changed in two updates counts twice).
    pub blocks_changed_total: u64,
}

impl MapperStats {
    /// Share of the grid that has been observed.
    pub fn coverage(&self) -> f64 {
        self.known_voxels as f64 / self.total_voxels.max(1) as f64
    }
}

/// An online map: integrate sensor inputs, read the fields or the changed blocks.
///
/// Every voxel starts unknown: the collision field is all obstacle, the sight field all free.
/// The planner's map before the first update is [`Mapper::to_planner_map`] of a new mapper.
#[derive(Debug, Clone)]
pub struct Mapper {
    config: MapperConfig,
    pub(crate) tsdf: Tsdf,
    blocks: Blocks,
    truncation: Truncation,
    /// Obstacles: occupied and unknown voxels.
    collision: DistanceField,
    /// Obstacles: occupied voxels.
    sight: DistanceField,
    /// Blocks whose values changed since the last [`Mapper::take_changed_blocks`].
    changed: BlockSet,
    stats: MapperStats,
}

impl Mapper {
    /// An all-unknown map with `config`, refused if a setting is unusable.
    pub fn new(config: MapperConfig) -> Result<Self, MapperError> {
        config.validate()?;
        let grid = config.grid;
        let blocks = Blocks::of(&grid);
        let truncation = Truncation::new(&grid, config.esdf_truncation_m);
        Ok(Self {
            tsdf: Tsdf::new(grid, config.tsdf_truncation_m, config.max_weight),
            blocks,
            truncation,
            collision: DistanceField::uniform(&grid, true, &truncation),
            sight: DistanceField::uniform(&grid, false, &truncation),
            changed: BlockSet::new(blocks.len()),
            stats: MapperStats {
                total_voxels: grid.len(),
                ..MapperStats::default()
            },
            config,
        })
    }

    pub fn config(&self) -> &MapperConfig {
        &self.config
    }

    pub fn stats(&self) -> MapperStats {
        self.stats
    }

    /// The state of voxel `(i, j, k)` (which must be in the grid).
    pub fn voxel_state(&self, voxel: [usize; 3]) -> VoxelState {
        self.tsdf
            .state(self.config.grid.index(voxel[0], voxel[1], voxel[2]))
    }

    /// The state of the voxel nearest to `p`, `None` outside the grid.
    pub fn state_at(&self, p: &Vector3<f64>) -> Option<VoxelState> {
        self.config
            .grid
            .nearest_voxel(p)
            .map(|v| self.voxel_state(v))
    }

    /// Integrates a depth image seen from `camera_to_world` (optical frame: z forward, x right,
    /// y down) and brings the fields up to date.
    pub fn integrate_depth(
        &mut self,
        stamp_ns: u64,
        image: &DepthImage,
        camera_to_world: &Isometry3<f64>,
    ) -> Result<(), MapperError> {
        self.integrate_depth_deferred(stamp_ns, image, camera_to_world)?;
        self.update_fields();
        Ok(())
    }

    /// As [`Mapper::integrate_depth`], leaving the fields to the next [`Mapper::update_fields`]
    /// (several frames that arrive together are then followed by one update).
    pub fn integrate_depth_deferred(
        &mut self,
        stamp_ns: u64,
        image: &DepthImage,
        camera_to_world: &Isometry3<f64>,
    ) -> Result<(), MapperError> {
        image.validate(camera_to_world)?;
        let started = Instant::now();
        let range = self.config.max_range_m;
        let (lo, hi) = view_bounds(image, camera_to_world, range);
        let camera = Camera {
            image,
            max_range_m: range,
        };
        self.integrate(
            started,
            stamp_ns,
            region(&self.config.grid, &lo, &hi),
            &camera_to_world.inverse(),
            &camera,
            self.config.no_return_is_free,
        );
        Ok(())
    }

    /// Integrates one LiDAR sweep (free along each beam up to the band before its return, the
    /// TSDF band around it) and brings the fields up to date. A sweep with fewer than two
    /// distinct directions within range is skipped (nothing to bin), not refused.
    pub fn integrate_points(
        &mut self,
        stamp_ns: u64,
        batch: &PointBatch,
    ) -> Result<(), MapperError> {
        self.integrate_points_deferred(stamp_ns, batch)?;
        self.update_fields();
        Ok(())
    }

    /// As [`Mapper::integrate_points`], leaving the fields to the next
    /// [`Mapper::update_fields`].
    pub fn integrate_points_deferred(
        &mut self,
        stamp_ns: u64,
        batch: &PointBatch,
    ) -> Result<(), MapperError> {
        batch.validate()?;
        let started = Instant::now();
        let range = self.config.max_range_m;
        let g = self.config.grid;
        let Some(image) =
            RangeImage::new(&batch.origin, batch.points, batch.open, range, g.voxel_size)
        else {
            return Ok(());
        };
        let (mut lo, mut hi) = (batch.origin, batch.origin);
        for p in batch.points {
            if (p - batch.origin).norm() <= range {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
        }
        for d in batch.open {
            let far = batch.origin + d.normalize() * range;
            lo = lo.inf(&far);
            hi = hi.sup(&far);
        }
        let pad = Vector3::repeat(self.config.tsdf_truncation_m);
        let reach = Vector3::repeat(range);
        let lo = (lo - pad).sup(&(batch.origin - reach));
        let hi = (hi + pad).inf(&(batch.origin + reach));
        let to_sensor = Isometry3::translation(-batch.origin.x, -batch.origin.y, -batch.origin.z);
        self.integrate(
            started,
            stamp_ns,
            region(&g, &lo, &hi),
            &to_sensor,
            &image,
            // Only the open bins (beams that saw through) answer `NoReturn`.
            true,
        );
        Ok(())
    }

    fn integrate(
        &mut self,
        started: Instant,
        stamp_ns: u64,
        region: [std::ops::Range<usize>; 3],
        world_to_sensor: &Isometry3<f64>,
        sensor: &impl crate::tsdf::Sensor,
        no_return_is_free: bool,
    ) {
        let range = self.config.max_range_m;
        let (collision, sight, stats) = (&mut self.collision, &mut self.sight, &mut self.stats);
        self.tsdf.integrate(
            region,
            world_to_sensor,
            sensor,
            range,
            no_return_is_free,
            &mut |c| record(c, collision, sight, stats),
        );
        self.stats.integrations += 1;
        self.stats.last_stamp_ns = Some(stamp_ns);
        self.stats.last_integration_s = started.elapsed().as_secs_f64();
    }

    /// Marks the sphere of `radius_m` around `center` known free (the drone knows the space it
    /// stands in at take-off) and brings the fields up to date.
    pub fn seed_free(&mut self, center: &Vector3<f64>, radius_m: f64) -> Result<(), MapperError> {
        if !center.iter().all(|v| v.is_finite()) {
            return Err(invalid("seed_free.center", "must be finite"));
        }
        if !(radius_m.is_finite() && radius_m >= 0.0) {
            return Err(invalid(
                "seed_free.radius_m",
                format!("must be a non-negative number of metres, got {radius_m}"),
            ));
        }
        let (collision, sight, stats) = (&mut self.collision, &mut self.sight, &mut self.stats);
        self.tsdf.seed_free(center, radius_m, &mut |c| {
            record(c, collision, sight, stats)
        });
        self.update_fields();
        Ok(())
    }

    /// Brings both fields up to date with the voxels whose state changed since the last update
    /// (waves from those voxels: the cost follows the voxels whose distance changes).
    pub fn update_fields(&mut self) {
        let started = Instant::now();
        let before = self.changed.list.len();
        let g = self.config.grid;
        self.collision
            .update(&g, &self.blocks, &self.truncation, &mut self.changed);
        self.sight
            .update(&g, &self.blocks, &self.truncation, &mut self.changed);
        let changed = self.changed.list.len() - before;
        self.stats.last_field_update_s = started.elapsed().as_secs_f64();
        self.stats.last_blocks_changed = changed;
        self.stats.blocks_changed_total += changed as u64;
    }

    /// Every block whose values changed since the last call, once each, in the order they first
    /// changed (brings the fields up to date first).
    pub fn take_changed_blocks(&mut self) -> Vec<BlockUpdate> {
        self.update_fields();
        let pad = self.truncation_f32();
        self.changed
            .take()
            .into_iter()
            .map(|b| {
                let c = self.blocks.coords(b);
                BlockUpdate {
                    block: c.map(|v| v as u32),
                    collision: self.block_values(&self.collision.values, c, pad),
                    sight: self.block_values(&self.sight.values, c, pad),
                }
            })
            .collect()
    }

    /// Block `block`'s current values (as of the last update of the fields), for a refresh of a
    /// block already sent; `None` outside the grid.
    pub fn block(&self, block: [u32; 3]) -> Option<BlockUpdate> {
        let g = &self.config.grid;
        let c = block.map(|v| v as usize);
        if (0..3).any(|a| c[a] * BLOCK_EDGE >= g.dims[a]) {
            return None;
        }
        let pad = self.truncation_f32();
        Some(BlockUpdate {
            block,
            collision: self.block_values(&self.collision.values, c, pad),
            sight: self.block_values(&self.sight.values, c, pad),
        })
    }

    fn truncation_f32(&self) -> f32 {
        self.config.esdf_truncation_m as f32
    }

    /// The values of block `b` of `field`, `pad` beyond the grid.
    fn block_values(&self, field: &[f32], b: [usize; 3], pad: f32) -> Box<[f32; BLOCK_VOXELS]> {
        let g = &self.config.grid;
        let mut out = Box::new([pad; BLOCK_VOXELS]);
        let lo = b.map(|v| v * BLOCK_EDGE);
        let n = (g.dims[0] - lo[0]).min(BLOCK_EDGE);
        for k in 0..BLOCK_EDGE.min(g.dims[2] - lo[2]) {
            for j in 0..BLOCK_EDGE.min(g.dims[1] - lo[1]) {
                let src = g.index(lo[0], lo[1] + j, lo[2] + k);
                let dst = BLOCK_EDGE * (j + BLOCK_EDGE * k);
                out[dst..dst + n].copy_from_slice(&field[src..src + n]);
            }
        }
        out
    }

    /// The collision field (unknown space is solid), as of the last update.
    pub fn collision_field(&self) -> SignedDistanceMap {
        self.field_map(&self.collision.values)
    }

    /// The sight field (unknown space is transparent), as of the last update.
    pub fn sight_field(&self) -> SignedDistanceMap {
        self.field_map(&self.sight.values)
    }

    /// The planner's map: the collision field carrying the sight field.
    pub fn to_planner_map(&self) -> SignedDistanceMap {
        self.collision_field().with_sight_field(self.sight_field())
    }

    fn field_map(&self, values: &[f32]) -> SignedDistanceMap {
        // The values match the grid by construction and the truncation was validated.
        SignedDistanceMap::from_values(
            self.config.grid,
            self.config.esdf_truncation_m,
            values.to_vec(),
        )
        .expect("a field of the mapper's own grid")
    }
}

/// Carries one voxel's state change into the statistics and both fields' obstacles.
fn record(
    c: Change,
    collision: &mut DistanceField,
    sight: &mut DistanceField,
    stats: &mut MapperStats,
) {
    use VoxelState::*;
    match (c.before, c.after) {
        (Unknown, _) => stats.known_voxels += 1,
        (_, Unknown) => stats.known_voxels -= 1,
        _ => {}
    }
    if c.before == Occupied {
        stats.occupied_voxels -= 1;
    }
    if c.after == Occupied {
        stats.occupied_voxels += 1;
    }
    collision.set(c.index, c.after != Free);
    sight.set(c.index, c.after == Occupied);
}

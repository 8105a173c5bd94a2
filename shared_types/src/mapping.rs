//! Online-mapping topics: what a range sensor saw (`point_scan`) and the mapper's distance-field
//! blocks for the planner (`map_update`).
//!
//! A scan carries every beam of one sweep from one origin, world frame: a return where the beam
//! hit something within `max_range_m`, or the beam's direction where it did not (space the
//! sensor saw through, free out to its range). A map update carries whole blocks of
//! [`MAP_BLOCK_EDGE`]³ voxels of the planner's grid, both fields: collision (unknown space is
//! solid) and sight (unknown space does not hide the actor), named against the grid they belong
//! to, so a planner on another grid refuses them instead of writing them in the wrong place.

use crate::message;
use crate::validate::{count, finite, in_range, Invalid, Message, MAX_LOCAL_M};
use crate::{message_common, Stamp};

/// Most beams one scan carries (a 16-beam LiDAR at 1 degree: 5,760).
pub const MAX_SCAN_POINTS: usize = 8192;
/// Voxels per edge of a map block.
pub const MAP_BLOCK_EDGE: usize = 8;
/// Voxels in a map block.
pub const MAP_BLOCK_VOXELS: usize = MAP_BLOCK_EDGE * MAP_BLOCK_EDGE * MAP_BLOCK_EDGE;
/// Most blocks one map update carries.
pub const MAX_UPDATE_BLOCKS: usize = 32;

message! {
    /// One sweep of a range sensor (LiDAR, or a depth camera's pixels), world frame.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct PointScan (version = 1, layout = 0x1a3f_ac9e_febc_4c40) {
        /// `t_origin_ns`: when the sweep was taken.
        pub stamp: Stamp => stamp,
        /// [m] the sensor's position, ENU.
        pub origin_enu_m: [f64; 3] => value,
        /// [m] returns beyond this are not returns.
        pub max_range_m: f32 => value,
        /// Number of valid beams.
        pub n: u32 => count(beam_enu_m),
        /// [m] each beam from the origin, ENU: to its return, or along its direction (any length)
        /// where it returned nothing within range.
        pub beam_enu_m: [[f32; 3]; MAX_SCAN_POINTS] =>
            zip(n as beams { enu_m = beam_enu_m, returned = returned }),
        /// 1 where the beam returned, 0 where it saw through.
        pub returned: [u8; MAX_SCAN_POINTS] => in_list(beams),
    }
}

impl Message for PointScan {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        for v in self.origin_enu_m {
            in_range("origin_enu_m", v, -MAX_LOCAL_M, MAX_LOCAL_M)?;
        }
        in_range("max_range_m", self.max_range_m as f64, 0.1, 1_000.0)?;
        count("n", self.n, MAX_SCAN_POINTS)?;
        let n = self.n as usize;
        for (b, r) in self.beam_enu_m[..n].iter().zip(&self.returned[..n]) {
            let len2: f32 = b.iter().map(|v| v * v).sum();
            if !len2.is_finite() || len2 <= 1e-12 {
                return Err(Invalid {
                    field: "beam_enu_m",
                    reason: "a beam must be a finite, non-zero vector",
                });
            }
            if *r > 1 {
                return Err(Invalid {
                    field: "returned",
                    reason: "must be 0 or 1",
                });
            }
        }
        Ok(())
    }
}

message! {
    /// Blocks of the mapper's two distance fields, for the planner to write into its map.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct MapUpdate (version = 1, layout = 0x4512_734f_a628_15cf) {
        /// `t_origin_ns`: the newest scan these blocks include.
        pub stamp: Stamp => stamp,
        /// [m] centre of voxel (0, 0, 0) of the grid the blocks belong to, ENU.
        pub grid_origin_m: [f64; 3] => value,
        /// [m] its voxel edge.
        pub voxel_size_m: f64 => value,
        /// Its voxels along x, y, z.
        pub grid_dims: [u32; 3] => named(nx, ny, nz),
        /// [m] the fields are clamped to plus or minus this.
        pub truncation_m: f32 => value,
        /// Number of valid blocks.
        pub n: u32 => count(blocks),
        /// 1 when the blocks are a refresh of ones already sent (so a planner that started late or
        /// missed a message converges), 0 when they changed.
        pub refresh: u8 => value,
        pub _pad: [u8; 3] => pad,
        /// Each block's index along x, y, z (block `b` covers voxels `8b .. 8b + 7`).
        pub blocks: [[u32; 3]; MAX_UPDATE_BLOCKS] => zip(n as blocks {
            [bx, by, bz] = blocks,
            collision_m = collision_m,
            sight_m = sight_m
        }),
        /// [m] the collision field over each block, x fastest; voxels past the grid's edge hold
        /// the truncation.
        pub collision_m: [[f32; MAP_BLOCK_VOXELS]; MAX_UPDATE_BLOCKS] => in_list(blocks),
        /// [m] the sight field, the same way.
        pub sight_m: [[f32; MAP_BLOCK_VOXELS]; MAX_UPDATE_BLOCKS] => in_list(blocks),
    }
}

impl Message for MapUpdate {
    message_common!();
    fn validate(&self) -> Result<(), Invalid> {
        for v in self.grid_origin_m {
            in_range("grid_origin_m", v, -MAX_LOCAL_M, MAX_LOCAL_M)?;
        }
        in_range("voxel_size_m", self.voxel_size_m, 1e-3, 100.0)?;
        for d in self.grid_dims {
            in_range("grid_dims", d as f64, 2.0, 1e6)?;
        }
        in_range("truncation_m", self.truncation_m as f64, 1e-3, 1e4)?;
        count("n", self.n, MAX_UPDATE_BLOCKS)?;
        if self.refresh > 1 {
            return Err(Invalid {
                field: "refresh",
                reason: "must be 0 or 1",
            });
        }
        let n = self.n as usize;
        for b in &self.blocks[..n] {
            for (k, &i) in b.iter().enumerate() {
                if i as usize * MAP_BLOCK_EDGE >= self.grid_dims[k] as usize {
                    return Err(Invalid {
                        field: "blocks",
                        reason: "a block outside the grid",
                    });
                }
            }
        }
        let t = self.truncation_m * 1.001;
        for field in [&self.collision_m[..n], &self.sight_m[..n]] {
            for v in field.iter().flatten() {
                finite("collision_m / sight_m", *v as f64)?;
                if v.abs() > t {
                    return Err(Invalid {
                        field: "collision_m / sight_m",
                        reason: "beyond the truncation",
                    });
                }
            }
        }
        Ok(())
    }
}

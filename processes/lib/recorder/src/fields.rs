//! The field table of every bus message, written once: each type lists its fields, in
//! `shared_types` order and under `shared_types` names, to a [`Visitor`]. Encoding to JSON,
//! decoding from JSON, the JSON schema and the time shift of a replay are visitors of these
//! tables (`json.rs`), so a field cannot be in one and missing from another.
//!
//! Only valid slots are visited: `n` points of a trajectory or forecast, `n` detections,
//! `n_series` latency series. Padding is never visited (it decodes as zero).

use shared_types::{
    ActorFix, ActorForecast, ActorInView, ActorSighting, BoxPx, DepthFrameHeader, Detection,
    Detections, FrameHeader, GimbalCmd, GimbalState, LatencySeries, MapUpdate, PointScan,
    SetpointSeen, Shot, ShotRequest, SimTruth, StageStats, Track, Trajectory, VehicleState,
};

/// What went wrong with one field (its path, e.g. `items[2].bbox.w`, and why).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("field '{field}': {reason}")]
pub struct FieldError {
    pub field: String,
    pub reason: String,
}

pub type Visit = Result<(), FieldError>;

/// One pass over a message's fields. Every method gets the field's value by `&mut`: an encoder
/// reads it, a decoder writes it.
pub trait Visitor {
    fn u64(&mut self, name: &'static str, v: &mut u64) -> Visit;
    fn u32(&mut self, name: &'static str, v: &mut u32) -> Visit;
    fn u8(&mut self, name: &'static str, v: &mut u8) -> Visit;
    /// A number that may be NaN ("not commanded", "unknown"), which JSON writes as `null`.
    fn f64(&mut self, name: &'static str, v: &mut f64) -> Visit;
    fn f32(&mut self, name: &'static str, v: &mut f32) -> Visit;
    /// A fixed-length vector (`[f64; 3]`, a quaternion).
    fn f64s(&mut self, name: &'static str, v: &mut [f64]) -> Visit;
    /// A fixed-length block of f32 (a map block's distances).
    fn f32s(&mut self, name: &'static str, v: &mut [f32]) -> Visit;
    /// The first `n` rows of a horizon of 3-vectors; `n` was visited before.
    fn rows3(&mut self, name: &'static str, rows: &mut [[f64; 3]], n: u32) -> Visit;
    /// The first `n` values of a horizon of scalars; `n` was visited before.
    fn rows1(&mut self, name: &'static str, rows: &mut [f64], n: u32) -> Visit;
    /// A NUL-padded text field.
    fn text(&mut self, name: &'static str, v: &mut [u8]) -> Visit;
    /// A nested structure.
    fn object(
        &mut self,
        name: &'static str,
        inner: &mut dyn FnMut(&mut dyn Visitor) -> Visit,
    ) -> Visit;
    /// A list of `count` structures (at most `capacity`), its length in the field `count_name`.
    fn list(
        &mut self,
        count_name: &'static str,
        name: &'static str,
        count: &mut u32,
        capacity: usize,
        item: &mut dyn FnMut(usize, &mut dyn Visitor) -> Visit,
    ) -> Visit;
}

/// A type whose fields a [`Visitor`] can walk. Messages leave their `stamp` out: the stamp is
/// the envelope (`seq`, `t_origin_ns`, `t_publish_ns`) that `json.rs` writes for every topic.
pub trait Fields {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit;
}

impl Fields for BoxPx {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f32("x", &mut self.x)?;
        v.f32("y", &mut self.y)?;
        v.f32("w", &mut self.w)?;
        v.f32("h", &mut self.h)
    }
}

impl Fields for Detection {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.object("bbox", &mut |v| self.bbox.fields(v))?;
        v.f32("score", &mut self.score)?;
        v.u8("class", &mut self.class)
    }
}

impl Fields for Detections {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("frame_seq", &mut self.frame_seq)?;
        let items = &mut self.items;
        v.list("n", "items", &mut self.n, items.len(), &mut |i, v| {
            items[i].fields(v)
        })
    }
}

impl Fields for Track {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("frame_seq", &mut self.frame_seq)?;
        v.object("bbox", &mut |v| self.bbox.fields(v))?;
        v.f32("err_x", &mut self.err_x)?;
        v.f32("err_y", &mut self.err_y)?;
        v.u8("status", &mut self.status)
    }
}

impl Fields for GimbalCmd {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f32("yaw_rate_rad_s", &mut self.yaw_rate_rad_s)?;
        v.f32("pitch_rate_rad_s", &mut self.pitch_rate_rad_s)?;
        v.u8("hold", &mut self.hold)
    }
}

impl Fields for ActorFix {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64("lat_deg", &mut self.lat_deg)?;
        v.f64("lon_deg", &mut self.lon_deg)?;
        v.f64("alt_m", &mut self.alt_m)?;
        v.f64s("vel_enu_m_s", &mut self.vel_enu_m_s)?;
        v.f64("h_acc_m", &mut self.h_acc_m)?;
        v.f64("v_acc_m", &mut self.v_acc_m)?;
        v.u32("t_module_ms", &mut self.t_module_ms)?;
        v.u8("source_system", &mut self.source_system)
    }
}

impl Fields for ActorForecast {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("t0_ns", &mut self.t0_ns)?;
        v.f64("dt_s", &mut self.dt_s)?;
        v.u32("n", &mut self.n)?;
        v.rows3("pos_enu_m", &mut self.pos_enu_m, self.n)?;
        v.rows3("vel_enu_m_s", &mut self.vel_enu_m_s, self.n)?;
        v.rows3("pos_var_m2", &mut self.pos_var_m2, self.n)?;
        v.u8("sources", &mut self.sources)
    }
}

impl Fields for GimbalState {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64s("q_enu_flu", &mut self.q_enu_flu)
    }
}

impl Fields for ActorSighting {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("frame_seq", &mut self.frame_seq)?;
        v.f64s("pos_enu_m", &mut self.pos_enu_m)?;
        v.rows3("cov_m2", &mut self.cov_m2, 3)?;
        v.f64("range_m", &mut self.range_m)?;
        v.u8("method", &mut self.method)
    }
}

impl Fields for ActorInView {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("frame_seq", &mut self.frame_seq)?;
        v.f64("yaw_rad", &mut self.yaw_rad)?;
        v.f64("pitch_rad", &mut self.pitch_rad)?;
        v.f64("sigma_rad", &mut self.sigma_rad)?;
        v.f64("range_m", &mut self.range_m)?;
        v.f64("forecast_age_s", &mut self.forecast_age_s)?;
        v.f32("x_px", &mut self.x_px)?;
        v.f32("y_px", &mut self.y_px)?;
        v.f32("sigma_px", &mut self.sigma_px)?;
        v.f32("height_px", &mut self.height_px)?;
        v.u8("in_image", &mut self.in_image)
    }
}

impl Fields for PointScan {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64s("origin_enu_m", &mut self.origin_enu_m)?;
        v.f32("max_range_m", &mut self.max_range_m)?;
        let (beams, returned) = (&mut self.beam_enu_m, &mut self.returned);
        v.list("n", "beams", &mut self.n, beams.len(), &mut |i, v| {
            v.f32s("enu_m", &mut beams[i])?;
            v.u8("returned", &mut returned[i])
        })
    }
}

impl Fields for MapUpdate {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64s("grid_origin_m", &mut self.grid_origin_m)?;
        v.f64("voxel_size_m", &mut self.voxel_size_m)?;
        for (name, d) in ["nx", "ny", "nz"].into_iter().zip(&mut self.grid_dims) {
            v.u32(name, d)?;
        }
        v.f32("truncation_m", &mut self.truncation_m)?;
        v.u8("refresh", &mut self.refresh)?;
        let (blocks, collision, sight) =
            (&mut self.blocks, &mut self.collision_m, &mut self.sight_m);
        v.list("n", "blocks", &mut self.n, blocks.len(), &mut |i, v| {
            for (name, b) in ["bx", "by", "bz"].into_iter().zip(&mut blocks[i]) {
                v.u32(name, b)?;
            }
            v.f32s("collision_m", &mut collision[i])?;
            v.f32s("sight_m", &mut sight[i])
        })
    }
}

impl Fields for VehicleState {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64s("pos_enu_m", &mut self.pos_enu_m)?;
        v.f64s("vel_enu_m_s", &mut self.vel_enu_m_s)?;
        v.f64s("q_enu_flu", &mut self.q_enu_flu)?;
        v.f64("yaw_enu_rad", &mut self.yaw_enu_rad)?;
        v.u8("armed", &mut self.armed)?;
        v.u8("offboard", &mut self.offboard)?;
        v.u8("landed", &mut self.landed)?;
        v.u8("attitude_known", &mut self.attitude_known)
    }
}

impl Fields for Shot {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64("distance_m", &mut self.distance_m)?;
        v.f64("phi_rel_rad", &mut self.phi_rel_rad)?;
        v.f64("theta_rel_rad", &mut self.theta_rel_rad)?;
        v.f64("sp_x", &mut self.sp_x)?;
        v.f64("sp_y", &mut self.sp_y)?;
        v.f64("rate", &mut self.rate)?;
        v.f64("transition_s", &mut self.transition_s)?;
        v.u8("motion", &mut self.motion)?;
        v.u8("actor_kind", &mut self.actor_kind)
    }
}

impl Fields for ShotRequest {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.object("shot", &mut |v| self.shot.fields(v))?;
        v.u64("request_id", &mut self.request_id)?;
        v.u8("source", &mut self.source)
    }
}

impl Fields for Trajectory {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("t_start_ns", &mut self.t_start_ns)?;
        v.f64("dt_s", &mut self.dt_s)?;
        v.u32("n", &mut self.n)?;
        v.u8("hold", &mut self.hold)?;
        v.rows3("pos_enu_m", &mut self.pos_enu_m, self.n)?;
        v.rows3("vel_enu_m_s", &mut self.vel_enu_m_s, self.n)?;
        v.rows3("acc_enu_m_s2", &mut self.acc_enu_m_s2, self.n)?;
        v.rows1("yaw_enu_rad", &mut self.yaw_enu_rad, self.n)
    }
}

impl Fields for SetpointSeen {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u64("count", &mut self.count)?;
        v.u64("rx_ns", &mut self.rx_ns)?;
        v.u32("time_boot_ms", &mut self.time_boot_ms)?;
        v.f64s("pos_enu_m", &mut self.pos_enu_m)?;
        v.f64s("vel_enu_m_s", &mut self.vel_enu_m_s)
    }
}

impl Fields for SimTruth {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.f64("t_sim_s", &mut self.t_sim_s)?;
        v.f64s("drone_pos_enu_m", &mut self.drone_pos_enu_m)?;
        v.f64s("drone_vel_enu_m_s", &mut self.drone_vel_enu_m_s)?;
        v.f64s("drone_acc_enu_m_s2", &mut self.drone_acc_enu_m_s2)?;
        v.f64s("drone_q_enu_flu", &mut self.drone_q_enu_flu)?;
        v.f64s("camera_q_enu_flu", &mut self.camera_q_enu_flu)?;
        v.f64s("actor_pos_enu_m", &mut self.actor_pos_enu_m)?;
        v.f64("actor_yaw_enu_rad", &mut self.actor_yaw_enu_rad)?;
        v.f64("actor_height_m", &mut self.actor_height_m)?;
        v.u8("actor_kind", &mut self.actor_kind)?;
        v.u8("offboard", &mut self.offboard)?;
        v.object("setpoint", &mut |v| self.setpoint.fields(v))
    }
}

impl Fields for LatencySeries {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.text("name", &mut self.name)?;
        v.u64("count", &mut self.count)?;
        v.u64("misses", &mut self.misses)?;
        v.u64("invalid", &mut self.invalid)?;
        v.u64("p50_us", &mut self.p50_us)?;
        v.u64("p90_us", &mut self.p90_us)?;
        v.u64("p99_us", &mut self.p99_us)?;
        v.u64("p999_us", &mut self.p999_us)?;
        v.u64("max_us", &mut self.max_us)
    }
}

impl Fields for StageStats {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.text("process", &mut self.process)?;
        v.u32("pid", &mut self.pid)?;
        v.f64("uptime_s", &mut self.uptime_s)?;
        let series = &mut self.series;
        v.list(
            "n_series",
            "series",
            &mut self.n_series,
            series.len(),
            &mut |i, v| series[i].fields(v),
        )?;
        v.text("status", &mut self.status)
    }
}

impl Fields for FrameHeader {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u32("width", &mut self.width)?;
        v.u32("height", &mut self.height)?;
        v.u32("stride", &mut self.stride)?;
        v.u32("pixel_format", &mut self.pixel_format)?;
        v.u64("source_index", &mut self.source_index)
    }
}

impl Fields for DepthFrameHeader {
    fn fields(&mut self, v: &mut dyn Visitor) -> Visit {
        v.u32("width", &mut self.width)?;
        v.u32("height", &mut self.height)?;
        v.u32("stride", &mut self.stride)?;
        v.u32("depth_format", &mut self.depth_format)?;
        v.u64("source_index", &mut self.source_index)?;
        v.f64("fx", &mut self.fx)?;
        v.f64("fy", &mut self.fy)?;
        v.f64("cx", &mut self.cx)?;
        v.f64("cy", &mut self.cy)?;
        v.f64("depth_unit_m", &mut self.depth_unit_m)?;
        v.f32("min_range_m", &mut self.min_range_m)?;
        v.f32("max_range_m", &mut self.max_range_m)?;
        v.f64s("mount_flu_m", &mut self.mount_flu_m)?;
        v.f64s("q_flu_optical", &mut self.q_flu_optical)
    }
}

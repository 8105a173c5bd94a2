//! cinepilot-mapper: `point_scan` (a LiDAR's sweeps, world frame) and/or `depth_frames` (a depth
//! camera's images, placed with the drone's pose from `vehicle_state` at each capture time and
//! the mount in the frame's header) in, `map_update` out. Each sweep or image is integrated into
//! the TSDF,
//! the two distance fields are brought up to date around what changed, and the changed blocks
//! go out, followed by a few blocks already sent (in turn: a planner that started late or
//! missed a message converges). The sphere around the first sweep's origin is seeded free (the
//! drone stands there). When the process stops it writes the learnt map (`surface.ply`, points
//! on the surface that the world loader reads; `map.sdf`, the planner's cache format) to
//! `output_dir`. The stage's counters (on `stats` and in the harness's `counters` line) say
//! what came in, what was refused and what the map holds.

use std::collections::HashSet;
use std::path::PathBuf;
use std::time::Instant;

use harness::counters::{Field, Mirror};
use harness::{
    Control, Counter, Cycle, Event, Exit, Input, Port, Publisher, Schedule, Setup, SliceSubscriber,
    Stage, StartError, Throttle,
};
use mapper::depth_frame::{self, PoseHistory};
use mapper::params::MapperParams;
use mapper::{BlockUpdate, Mapper, MapperStats, PointBatch};
use nalgebra::Vector3;
use shared_types::{DepthFrameHeader, MapUpdate, PointScan, VehicleState, MAX_UPDATE_BLOCKS};

fn main() {
    harness::run::<MapperStage>("mapper");
}

struct MapperStage {
    mapper: Mapper,
    params: MapperParams,
    output_dir: Option<PathBuf>,
    scans: Option<Input<PointScan>>,
    depth: Option<Port<SliceSubscriber<DepthFrameHeader>>>,
    states: Option<Input<VehicleState>>,
    poses: PoseHistory,
    /// The last depth image in metres (reused).
    depth_m: Vec<f32>,
    updates: Publisher<MapUpdate>,
    /// Every block sent so far, in the order first sent, and the next to refresh.
    sent: Vec<[u32; 3]>,
    sent_set: HashSet<[u32; 3]>,
    refresh_cursor: usize,
    /// Stamp of the last sweep or depth image integrated.
    last_scan_ns: Option<u64>,
    counters: Counters,
    /// What the map holds and how long the last integration took.
    map_state: Mirror<MapperStats>,
}

/// The mapper's gauges, from its statistics.
static MAP_STATE: [Field<MapperStats>; 5] = [
    ("known_voxels", |s| s.known_voxels as u64),
    ("occupied_voxels", |s| s.occupied_voxels as u64),
    ("coverage_permille", |s| (s.coverage() * 1e3) as u64),
    ("integration_us", |s| (s.last_integration_s * 1e6) as u64),
    ("field_update_us", |s| (s.last_field_update_s * 1e6) as u64),
];

struct Counters {
    scans: Counter,
    /// Depth images integrated.
    depth_frames: Counter,
    /// Depth images dropped: no pose of the drone at their capture time.
    no_pose: Counter,
    no_pose_log: Throttle,
    /// Sweeps that came sooner than `max_rate_hz` allows.
    skipped: Counter,
    refused: Counter,
    refused_log: Throttle,
    blocks_sent: Counter,
    refreshed: Counter,
    publish_failures: Counter,
    publish_failures_log: Throttle,
}

impl Counters {
    fn new(ctx: &mut Setup<'_>) -> Self {
        Self {
            scans: ctx.counter("scans"),
            depth_frames: ctx.counter("depth_frames"),
            no_pose: ctx.counter("no_pose"),
            no_pose_log: Throttle::default(),
            skipped: ctx.counter("skipped"),
            refused: ctx.counter("refused"),
            refused_log: Throttle::default(),
            blocks_sent: ctx.counter("blocks_sent"),
            refreshed: ctx.counter("refreshed"),
            publish_failures: ctx.counter("publish_failures"),
            publish_failures_log: Throttle::default(),
        }
    }
}

impl Stage for MapperStage {
    type Params = MapperParams;
    const SCHEDULE: Schedule = Schedule::OnData;

    fn new(params: MapperParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let config = params
            .config()
            .map_err(|e| StartError::Config(format!("mapper.params.{}: {}", e.key, e.why)))?;
        let mapper = Mapper::new(config).map_err(|e| StartError::Config(e.to_string()))?;
        let output_dir = params
            .output_dir
            .as_ref()
            .map(|d| ctx.config().dir().join(d));
        let g = config.grid;
        tracing::info!(dims = ?g.dims, voxel_m = g.voxel_size, "mapping");
        let scans = ctx.subscribe_optional()?;
        let depth = ctx.subscribe_slices_optional::<DepthFrameHeader>()?;
        let states = ctx.subscribe_optional()?;
        if scans.is_none() && depth.is_none() {
            return Err(StartError::Config(
                "mapper: declare an input of point_scan (a LiDAR) or depth_frames (a depth \
                 camera): nothing to map from"
                    .into(),
            ));
        }
        if depth.is_some() && states.is_none() {
            return Err(StartError::Config(
                "mapper: the depth_frames input needs a vehicle_state input too (the drone's \
                 pose at each image's capture time places it)"
                    .into(),
            ));
        }
        Ok(Self {
            mapper,
            output_dir,
            params,
            scans,
            depth,
            states,
            poses: PoseHistory::default(),
            depth_m: Vec::new(),
            updates: ctx.publish()?,
            sent: Vec::new(),
            sent_set: HashSet::new(),
            refresh_cursor: 0,
            last_scan_ns: None,
            counters: Counters::new(ctx),
            map_state: ctx.mirror(&MAP_STATE),
        })
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if let Some(states) = self.states.clone().filter(|s| s.has_data(event)) {
            states.take_each(|s| {
                if s.attitude_known == 1 {
                    self.poses
                        .push(s.stamp.t_origin_ns, s.pos_enu_m, s.vel_enu_m_s, s.q_enu_flu);
                }
            });
        }
        if let Some(scans) = self.scans.clone().filter(|s| s.has_data(event)) {
            // The newest sweep only: an older one that waited is superseded, and integrating a
            // backlog would only delay the map the planner needs now.
            if let Some(scan) = latest(&scans) {
                self.on_scan(&scan, cycle);
            }
        }
        if let Some(depth) = self.depth.clone().filter(|d| d.has_data(event)) {
            if let Some(frame) = depth.take_latest() {
                self.on_depth(frame.header(), frame.pixels(), cycle);
            }
        }
        self.map_state.update(&self.mapper.stats());
        Control::Continue
    }

    fn stop(&mut self, exit: Exit) {
        let c = &self.counters;
        tracing::info!(
            ?exit,
            scans = c.scans.get(),
            depth_frames = c.depth_frames.get(),
            no_pose = c.no_pose.get(),
            skipped = c.skipped.get(),
            refused = c.refused.get(),
            blocks_sent = c.blocks_sent.get(),
            "mapper stopped"
        );
        let Some(dir) = &self.output_dir else {
            return;
        };
        let written = std::fs::create_dir_all(dir)
            .map_err(|e| e.to_string())
            .and_then(|()| {
                self.mapper
                    .write_surface_ply(&dir.join("surface.ply"))
                    .map_err(|e| e.to_string())
            })
            .and_then(|()| {
                self.mapper
                    .write_cache(&dir.join("map.sdf"), mapper::CACHE_KEY)
                    .map_err(|e| e.to_string())
            });
        match written {
            Ok(()) => tracing::info!(dir = %dir.display(), "learnt map written"),
            Err(e) => tracing::error!(dir = %dir.display(), "cannot write the learnt map: {e}"),
        }
    }
}

/// The newest valid scan waiting, copied once (a scan is 100 kB).
fn latest(scans: &Input<PointScan>) -> Option<Box<PointScan>> {
    let mut out: Option<Box<PointScan>> = None;
    scans.take_each(|s| match &mut out {
        Some(b) => **b = *s,
        None => out = Some(Box::new(*s)),
    });
    out
}

impl MapperStage {
    /// Whether input stamped `t` comes too soon after the last one integrated (then counted
    /// as skipped).
    fn too_soon(&mut self, t: u64) -> bool {
        let min_gap_ns = (1e9 / self.params.max_rate_hz) as u64;
        // A little slack, so a 10 Hz sensor under a 5 Hz limit is taken every other sweep.
        let soon = self
            .last_scan_ns
            .is_some_and(|last| t.saturating_sub(last) + min_gap_ns / 10 < min_gap_ns);
        if soon {
            self.counters.skipped.incr();
        }
        soon
    }

    fn on_scan(&mut self, scan: &PointScan, cycle: &mut Cycle<'_>) {
        let t = scan.stamp.t_origin_ns;
        if self.too_soon(t) {
            return;
        }
        let first = self.last_scan_ns.replace(t).is_none();
        let origin = Vector3::from(scan.origin_enu_m);
        let n = scan.n as usize;
        let (mut points, mut open) = (Vec::with_capacity(n), Vec::new());
        for (b, &r) in scan.beam_enu_m[..n].iter().zip(&scan.returned[..n]) {
            let d = Vector3::new(b[0] as f64, b[1] as f64, b[2] as f64);
            if r == 1 {
                points.push(origin + d);
            } else {
                open.push(d);
            }
        }
        let started = Instant::now();
        if first {
            if let Err(e) = self
                .mapper
                .seed_free(&origin, self.params.seed_free_radius_m)
            {
                tracing::warn!("cannot seed the start free: {e}");
            }
        }
        let batch = PointBatch {
            origin,
            points: &points,
            open: &open,
        };
        if let Err(e) = self
            .mapper
            .integrate_points_deferred(scan.stamp.t_origin_ns, &batch)
        {
            self.refused(format_args!("scan refused: {e}"));
            return;
        }
        self.counters.scans.incr();
        self.send_changes(started, t, cycle);
    }

    /// A depth image: placed with the drone's pose at its capture time and the sensor's mount.
    fn on_depth(&mut self, h: &DepthFrameHeader, bytes: &[u8], cycle: &mut Cycle<'_>) {
        let t = h.stamp.t_origin_ns;
        if self.too_soon(t) {
            return;
        }
        let body = match self.poses.at(t) {
            Ok(p) => p,
            Err(gap) => {
                let c = &mut self.counters;
                c.no_pose.incr();
                if let Some(since_last) = c.no_pose_log.hit() {
                    let no_pose = c.no_pose.get();
                    tracing::warn!(no_pose, since_last, "depth frame dropped: {gap}");
                }
                return;
            }
        };
        let camera_to_world = body * depth_frame::sensor_in_body(h);
        let first = self.last_scan_ns.replace(t).is_none();
        let started = Instant::now();
        if first {
            let origin = camera_to_world.translation.vector;
            if let Err(e) = self
                .mapper
                .seed_free(&origin, self.params.seed_free_radius_m)
            {
                tracing::warn!("cannot seed the start free: {e}");
            }
        }
        let integrated = depth_frame::depth_image(h, bytes, &mut self.depth_m).and_then(|img| {
            self.mapper
                .integrate_depth_deferred(t, &img, &camera_to_world)
        });
        if let Err(e) = integrated {
            self.refused(format_args!("depth frame refused: {e}"));
            return;
        }
        self.counters.depth_frames.incr();
        self.send_changes(started, t, cycle);
    }

    /// Counts an input the mapper refused, and logs why (rate-limited).
    fn refused(&mut self, why: std::fmt::Arguments<'_>) {
        let c = &mut self.counters;
        c.refused.incr();
        if let Some(since_last) = c.refused_log.hit() {
            let refused = c.refused.get();
            tracing::warn!(refused, since_last, "{why}");
        }
    }

    /// Publishes the blocks the last integration changed, and a few already sent in turn.
    fn send_changes(&mut self, started: Instant, t_origin_ns: u64, cycle: &mut Cycle<'_>) {
        let changed = self.mapper.take_changed_blocks();
        cycle
            .recorder
            .series("integrate")
            .record_ns(started.elapsed().as_nanos() as u64);
        for b in &changed {
            if self.sent_set.insert(b.block) {
                self.sent.push(b.block);
            }
        }
        let refresh = self.refresh_blocks(changed.len());
        self.publish(&changed, 0, t_origin_ns);
        self.publish(&refresh, 1, t_origin_ns);
    }

    /// The next blocks in turn among those sent, not more than the refresh allowance.
    fn refresh_blocks(&mut self, just_sent: usize) -> Vec<BlockUpdate> {
        let k = self
            .params
            .refresh_blocks_per_scan
            .min(self.sent.len().saturating_sub(just_sent));
        let mut out = Vec::with_capacity(k);
        for _ in 0..k {
            self.refresh_cursor %= self.sent.len();
            if let Some(b) = self.mapper.block(self.sent[self.refresh_cursor]) {
                out.push(b);
            }
            self.refresh_cursor += 1;
        }
        self.counters.refreshed.add(out.len() as u64);
        out
    }

    fn publish(&mut self, blocks: &[BlockUpdate], refresh: u8, t_origin_ns: u64) {
        let g = self.mapper.config().grid;
        let t = self.mapper.config().esdf_truncation_m as f32;
        for chunk in blocks.chunks(MAX_UPDATE_BLOCKS) {
            let sent = self.updates.send_with(t_origin_ns, |m| {
                m.grid_origin_m = g.origin.into();
                m.voxel_size_m = g.voxel_size;
                m.grid_dims = g.dims.map(|d| d as u32);
                m.truncation_m = t;
                m.refresh = refresh;
                m.n = chunk.len() as u32;
                for (i, b) in chunk.iter().enumerate() {
                    m.blocks[i] = b.block;
                    m.collision_m[i] = *b.collision;
                    m.sight_m[i] = *b.sight;
                }
            });
            match sent {
                Ok(()) => self.counters.blocks_sent.add(chunk.len() as u64),
                Err(e) => {
                    let c = &mut self.counters;
                    c.publish_failures.incr();
                    if let Some(since_last) = c.publish_failures_log.hit() {
                        let failures = c.publish_failures.get();
                        tracing::warn!(failures, since_last, "cannot publish the map update: {e}");
                    }
                }
            }
        }
    }
}

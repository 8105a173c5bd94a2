//! cinepilot-sim: the simulated PX4-like vehicle, gimbal, actor and the actor's GPS module behind
//! a MAVLink server (the autopilot link talks to it as to a real flight controller), stepped at
//! 100 Hz against the wall clock, in the scenario's world (obstacles and terrain from the map),
//! with ground truth on `sim_truth`, a collision watch, and LiDAR sweeps on `point_scan` when
//! `lidar.enabled` and the outputs declare it. The MAVLink server's counters and the
//! collisions are the stage's counters (on `stats` and in the harness's `counters` line).

use harness::counters::{Field, Mirror};
use harness::{
    Control, Counter, Cycle, Event, Exit, Publisher, Schedule, Setup, Stage, StartError, Throttle,
};
use shared_types::{ActorKind, PointScan, SimTruth};
use sim::lidar::worker::LidarWorker;
use sim::lidar::Lidar;
use sim::mavlink_server::{MavlinkServer, ServerCounters};
use sim::modes::FlightMode;
use sim::params::SimParams;
use std::sync::Arc;
use std::time::Duration;
use world::WorldMap;

fn main() {
    harness::run::<SimStage>("sim");
}

struct SimStage {
    server: MavlinkServer,
    world: Arc<WorldMap>,
    truth: Publisher<SimTruth>,
    actor_kind: ActorKind,
    drone_radius_m: f64,
    truth_period_ns: u64,
    next_truth_ns: u64,
    colliding: bool,
    collisions: Counter,
    server_counters: Mirror<ServerCounters>,
    refusals_log: Throttle,
    lidar: Option<LidarOutput>,
}

/// The MAVLink server's counters the stage publishes.
static SERVER_COUNTERS: [Field<ServerCounters>; 9] = [
    ("rx_messages", |c| c.rx_messages),
    ("rx_malformed", |c| c.rx_malformed),
    ("rx_signing_refused", |c| c.rx_signing_refused),
    ("commands", |c| c.commands),
    ("setpoints_accepted", |c| c.setpoints_accepted),
    ("setpoints_rejected", |c| c.setpoints_rejected),
    ("gimbal_commands", |c| c.gimbal_commands),
    ("tx_messages", |c| c.tx_messages),
    ("tx_errors", |c| c.tx_errors),
];

/// The LiDAR, cast on its worker thread, and its topic, published from the loop. The worker is
/// spawned in `new`, before the real-time settings apply to the loop's thread, so it runs at
/// normal priority, below the loop.
struct LidarOutput {
    worker: LidarWorker,
    scans: Publisher<PointScan>,
    period_ns: u64,
    next_ns: u64,
    /// Sweeps published, beams in them, beams that returned.
    published: u64,
    beams: u64,
    returns: u64,
    /// Sweeps not taken because the sensor was inside an obstacle.
    buried: u64,
}

impl Stage for SimStage {
    type Params = SimParams;
    const SCHEDULE: Schedule = Schedule::Every(Duration::from_millis(10));

    fn new(mut params: SimParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let server_config = params.server_config()?;
        let config = ctx.config();
        let o = config.system.origin;
        params.world.origin = world::geodetic::Geodetic {
            lat_deg: o.lat_deg,
            lon_deg: o.lon_deg,
            alt_m: o.alt_m,
        };
        let world = match &params.map {
            Some(spec) => WorldMap::from_spec(spec, &config.source).map_err(StartError::startup)?,
            None => WorldMap::default(),
        };
        tracing::info!(
            primitives = world.primitives.len(),
            terrain = world.terrain.is_some(),
            point_clouds = world.clouds.is_some(),
            "world ready"
        );
        let world = Arc::new(world);
        let lidar = match (params.lidar.enabled, ctx.publish_optional::<PointScan>()?) {
            (true, Some(scans)) => Some(LidarOutput {
                worker: LidarWorker::spawn(Lidar::new(&params.lidar), Arc::clone(&world))
                    .map_err(StartError::startup)?,
                scans,
                period_ns: (1e9 / params.lidar.rate_hz) as u64,
                next_ns: 0,
                published: 0,
                beams: 0,
                returns: 0,
                buried: 0,
            }),
            (true, None) => {
                tracing::warn!("lidar.enabled but point_scan is not among the sim's outputs");
                None
            }
            (false, Some(_)) => {
                tracing::warn!("point_scan is declared but lidar.enabled is false: no sweeps");
                None
            }
            (false, None) => None,
        };
        let ground = Arc::clone(&world);
        let server = MavlinkServer::new(
            server_config,
            &params.world,
            Box::new(move |x, y| ground.ground(x, y)),
        )
        .map_err(StartError::startup)?;
        Ok(Self {
            server,
            world,
            truth: ctx.publish()?,
            actor_kind: actor_kind(&params),
            drone_radius_m: params.drone_radius_m,
            truth_period_ns: (1e9 / params.truth_rate_hz) as u64,
            next_truth_ns: 0,
            colliding: false,
            collisions: ctx.counter("collisions"),
            server_counters: ctx.mirror(&SERVER_COUNTERS),
            refusals_log: Throttle::default(),
            lidar,
        })
    }

    fn process(&mut self, event: Event, cycle: &mut Cycle<'_>) -> Control {
        if event != Event::Tick {
            return Control::Continue;
        }
        let now = cycle.now_ns;
        self.server.step(now as f64 * 1e-9);
        self.update_counters();
        let sim = self.server.sim();
        let v = sim.vehicle().state();
        let clearance = self.world.obstacle_distance(&v.pos_enu_m);
        let now_colliding = clearance < self.drone_radius_m;
        if now_colliding && !self.colliding {
            self.collisions.incr();
            tracing::warn!(
                collisions = self.collisions.get(),
                clearance_m = clearance,
                pos = ?v.pos_enu_m.as_slice(),
                "the drone hit an obstacle"
            );
        }
        self.colliding = now_colliding;
        if let Some(out) = self.lidar.as_mut() {
            out.sweep(&v.pos_enu_m, v.yaw_rad, now, cycle);
        }
        if now >= self.next_truth_ns {
            self.next_truth_ns = now + self.truth_period_ns;
            let a = sim.actor().state();
            let cam = sim.gimbal().camera_attitude(v.yaw_rad);
            let q = |q: &nalgebra::UnitQuaternion<f64>| [q.w, q.i, q.j, q.k];
            let kind = self.actor_kind;
            let offboard = sim.modes().armed() && sim.modes().mode() == FlightMode::Offboard;
            let setpoint = self.server.last_setpoint();
            let sent = self.truth.send_with(now, |m| {
                m.t_sim_s = sim.t_s();
                m.drone_pos_enu_m = v.pos_enu_m.into();
                m.drone_vel_enu_m_s = v.vel_enu_m_s.into();
                m.drone_acc_enu_m_s2 = v.acc_enu_m_s2.into();
                m.drone_q_enu_flu = q(&v.attitude);
                m.camera_q_enu_flu = q(&cam);
                m.actor_pos_enu_m = a.pos_enu_m.into();
                m.actor_yaw_enu_rad = a.heading_rad;
                m.actor_height_m = actor_height(kind);
                m.actor_kind = kind as u8;
                m.offboard = offboard as u8;
                m.setpoint = setpoint;
            });
            if let Err(e) = sent {
                tracing::warn!("cannot publish sim truth: {e}");
            }
        }
        Control::Continue
    }

    fn stop(&mut self, _exit: Exit) {
        let l = self.lidar.as_ref();
        tracing::info!(
            collisions = self.collisions.get(),
            lidar_scans = l.map_or(0, |l| l.published),
            lidar_beams = l.map_or(0, |l| l.beams),
            lidar_returns = l.map_or(0, |l| l.returns),
            lidar_buried = l.map_or(0, |l| l.buried),
            "sim stopped"
        );
    }
}

impl SimStage {
    /// Mirrors the server's counters into the stage's, and logs refused signatures at debug
    /// level, rate-limited.
    fn update_counters(&mut self) {
        let c = self.server.counters();
        self.server_counters.update(&c);
        if let Some(since_last) = self.refusals_log.reached(c.rx_signing_refused) {
            tracing::debug!(
                verdict = ?self.server.last_refusal(),
                refused = c.rx_signing_refused,
                since_last,
                "MAVLink frame refused for its signature"
            );
        }
    }
}

impl LidarOutput {
    /// Publishes the sweep the worker finished, if any, stamped with the loop time of its pose
    /// (the clock of `sim_truth`), its cast time into the `lidar_cast` series; then, when a
    /// sweep is due and the worker is free, hands it the drone's pose `pos_enu_m`, `yaw_rad`
    /// at `now_ns`, the time the physics was just stepped to.
    fn sweep(
        &mut self,
        pos_enu_m: &nalgebra::Vector3<f64>,
        yaw_rad: f64,
        now_ns: u64,
        cycle: &mut Cycle<'_>,
    ) {
        if let Some(done) = self.worker.poll() {
            cycle.recorder.series("lidar_cast").record_ns(done.cast_ns);
            if done.buried {
                self.buried += 1;
            } else {
                match self.scans.send_with(done.t_ns, |m| *m = *done.scan) {
                    Ok(()) => {
                        self.published += 1;
                        self.beams += done.counts.beams as u64;
                        self.returns += done.counts.returns as u64;
                    }
                    Err(e) => tracing::warn!("cannot publish a point scan: {e}"),
                }
            }
            self.worker.give_back(done.scan);
        }
        if now_ns >= self.next_ns && self.worker.request(pos_enu_m, yaw_rad, now_ns) {
            self.next_ns = now_ns + self.period_ns;
        }
    }
}

fn actor_kind(params: &SimParams) -> ActorKind {
    use sim::actor::MotionKind;
    match params.world.actor.kind {
        MotionKind::Walk | MotionKind::Run => ActorKind::Person,
        MotionKind::Bicycle => ActorKind::Bicycle,
        MotionKind::Car => ActorKind::Car,
    }
}

/// [m] a typical height of the actor, for framing and the rendered view.
fn actor_height(kind: ActorKind) -> f64 {
    match kind {
        ActorKind::Person => 1.8,
        ActorKind::Bicycle | ActorKind::Motorcycle => 1.7,
        ActorKind::Car => 1.5,
    }
}

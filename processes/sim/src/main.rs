//! cinepilot-sim: the simulated PX4-like vehicle, gimbal, actor and the actor's GPS module behind
//! a MAVLink server (the autopilot link talks to it as to a real flight controller), stepped at
//! 100 Hz against the wall clock, in the scenario's world (obstacles and terrain from the map),
//! with ground truth on `sim_truth` and a collision watch.

use cinepilot_sim::mavlink_server::MavlinkServer;
use cinepilot_sim::process::SimParams;
use harness::process::{fail, ProcessContext};
use harness::{Control, Wake};
use shared_types::{monotonic_ns, ActorKind, SimTruth};
use std::sync::Arc;
use std::time::Duration;
use world::WorldMap;

fn main() {
    let ctx = ProcessContext::init("sim");
    let mut params: SimParams = ctx.params(&ctx.config.sim.params);
    let server_config = params
        .server_config()
        .unwrap_or_else(|(key, why)| ctx.bad_param(&key, why));
    let o = ctx.config.system.origin;
    params.world.origin = world::geodetic::Geodetic {
        lat_deg: o.lat_deg,
        lon_deg: o.lon_deg,
        alt_m: o.alt_m,
    };
    let world = match &params.map {
        Some(spec) => WorldMap::from_spec(spec, &ctx.config.source).unwrap_or_else(|e| fail(e)),
        None => WorldMap::default(),
    };
    tracing::info!(
        primitives = world.primitives.len(),
        terrain = world.terrain.is_some(),
        point_clouds = world.clouds.is_some(),
        "world ready"
    );
    let world = Arc::new(world);
    let ground = Arc::clone(&world);
    let actor_kind = actor_kind(&params);
    let mut server = MavlinkServer::new(
        server_config,
        &params.world,
        Box::new(move |x, y| ground.ground(x, y)),
    )
    .unwrap_or_else(|e| fail(e));
    let truth = ctx.bus.publisher::<SimTruth>().unwrap_or_else(|e| fail(e));
    ctx.apply_rt();

    let truth_period_ns = (1e9 / params.truth_rate_hz) as u64;
    let mut next_truth_ns = 0;
    let mut colliding = false;
    let mut collisions = 0u64;
    let interval = ctx.interval().unwrap_or(Duration::from_millis(10));
    let mut lp = ctx.new_loop();
    let result = lp.run(&[], Some(interval), |wake, rec| {
        if wake != Wake::Tick {
            return Control::Continue;
        }
        let now = monotonic_ns();
        server.step(now as f64 * 1e-9);
        let sim = server.sim();
        let v = sim.vehicle().state();
        let clearance = world.obstacle_distance(&v.pos_enu_m);
        let now_colliding = clearance < params.drone_radius_m;
        if now_colliding && !colliding {
            collisions += 1;
            rec.series("collisions").misses = collisions;
            tracing::warn!(
                collisions,
                clearance_m = clearance,
                pos = ?v.pos_enu_m.as_slice(),
                "the drone hit an obstacle"
            );
        }
        colliding = now_colliding;
        if now >= next_truth_ns {
            next_truth_ns = now + truth_period_ns;
            let a = sim.actor().state();
            let cam = sim.gimbal().camera_attitude(v.yaw_rad);
            let q = |q: &nalgebra::UnitQuaternion<f64>| [q.w, q.i, q.j, q.k];
            let sent = truth.send_with(now, |m| {
                m.t_sim_s = sim.t_s();
                m.drone_pos_enu_m = v.pos_enu_m.into();
                m.drone_vel_enu_m_s = v.vel_enu_mps.into();
                m.drone_acc_enu_m_s2 = v.acc_enu_mps2.into();
                m.drone_q_enu_flu = q(&v.attitude);
                m.camera_q_enu_flu = q(&cam);
                m.actor_pos_enu_m = a.pos_enu_m.into();
                m.actor_yaw_enu_rad = a.heading_rad;
                m.actor_height_m = actor_height(actor_kind);
                m.actor_kind = actor_kind as u8;
            });
            if let Err(e) = sent {
                tracing::warn!("cannot publish sim truth: {e}");
            }
        }
        Control::Continue
    });
    if let Err(e) = result {
        fail(e)
    }
}

fn actor_kind(params: &SimParams) -> ActorKind {
    use cinepilot_sim::actor::ActorKind as Sim;
    match params.world.actor.kind {
        Sim::Walk | Sim::Run => ActorKind::Person,
        Sim::Bicycle => ActorKind::Bicycle,
        Sim::Car => ActorKind::Car,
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

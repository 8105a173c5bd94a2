//! Cost of one 100 Hz physics step: the vehicle, gimbal and actor models alone, and the whole
//! world (flight modes and GPS included). At 100 Hz a core has 10 ms per step.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use sim::actor::{Actor, ActorScript, MotionKind, Pattern};
use sim::gimbal::{Gimbal, GimbalConfig, GimbalSetpoint, YawFrame};
use sim::modes::Command;
use sim::vehicle::{Setpoint, Vehicle, VehicleConfig};
use sim::{SimConfig, SimState};

const DT: f64 = 0.01;

fn models(c: &mut Criterion) {
    let flat = |_: f64, _: f64| 0.0;
    let mut vehicle = Vehicle::new(VehicleConfig::default(), Vector3::zeros(), 0.0);
    let sp = Setpoint {
        vel_enu_m_s: Vector3::new(2.0, 1.0, 0.0),
        ..Setpoint::position(Vector3::new(50.0, 20.0, 10.0), 1.0)
    };
    let mut gimbal = Gimbal::new(GimbalConfig::default());
    gimbal.command(&GimbalSetpoint::rates(0.1, 0.2, YawFrame::Earth), 0.0);
    let script = ActorScript {
        kind: MotionKind::Run,
        pattern: Pattern::ZigZag {
            leg_s: 5.0,
            angle_deg: 30.0,
        },
        ..ActorScript::default()
    };
    let mut actor = Actor::new(script, &flat).unwrap();
    c.bench_function("vehicle_gimbal_actor_step_100hz", |b| {
        b.iter(|| {
            vehicle.step(DT, black_box(&sp), true, 0.0);
            gimbal.step(DT, vehicle.state().yaw_rad);
            actor.step(DT, &flat);
            black_box((vehicle.state().pos_enu_m, gimbal.pitch_rad(), actor.state()))
        })
    });
}

fn world(c: &mut Criterion) {
    let mut w = SimState::new(&SimConfig::default(), Box::new(|_, _| 0.0)).unwrap();
    w.command(Command::Arm);
    w.command(Command::Takeoff { altitude_m: 10.0 });
    c.bench_function("sim_state_step_100hz", |b| b.iter(|| black_box(w.step(DT))));
}

criterion_group!(benches, models, world);
criterion_main!(benches);

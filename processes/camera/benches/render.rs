//! Render time of the simulated view at 640x480 on one core, with a default-like scene: 10 trees
//! (trunk + crown), one building, the actor walking 10 m from an orbiting camera.
//!
//! `cargo bench -p cinepilot-camera --bench render` prints p50 / p99 / max over 600 frames, of
//! the wall time and of the thread's CPU time (which leaves out time the thread spent descheduled
//! on a shared machine); the target is p99 < 25 ms on one core (a 30 Hz frame period leaves the
//! rest for the copy into shared memory). Also: flat ground only, the scene on a height map, and
//! a flight over each example scenario's map (`support/scenario_flight.rs`).
//!
//! Arguments that do not start with `-` filter the cases by name (`-- car_by_a_hill`).

#[path = "support/cpu_time.rs"]
mod cpu_time;
#[path = "support/scenario_flight.rs"]
mod scenario_flight;
#[path = "../tests/support/mod.rs"]
mod support;

use camera::sim::{Renderer, Scene, SpriteSet};
use camera::{SimViewParams, VTEST_AVI};
use cpu_time::thread_cpu_ms;
use nalgebra::Vector3;
use scenario_flight::Flight;
use shared_types::{SimTruth, Stamp};
use std::sync::Arc;
use std::time::Instant;
use support::{look_at, palette, tree};
use world::geometry::{AxisAlignedBox, Primitive};

fn scene() -> Vec<Primitive> {
    let mut p = Vec::new();
    for i in 0..10 {
        let a = i as f64 * 0.628 + 0.3;
        let r = 9.0 + 3.0 * (i % 3) as f64;
        p.extend(tree(r * a.cos(), r * a.sin()));
    }
    p.push(Primitive::Box(AxisAlignedBox {
        center: Vector3::new(-25.0, 5.0, 8.0),
        half_extents: Vector3::new(6.0, 10.0, 8.0),
    }));
    p
}

/// Wall and CPU render times [ms] of 600 frames (after 60 warm-up frames) of the flight `truth`.
fn fly(r: &mut Renderer, truth: impl Fn(usize) -> SimTruth) -> (Vec<f64>, Vec<f64>) {
    let mut times = Vec::new();
    let mut cpu = Vec::new();
    for k in 0..660 {
        let truth = truth(k);
        let (started, cpu0) = (Instant::now(), thread_cpu_ms());
        r.render(&truth).unwrap();
        if k >= 60 {
            times.push(started.elapsed().as_secs_f64() * 1e3);
            cpu.push(thread_cpu_ms() - cpu0);
        }
    }
    times.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    (times, cpu)
}

/// The orbit: the camera circles the walking actor 10 m off and 4 m up.
fn orbit(r: &mut Renderer) -> (Vec<f64>, Vec<f64>) {
    fly(r, |k| {
        let t = k as f64 / 30.0;
        let actor = Vector3::new(1.4 * t - 10.0, 0.0, 0.0);
        let bearing = 0.2 * t;
        let eye = actor + Vector3::new(10.0 * bearing.cos(), 10.0 * bearing.sin(), 4.0);
        SimTruth {
            stamp: Stamp::default(),
            t_sim_s: t,
            drone_pos_enu_m: eye.into(),
            drone_vel_enu_m_s: [0.0; 3],
            drone_acc_enu_m_s2: [0.0; 3],
            drone_q_enu_flu: [1.0, 0.0, 0.0, 0.0],
            camera_q_enu_flu: look_at(eye, actor + Vector3::new(0.0, 0.0, 1.0)),
            actor_pos_enu_m: actor.into(),
            actor_yaw_enu_rad: 0.0,
            actor_height_m: 1.8,
            actor_kind: 0,
            offboard: 0,
            _pad: [0; 6],
            setpoint: Default::default(),
        }
    })
}

fn report(label: &str, (wall, cpu): &(Vec<f64>, Vec<f64>)) {
    for (kind, times) in [("wall", wall), ("cpu", cpu)] {
        let q = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
        println!(
            "{label:<44} {kind:<4} {} frames: p50 {:6.2} ms, p99 {:6.2} ms, max {:6.2} ms",
            times.len(),
            q(0.5),
            q(0.99),
            times[times.len() - 1]
        );
    }
}

/// A rolling 100 m x 100 m height map (1 m cells, up to 4 m high).
fn hills() -> world::map::heightmap::HeightMap {
    let n = 101;
    let heights = (0..n * n)
        .map(|i| {
            let (x, y) = ((i % n) as f64 - 50.0, (i / n) as f64 - 50.0);
            2.0 + 2.0 * (0.11 * x).sin() * (0.07 * y).cos() - 2.0 * (-(x * x + y * y) / 200.0).exp()
        })
        .collect();
    world::map::heightmap::HeightMap {
        origin: nalgebra::Vector2::new(-50.0, -50.0),
        cell_size: 1.0,
        rows: n,
        cols: n,
        heights,
    }
}

fn main() {
    let sprites =
        Arc::new(SpriteSet::load_or_extract(std::path::Path::new(VTEST_AVI)).expect("vtest.avi"));
    let params: SimViewParams = toml::from_str("").unwrap();
    let (w, h) = (640, 480);
    let palette = palette(&params);
    let make = |scene| {
        Renderer::new(
            w,
            h,
            params.intrinsics(w, h),
            palette,
            scene,
            Arc::clone(&sprites),
        )
        .unwrap()
    };
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let wanted = |label: &str| filters.is_empty() || filters.iter().any(|f| label.contains(f));
    let orbits = [
        (
            "640x480, 10 trees + building + actor at 10 m:",
            Scene {
                primitives: scene(),
                terrain: None,
            },
        ),
        ("640x480, flat ground + actor only:", Scene::default()),
        (
            "640x480, the same on a 101x101 height map:",
            Scene {
                primitives: scene(),
                terrain: Some(hills()),
            },
        ),
    ];
    for (label, scene) in orbits {
        if wanted(label) {
            report(label, &orbit(&mut make(scene)));
        }
    }
    for s in scenario_flight::examples() {
        // Around the actor too where a height map may be behind the shot's camera.
        let mut flights = vec![(Flight::Shot, "")];
        if s.scene.terrain.is_some() {
            flights.push((Flight::Orbit, ", orbit"));
        }
        for (flight, suffix) in flights {
            let label = format!("640x480, scenario {}{suffix}:", s.name);
            if wanted(&label) {
                let mut r = make(s.scene.clone());
                report(&label, &fly(&mut r, |k| s.truth(flight, k, look_at)));
            }
        }
    }
}

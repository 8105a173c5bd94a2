//! Replan timing percentiles and a fingerprint of the plans, for measuring the planner's speed
//! and checking that an optimisation leaves its plans as they were:
//! `cargo run --release -p cinepilot-planner --no-default-features --example replan_timing -- [REPEATS] [WORLDS]`.
//!
//! Part 1 times `REPEATS` (default 2000) full and warm replans in the benchmark's 40-sphere world
//! (the same world, scene and warm start as `benches/planner.rs`) and prints the median, p99,
//! p99.9 and maximum. Part 2 plans once cold and once warm in each of `WORLDS` (default 50)
//! random 40-sphere worlds and prints each plan's iterations, final cost and a hash of its
//! positions' bits, then the sums: two builds that print the same lines plan the same; and the
//! percentiles of the plan time across those worlds (each world's the median of 5 repeats).

#[path = "../tests/support/mod.rs"]
mod support;
#[path = "../benches/support/worlds.rs"]
mod worlds;

use std::hash::{DefaultHasher, Hash, Hasher};
use std::time::Instant;

use planner::{DroneState, PlanRequest, PlanResult, Planner, PlannerConfig};
use worlds::{scene, sphere_world};

fn percentiles(name: &str, mut times_us: Vec<f64>) {
    times_us.sort_by(f64::total_cmp);
    let at = |q: f64| times_us[((times_us.len() - 1) as f64 * q).round() as usize];
    println!(
        "{name:>12}: median {:8.1} us  p99 {:8.1} us  p99.9 {:8.1} us  max {:8.1} us  ({} runs)",
        at(0.5),
        at(0.99),
        at(0.999),
        at(1.0),
        times_us.len()
    );
}

fn fingerprint(plan: &PlanResult) -> u64 {
    let mut h = DefaultHasher::new();
    for p in &plan.trajectory.positions {
        for x in p.iter() {
            x.to_bits().hash(&mut h);
        }
    }
    h.finish()
}

fn main() {
    let mut args = std::env::args().skip(1).map(|a| {
        a.parse::<usize>().unwrap_or_else(|_| {
            eprintln!(
                "replan_timing: '{a}' is not a count (usage: replan_timing [REPEATS] [WORLDS])"
            );
            std::process::exit(2)
        })
    });
    let repeats = args.next().unwrap_or(2000);
    let worlds = args.next().unwrap_or(50);
    let (forecast, shot, drone) = scene();
    let request = support::request_at_start(drone, &forecast, &shot);
    let warm_request = |previous: &PlanResult| PlanRequest {
        t0: 0.2,
        drone: DroneState {
            position: previous.trajectory.positions[2],
            velocity: previous.trajectory.velocities[2],
        },
        ..request
    };

    let map = sphere_world(40, 40, drone.position);
    let mut planner = Planner::new(map, PlannerConfig::default()).unwrap();
    let previous = planner.plan(&request, None).unwrap();
    let next = warm_request(&previous);
    let warm = planner.plan(&next, Some(&previous.trajectory)).unwrap();
    for (name, plan) in [("full", &previous), ("warm", &warm)] {
        println!(
            "{name:>12}: iterations {} safety rounds {} stop {:?} cost {:.6e}",
            plan.iterations, plan.safety_rounds, plan.stop, plan.final_costs.total
        );
    }
    for (name, warm) in [("full", None), ("warm", Some(&previous.trajectory))] {
        let req = if warm.is_some() { &next } else { &request };
        let times = (0..repeats)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(planner.plan(req, warm).unwrap());
                t.elapsed().as_secs_f64() * 1e6
            })
            .collect();
        percentiles(name, times);
    }

    let (mut iterations, mut cost, mut hash) = (0, 0.0, 0u64);
    let (mut cold_us, mut warm_us) = (Vec::new(), Vec::new());
    // Each world's plan time is the median of a few repeats, so that the percentiles across
    // worlds are the worlds' spread and not the machine's noise.
    let median_of = |f: &mut dyn FnMut() -> f64| {
        let mut t: Vec<f64> = (0..5).map(|_| f()).collect();
        t.sort_by(f64::total_cmp);
        t[2]
    };
    for seed in 0..worlds as u64 {
        let map = sphere_world(40, 1000 + seed, drone.position);
        let mut planner = Planner::new(map.clone(), PlannerConfig::default()).unwrap();
        let cold = planner.plan(&request, None).unwrap();
        let warm = planner
            .plan(&warm_request(&cold), Some(&cold.trajectory))
            .unwrap();
        let next = warm_request(&cold);
        cold_us.push(median_of(&mut || {
            // A fresh planner, as a cold start has (no memory of earlier plans).
            let mut p = Planner::new(map.clone(), PlannerConfig::default()).unwrap();
            let t = Instant::now();
            std::hint::black_box(p.plan(&request, None).unwrap());
            t.elapsed().as_secs_f64() * 1e6
        }));
        warm_us.push(median_of(&mut || {
            let t = Instant::now();
            std::hint::black_box(planner.plan(&next, Some(&cold.trajectory)).unwrap());
            t.elapsed().as_secs_f64() * 1e6
        }));
        for (kind, plan) in [("cold", &cold), ("warm", &warm)] {
            println!(
                "world {seed:3} {kind}: iterations {:3} safety {} cost {:.12e} braking {} hash {:016x}",
                plan.iterations,
                plan.safety_rounds,
                plan.final_costs.total,
                plan.braking.is_some(),
                fingerprint(plan)
            );
            iterations += plan.iterations;
            cost += plan.final_costs.total;
            hash = hash.rotate_left(5) ^ fingerprint(plan);
        }
    }
    println!("total: iterations {iterations} cost {cost:.12e} hash {hash:016x}");
    percentiles("cold/worlds", cold_us);
    percentiles("warm/worlds", warm_us);
}

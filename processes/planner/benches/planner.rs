//! Planner benchmarks: full and warm-started replans (n = 101, 10 s, all four costs) in random
//! sphere worlds like the paper's Table 1 and over a point-cloud terrain; one evaluation of each
//! cost term; and the distance-map build (EDT) throughput.

#[path = "../tests/support/mod.rs"]
mod support;
#[path = "support/worlds.rs"]
mod worlds;

use std::hint::black_box;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Vector3;
use planner::cost::obstacle::ObstacleCost;
use planner::cost::occlusion::OcclusionCost;
use planner::cost::shot::ShotCost;
use planner::cost::smooth::SmoothCost;
use planner::cost::SpeedWeight;
use planner::{DroneState, OccupancyGrid, PlanRequest, Planner, PlannerConfig, SignedDistanceMap};
use support::world_grid;
use worlds::scene;

/// The benchmark's `count`-sphere world (seeded by its count).
fn sphere_world(count: usize) -> Arc<SignedDistanceMap> {
    worlds::sphere_world(count, count as u64, scene().2.position)
}

/// A rolling terrain sampled as a point cloud every 0.2 m, as a survey scan would give.
fn terrain_points() -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    for j in 0..200 {
        for i in 0..250 {
            let (x, y) = (-10.0 + 0.2 * i as f64, -15.0 + 0.2 * j as f64);
            let z = 1.5 * (0.15 * x).sin() * (0.2 * y).cos()
                + 4.0 * (-((x - 12.0).powi(2) + (y - 9.0).powi(2)) / 30.0).exp()
                - 1.0;
            pts.push(Vector3::new(x, y, z));
        }
    }
    pts
}

fn terrain_occupancy(voxel: f64) -> OccupancyGrid {
    let mut occ = OccupancyGrid::new(world_grid(voxel));
    occ.insert_points(&terrain_points());
    occ
}

fn replans(c: &mut Criterion) {
    let (forecast, shot, drone) = scene();
    let request = support::request_at_start(drone, &forecast, &shot);
    let mut group = c.benchmark_group("replan_full");
    let worlds: Vec<(String, Arc<SignedDistanceMap>)> = vec![
        ("spheres_1".into(), sphere_world(1)),
        ("spheres_20".into(), sphere_world(20)),
        ("spheres_40".into(), sphere_world(40)),
        (
            "point_cloud_terrain".into(),
            Arc::new(SignedDistanceMap::from_occupancy(&terrain_occupancy(0.25), 5.0).unwrap()),
        ),
    ];
    for (name, map) in &worlds {
        let mut planner = Planner::new(map.clone(), PlannerConfig::default()).unwrap();
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| black_box(planner.plan(&request, None).unwrap()))
        });
    }
    group.finish();

    let mut group = c.benchmark_group("replan_warm");
    for (name, map) in &worlds {
        let mut planner = Planner::new(map.clone(), PlannerConfig::default()).unwrap();
        let previous = planner.plan(&request, None).unwrap().trajectory;
        let next = PlanRequest {
            t0: 0.2,
            drone: DroneState {
                position: previous.positions[2],
                velocity: previous.velocities[2],
            },
            ..request
        };
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| black_box(planner.plan(&next, Some(&previous)).unwrap()))
        });
    }
    group.finish();
}

fn costs(c: &mut Criterion) {
    let map = sphere_world(40);
    let (forecast, shot, drone) = scene();
    let config = PlannerConfig::default();
    let n = config.points;
    let mut planner = Planner::new(map.clone(), config).unwrap();
    let plan = planner
        .plan(
            &PlanRequest {
                t0: 0.0,
                drone,
                actor_forecast: &forecast,
                shot: &shot,
            },
            None,
        )
        .unwrap();
    let xi: Vec<f64> = plan
        .trajectory
        .positions
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let speed = SpeedWeight {
        dt: config.dt_s,
        floor: config.speed_floor_m_s,
    };
    let smooth = SmoothCost {
        n,
        dt: config.dt_s,
        velocity_weight: config.smooth_velocity_weight,
        acceleration_weight: config.smooth_acceleration_weight,
        start_velocity: drone.velocity,
    };
    let obstacle = ObstacleCost {
        map: &map,
        epsilon: config.obstacle_epsilon_m,
        drone_radius: config.drone_radius_m,
        actor: &plan.actor_path,
        actor_radius: config.actor_radius_m,
        speed,
        point_weights: None,
    };
    let occlusion = OcclusionCost {
        map: &map,
        epsilon: config.occlusion_epsilon_m,
        actor: &plan.actor_path,
        samples: config.occlusion_samples,
        speed,
        point_weights: None,
    };
    let shot_cost = ShotCost {
        ideal: &plan.ideal_path,
    };
    let mut grad = vec![0.0; 3 * n];
    let mut group = c.benchmark_group("cost_eval_spheres_40");
    group.bench_function("smooth", |b| {
        b.iter(|| black_box(smooth.add_value_and_gradient(&xi, 1.0, &mut grad)))
    });
    group.bench_function("obstacle", |b| {
        b.iter(|| black_box(obstacle.add_value_and_gradient(&xi, 1.0, &mut grad)))
    });
    group.bench_function("occlusion", |b| {
        b.iter(|| black_box(occlusion.add_value_and_gradient(&xi, 1.0, &mut grad)))
    });
    group.bench_function("shot", |b| {
        b.iter(|| black_box(shot_cost.add_value_and_gradient(&xi, 1.0, &mut grad)))
    });
    group.finish();
}

fn map_build(c: &mut Criterion) {
    let occ = terrain_occupancy(0.2);
    let voxels = occ.grid().len() as u64;
    let mut group = c.benchmark_group("distance_map_build");
    group.sample_size(10);
    group.throughput(Throughput::Elements(voxels));
    group.bench_function(BenchmarkId::new("edt_point_cloud_terrain", voxels), |b| {
        b.iter(|| black_box(SignedDistanceMap::from_occupancy(&occ, 5.0).unwrap()))
    });
    group.finish();
}

criterion_group!(benches, replans, costs, map_build);
criterion_main!(benches);

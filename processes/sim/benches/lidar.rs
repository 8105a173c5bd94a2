//! Cost of one LiDAR sweep (16 rows x 360 beams, the default `[sim.params.lidar]`) cast in the
//! default scenario's world (`examples/walker_side_shot.toml`: a building and trees on flat
//! ground), from the drone's start and from among the trees, and over the height map of
//! `examples/car_by_a_hill.toml`, and in a room of point-cloud walls. The sim casts on its loop's thread, so a sweep must stay far
//! below the 10 ms step.

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use shared_types::{Message, PointScan};
use sim::lidar::{Lidar, LidarConfig};
use world::cloud::PointCloudObstacle;
use world::{MapSpec, WorldMap};

/// The world of the example scenario `name`.
fn scenario_world(name: &str) -> WorldMap {
    let file = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples")
        .join(name);
    let text = std::fs::read_to_string(&file).expect("the default scenario");
    let scenario: toml::Table = toml::from_str(&text).expect("scenario TOML");
    let spec: MapSpec = scenario["map"].clone().try_into().expect("its map");
    WorldMap::from_spec(&spec, &file).expect("its world")
}

/// A 20 m x 20 m room of point-cloud walls 8 m high, points 0.2 m apart (16,000 balls of
/// 0.25 m), around the origin: every beam is sphere-traced to a wall.
fn cloud_room() -> WorldMap {
    let mut points = Vec::new();
    for i in 0..100 {
        for k in 0..40 {
            let (s, z) = (-10.0 + 0.2 * i as f64, 0.2 * k as f64);
            for p in [[s, -10.0], [s, 10.0], [-10.0, s], [10.0, s]] {
                points.push(Vector3::new(p[0], p[1], z));
            }
        }
    }
    WorldMap {
        clouds: Some(Arc::new(PointCloudObstacle::new(points, 0.25))),
        ..WorldMap::default()
    }
}

fn sweep(c: &mut Criterion) {
    let default = scenario_world("walker_side_shot.toml");
    let hill = scenario_world("car_by_a_hill.toml");
    let room = cloud_room();
    let mut lidar = Lidar::new(&LidarConfig::default());
    let mut out = Box::new(PointScan::zeroed());
    for (name, world, pos) in [
        (
            "lidar_sweep_16x360_default_world_start",
            &default,
            [-20.0, 9.5, 5.0],
        ),
        (
            "lidar_sweep_16x360_default_world_trees",
            &default,
            [20.0, 8.0, 4.0],
        ),
        (
            "lidar_sweep_16x360_height_map_hill",
            &hill,
            [50.0, 25.0, 12.0],
        ),
        (
            "lidar_sweep_16x360_point_cloud_room",
            &room,
            [1.0, 2.0, 3.0],
        ),
    ] {
        let pos = Vector3::from(pos);
        c.bench_function(name, |b| {
            b.iter(|| black_box(lidar.scan_into(world, black_box(&pos), 0.3, &mut out)))
        });
    }
}

criterion_group!(benches, sweep);
criterion_main!(benches);

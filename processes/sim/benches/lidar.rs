//! Cost of one LiDAR sweep (16 rows x 360 beams, the default `[sim.params.lidar]`) cast in the
//! default scenario's world (`examples/walker_side_shot.toml`: a building and trees on flat
//! ground), from the drone's start and from among the trees, and over the height map of
//! `examples/car_by_a_hill.toml`. The sim casts on its loop's thread, so a sweep must stay far
//! below the 10 ms step.

use std::hint::black_box;
use std::path::Path;

use cinepilot_sim::lidar::{Lidar, LidarConfig};
use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::Vector3;
use shared_types::{Message, PointScan};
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

fn sweep(c: &mut Criterion) {
    let default = scenario_world("walker_side_shot.toml");
    let hill = scenario_world("car_by_a_hill.toml");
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
    ] {
        let pos = Vector3::from(pos);
        c.bench_function(name, |b| {
            b.iter(|| black_box(lidar.scan_into(world, black_box(&pos), 0.3, &mut out)))
        });
    }
}

criterion_group!(benches, sweep);
criterion_main!(benches);

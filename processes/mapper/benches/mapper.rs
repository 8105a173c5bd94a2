//! Benchmarks of the mapper's three per-frame costs on a box scene at 0.5 m voxels, 30 m range,
//! 640 x 480 depth frames: the TSDF integration of a frame (target 20 ms, one core), the update
//! of both fields after a frame in steady state (target 5 ms), and writing one frame's changed
//! blocks into a planner map (target 1 ms). And the same two costs for a LiDAR sweep (16 beams
//! x 360 azimuths, 20 m returns) from a drone flying a ring through a yard of boxes and
//! cylinders, 0.75 m between sweeps: the TSDF integration of a sweep and the update of both
//! fields after one in steady state (target 5 ms).

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use mapper::{BlockUpdate, Mapper, PointBatch};
use nalgebra::{Isometry3, Vector3};
use support::{look_at, mapper, Lidar, Pinhole, Scene};

const TARGET: Vector3<f64> = Vector3::new(0.0, 0.0, 1.5);

/// A camera 12 m from the box, 4 m up, at azimuth `deg`.
fn pose(deg: f64) -> Isometry3<f64> {
    let a = deg.to_radians();
    look_at(Vector3::new(12.0 * a.cos(), 12.0 * a.sin(), 4.0), TARGET)
}

/// The scene's mapper after a full circle of views every 10 degrees: the steady state.
fn steady_mapper(scene: &Scene, camera: &Pinhole) -> Mapper {
    let mut map = mapper([-40.0, -40.0, -2.0], [40.0, 40.0, 20.0], 0.5);
    for n in 0..36 {
        let pose = pose(10.0 * n as f64);
        let depth = camera.render(scene, &pose);
        map.integrate_depth(n, &camera.image(&depth), &pose)
            .unwrap();
        if n == 0 {
            // The first frame into an unknown map changes the most: reported, not timed.
            let s = map.stats();
            eprintln!(
                "first frame: TSDF {:.2} ms, fields {:.2} ms, {} blocks changed",
                1e3 * s.last_integration_s,
                1e3 * s.last_field_update_s,
                s.last_blocks_changed
            );
        }
    }
    map.take_changed_blocks();
    map
}

/// The LiDAR's origin on its ring (10 m radius, 3 m up) after `n` steps of 0.75 m.
fn ring_origin(n: usize) -> Vector3<f64> {
    let a = n as f64 * 0.75 / 10.0;
    Vector3::new(10.0 * a.cos(), 10.0 * a.sin(), 3.0)
}

/// Sweeps along the ring, `(origin, returns, open directions)`: one lap and a bit.
type Sweep = (Vector3<f64>, Vec<Vector3<f64>>, Vec<Vector3<f64>>);

fn sweeps(scene: &Scene, from: usize, n: usize) -> Vec<Sweep> {
    let lidar = Lidar::sixteen_beams();
    (from..from + n)
        .map(|i| {
            let o = ring_origin(i);
            let (points, open) = lidar.sweep(scene, &o);
            (o, points, open)
        })
        .collect()
}

fn integrate_sweep(map: &mut Mapper, s: &Sweep) {
    let batch = PointBatch {
        origin: s.0,
        points: &s.1,
        open: &s.2,
    };
    map.integrate_points_deferred(0, &batch).unwrap();
}

/// The yard's mapper after one lap of the ring (84 sweeps): the steady state.
fn steady_sweep_mapper(scene: &Scene) -> Mapper {
    let mut map = mapper([-40.0, -40.0, -2.0], [40.0, 40.0, 20.0], 0.5);
    let mut first_lap = Vec::new();
    for (n, s) in sweeps(scene, 0, 84).iter().enumerate() {
        integrate_sweep(&mut map, s);
        // (Taken, so that each sweep's count of changed blocks is its own.)
        map.take_changed_blocks();
        let s = map.stats();
        if n == 0 {
            eprintln!(
                "first sweep: TSDF {:.2} ms, fields {:.2} ms, {} blocks changed",
                1e3 * s.last_integration_s,
                1e3 * s.last_field_update_s,
                s.last_blocks_changed
            );
        } else {
            first_lap.push((s.last_field_update_s, s.last_blocks_changed));
        }
    }
    // Each sweep of the first lap sees some space for the first time: reported, not timed.
    first_lap.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (median, worst) = (
        first_lap[first_lap.len() / 2],
        first_lap[first_lap.len() - 1],
    );
    eprintln!(
        "fields after the other sweeps of the first lap: median {:.2} ms ({} blocks), worst {:.2} ms ({} blocks)",
        1e3 * median.0,
        median.1,
        1e3 * worst.0,
        worst.1
    );
    map
}

fn sweep_benches(c: &mut Criterion) {
    let scene = Scene::a_yard();
    let mut map = steady_sweep_mapper(&scene);
    // The second lap, continuing from the first.
    let laps = sweeps(&scene, 84, 84);
    let mut probe = map.clone();
    integrate_sweep(&mut probe, &laps[0]);
    probe.update_fields();
    eprintln!(
        "one steady-state sweep changed {} blocks",
        probe.stats().last_blocks_changed
    );
    c.bench_function("tsdf_integration_of_one_sweep_16x360", |b| {
        let mut m = map.clone();
        b.iter(|| integrate_sweep(&mut m, &laps[0]))
    });
    let mut group = c.benchmark_group("esdf");
    group.sample_size(10);
    group.bench_function("update_after_one_steady_state_sweep", |b| {
        let mut next = 0;
        b.iter_custom(|iters| {
            let mut timed = Duration::ZERO;
            for _ in 0..iters {
                integrate_sweep(&mut map, &laps[next % laps.len()]);
                next += 1;
                let started = Instant::now();
                map.update_fields();
                timed += started.elapsed();
            }
            timed
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    let scene = Scene::a_box();
    let camera = Pinhole::vga();
    let mut map = steady_mapper(&scene, &camera);
    // Frames one degree apart, continuing around the circle.
    let frames: Vec<(Isometry3<f64>, Vec<f32>)> = (0..45)
        .map(|n| {
            let pose = pose(n as f64 + 0.5);
            let depth = camera.render(&scene, &pose);
            (pose, depth)
        })
        .collect();

    let (pose0, depth0) = &frames[0];
    c.bench_function("tsdf_integration_640x480_0.5m_voxels_30m", |b| {
        let mut m = map.clone();
        b.iter(|| {
            m.integrate_depth_deferred(0, &camera.image(depth0), pose0)
                .unwrap()
        })
    });

    // The same frame as a depth camera sends it on `depth_frames` (Z16 millimetres): counts to
    // metres, then the TSDF.
    let header = shared_types::DepthFrameHeader {
        width: camera.width as u32,
        height: camera.height as u32,
        stride: 2 * camera.width as u32,
        depth_format: shared_types::DepthFormat::Z16 as u32,
        fx: camera.focal_px,
        fy: camera.focal_px,
        cx: camera.cx(),
        cy: camera.cy(),
        depth_unit_m: 0.001,
        min_range_m: 0.1,
        max_range_m: 60.0,
        q_flu_optical: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    };
    let z16: Vec<u8> = depth0
        .iter()
        .flat_map(|d| {
            let mm = if d.is_finite() {
                (d * 1000.0).round().min(65535.0)
            } else {
                0.0
            };
            (mm as u16).to_le_bytes()
        })
        .collect();
    let mut metres = Vec::new();
    c.bench_function("depth_frame_z16_640x480_to_metres", |b| {
        b.iter(|| {
            mapper::depth_frame::depth_image(&header, &z16, &mut metres)
                .unwrap()
                .width
        })
    });
    c.bench_function("depth_frame_z16_640x480_to_metres_and_tsdf", |b| {
        let mut m = map.clone();
        b.iter(|| {
            let img = mapper::depth_frame::depth_image(&header, &z16, &mut metres).unwrap();
            m.integrate_depth_deferred(0, &img, pose0).unwrap()
        })
    });

    let mut group = c.benchmark_group("esdf");
    group.sample_size(10);
    group.bench_function("update_after_one_steady_state_frame", |b| {
        let mut next = 0;
        b.iter_custom(|iters| {
            let mut timed = Duration::ZERO;
            for _ in 0..iters {
                let (pose, depth) = &frames[next % frames.len()];
                next += 1;
                map.integrate_depth_deferred(0, &camera.image(depth), pose)
                    .unwrap();
                let started = Instant::now();
                map.update_fields();
                timed += started.elapsed();
            }
            timed
        })
    });
    group.finish();

    // One frame's changed blocks: a frame from a new pose after the steady state.
    let mut fresh = steady_mapper(&scene, &camera);
    let (pose, depth) = (pose(5.0), camera.render(&scene, &pose(5.0)));
    fresh
        .integrate_depth(0, &camera.image(&depth), &pose)
        .unwrap();
    let blocks: Vec<BlockUpdate> = fresh.take_changed_blocks();
    eprintln!("one steady-state frame changed {} blocks", blocks.len());
    let mut planner_map = fresh.to_planner_map();
    c.bench_function("apply_block_of_one_frame", |b| {
        b.iter(|| {
            for u in &blocks {
                planner_map
                    .apply_block(u.block, &u.collision, Some(&u.sight))
                    .unwrap();
            }
        })
    });
}

criterion_group!(mapper_benches, benches, sweep_benches);
criterion_main!(mapper_benches);

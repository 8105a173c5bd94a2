//! The two distance fields the planner reads: updated view by view or sweep by sweep they stay
//! within a voxel of the fields of the same occupancy computed at once, with every sign exact,
//! the changed blocks rebuild the planner's map exactly, and unseen space blocks a plan without
//! hiding the actor.

mod support;

use std::f64::consts::PI;
use std::sync::Arc;

use mapper::{Mapper, MapperConfig, PointBatch, VoxelState};
use nalgebra::Vector3;
use planner::sight::line_of_sight_is_clear;
use planner::{
    actor, DroneState, OccupancyGrid, PlanRequest, Planner, PlannerConfig, Shot, ShotParams,
    ShotScale, SignedDistanceMap,
};
use support::{look_at, mapper, ring_of_views, Lidar, Pinhole, Scene};

/// The fields `from_occupancy` computes from the mapper's current voxel states: obstacles are
/// occupied and unknown voxels for collision, occupied ones for sight.
fn batch_fields(map: &Mapper) -> (SignedDistanceMap, SignedDistanceMap) {
    let g = map.config().grid;
    let (mut collision, mut sight) = (OccupancyGrid::new(g), OccupancyGrid::new(g));
    for k in 0..g.dims[2] {
        for j in 0..g.dims[1] {
            for i in 0..g.dims[0] {
                let s = map.voxel_state([i, j, k]);
                collision.occupied_mut()[g.index(i, j, k)] = s != VoxelState::Free;
                sight.occupied_mut()[g.index(i, j, k)] = s == VoxelState::Occupied;
            }
        }
    }
    let t = map.config().esdf_truncation_m;
    (
        SignedDistanceMap::from_occupancy(&collision, t).unwrap(),
        SignedDistanceMap::from_occupancy(&sight, t).unwrap(),
    )
}

fn max_difference(a: &SignedDistanceMap, b: &SignedDistanceMap) -> f32 {
    a.values()
        .iter()
        .zip(b.values())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

/// Every voxel's sign in both fields is its state's: negative exactly where collision counts
/// it an obstacle (occupied or unknown), and where sight does (occupied).
/// Both fields within `h` (one voxel) of the batch transform of the same voxels, and every
/// sign exact; `when` names the moment in the message. Returns how far off each field is (m).
fn assert_within_a_voxel_of_the_batch(map: &Mapper, h: f64, when: &str) -> (f32, f32) {
    let (collision, sight) = batch_fields(map);
    let (dc, ds) = (
        max_difference(&map.collision_field(), &collision),
        max_difference(&map.sight_field(), &sight),
    );
    assert!(
        dc <= h as f32 && ds <= h as f32,
        "{when}: collision off by {dc} m, sight by {ds} m"
    );
    assert_signs_exact(map);
    (dc, ds)
}

fn assert_signs_exact(map: &Mapper) {
    let g = map.config().grid;
    let (collision, sight) = (map.collision_field(), map.sight_field());
    for k in 0..g.dims[2] {
        for j in 0..g.dims[1] {
            for i in 0..g.dims[0] {
                let s = map.voxel_state([i, j, k]);
                let idx = g.index(i, j, k);
                assert_eq!(
                    collision.values()[idx] < 0.0,
                    s != VoxelState::Free,
                    "collision sign at {:?} ({s:?})",
                    [i, j, k]
                );
                assert_eq!(
                    sight.values()[idx] < 0.0,
                    s == VoxelState::Occupied,
                    "sight sign at {:?} ({s:?})",
                    [i, j, k]
                );
            }
        }
    }
}

#[test]
fn random_flights_of_sweeps_and_frames_keep_both_fields_within_a_voxel_of_the_batch_transform_and_their_blocks_rebuild_the_map(
) {
    let h = 0.5;
    let scene = Scene::a_yard();
    let lidar = Lidar::sixteen_beams();
    let camera = Pinhole::small();
    let mut worst = (0.0_f32, 0.0_f32);
    for seed in 0..3_u64 {
        let mut state = 0x9e37_79b9_7f4a_7c15 ^ seed;
        let mut uniform = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        // Dims off the block edge; the yard's middle, the LiDAR reaching past the grid's faces.
        let mut map = mapper([-18.0, -17.3, -1.0], [18.7, 18.0, 11.2], h);
        let mut planner_map = map.to_planner_map();
        // A drone wandering 0.5 to 1 m a step near the ring of 10 m radius, 2 to 5 m up.
        let mut a = 2.0 * PI * uniform();
        let mut z = 3.0;
        for step in 0..14 {
            a += (0.5 + 0.5 * uniform()) / 10.0;
            z = (z + uniform() - 0.5).clamp(2.0, 5.0);
            let r = 10.0 + 2.0 * (uniform() - 0.5);
            let origin = Vector3::new(r * a.cos(), r * a.sin(), z);
            if uniform() < 0.7 {
                let (points, open) = lidar.sweep(&scene, &origin);
                let batch = PointBatch {
                    origin,
                    points: &points,
                    open: &open,
                };
                map.integrate_points(step, &batch).unwrap();
            } else {
                // A frame looking at a random point of the yard, sometimes two at once.
                for _ in 0..1 + (uniform() < 0.3) as usize {
                    let target = Vector3::new(
                        24.0 * (uniform() - 0.5),
                        24.0 * (uniform() - 0.5),
                        3.0 * uniform(),
                    );
                    let pose = look_at(origin, target);
                    let depth = camera.render(&scene, &pose);
                    map.integrate_depth_deferred(step, &camera.image(&depth), &pose)
                        .unwrap();
                }
                map.update_fields();
            }
            for u in map.take_changed_blocks() {
                planner_map
                    .apply_block(u.block, &u.collision, Some(&u.sight))
                    .unwrap();
            }
            let (dc, ds) =
                assert_within_a_voxel_of_the_batch(&map, h, &format!("seed {seed} step {step}"));
            assert!(
                planner_map == map.to_planner_map(),
                "seed {seed} step {step}: the blocks sent do not rebuild the map"
            );
            worst = (worst.0.max(dc), worst.1.max(ds));
        }
    }
    eprintln!(
        "largest error: collision {} m, sight {} m (voxel {h} m)",
        worst.0, worst.1
    );
}

#[test]
fn ten_views_integrated_one_by_one_give_the_fields_of_the_final_occupancy_and_their_blocks_rebuild_the_map(
) {
    let h = 0.25;
    let scene = Scene {
        primitives: [
            Scene::a_box().primitives,
            Scene::a_sphere().primitives[1..].to_vec(),
        ]
        .concat()
        .into_iter()
        .map(|p| match p {
            world::geometry::Primitive::Sphere(mut s) => {
                s.center.x += 4.5;
                world::geometry::Primitive::Sphere(s)
            }
            other => other,
        })
        .collect(),
    };
    // Dims that are not multiples of the block edge: the far blocks are partial.
    let mut map = mapper([-9.0, -8.0, -1.0], [11.3, 8.6, 6.1], h);
    let mut planner_map = map.to_planner_map();
    let camera = Pinhole::small();
    let views = ring_of_views(Vector3::new(2.0, 0.0, 1.5), 7.5, 3.5, 0.0, 1.8 * PI, 10);
    let mut blocks_sent = 0;
    for (n, pose) in views.iter().enumerate() {
        let depth = camera.render(&scene, pose);
        map.integrate_depth(n as u64, &camera.image(&depth), pose)
            .unwrap();
        let updates = map.take_changed_blocks();
        let mut seen = std::collections::HashSet::new();
        for u in &updates {
            assert!(
                seen.insert(u.block),
                "block {:?} sent twice in one call",
                u.block
            );
            planner_map
                .apply_block(u.block, &u.collision, Some(&u.sight))
                .unwrap();
        }
        blocks_sent += updates.len();
        if n == 4 {
            // Intermediate states agree too.
            assert_within_a_voxel_of_the_batch(&map, h, "after the fifth view");
        }
    }
    assert!(blocks_sent > 0);
    // Nothing changed since the last call: nothing to send.
    assert!(map.take_changed_blocks().is_empty());

    // Within one voxel is what the planner needs (the waves' error is a fraction of one), with
    // every sign exact.
    assert_within_a_voxel_of_the_batch(&map, h, "after the views");
    // Inside the seen surfaces the field points out, and the sight field differs from the
    // collision field only where the map is unknown.
    assert!(map.sight_field().distance(&Vector3::new(-2.1, 0.0, 1.5)) < 0.0);
    assert!(
        planner_map == map.to_planner_map(),
        "blocks applied in order differ from the map"
    );
}

#[test]
fn unseen_space_blocks_a_plan_but_does_not_hide_the_actor() {
    let h = 0.5;
    let grid = planner::GridSpec::from_bounds(
        Vector3::new(-10.0, -15.0, -2.0),
        Vector3::new(40.0, 25.0, 20.0),
        h,
    )
    .unwrap();
    let shot = Shot::Static {
        params: ShotParams {
            scale: ShotScale::Fraction(0.2),
            phi_rel_rad: std::f64::consts::FRAC_PI_2,
            theta_rel_rad: 0.15,
            screen_x: 0.5,
            screen_y: 0.5,
        },
    };
    let forecast = actor::from_timed_positions(&[
        (0.0, Vector3::new(0.0, 0.0, 1.0)),
        (12.0, Vector3::new(24.0, 0.0, 1.0)),
    ]);
    let config = PlannerConfig::default();
    let start = shot
        .geometry_at(0.0, &config.framing)
        .camera_position(&forecast[0].position, 0.0);
    let drone = DroneState {
        position: start,
        velocity: Vector3::new(2.0, 0.0, 0.0),
    };
    let request = PlanRequest {
        t0: 0.0,
        drone,
        actor_forecast: &forecast,
        shot: &shot,
    };
    let plan = |map: &Mapper| {
        Planner::new(Arc::new(map.to_planner_map()), config)
            .and_then(|mut planner| planner.plan(&request, None))
            .unwrap()
    };

    // Only the sphere the drone stands in is known.
    let mut map = Mapper::new(MapperConfig::new(grid)).unwrap();
    map.seed_free(&start, 4.0).unwrap();
    let ahead = start + Vector3::new(12.0, 0.0, 0.0);
    let result = plan(&map);
    // The shot's straight line runs into unseen space: solid for collision.
    let ideal_end = *result.ideal_path.last().unwrap();
    let collision = map.collision_field();
    let deepest = (0..=100)
        .map(|s| collision.distance(&start.lerp(&ideal_end, s as f64 / 100.0)))
        .fold(f64::INFINITY, f64::min);
    assert!(
        deepest < 0.0,
        "the straight line clears unseen space by {deepest} m"
    );
    // The planner keeps the drone in the space it knows instead of following the shot.
    let farthest = result
        .trajectory
        .positions
        .iter()
        .map(|p| (p - start).norm())
        .fold(0.0, f64::max);
    assert!(
        farthest < 4.0,
        "the plan went {farthest} m into unseen space"
    );
    assert!((ideal_end - start).norm() > 15.0);
    assert!(map.collision_field().distance(&ahead) < 0.0);
    assert!(map.sight_field().distance(&ahead) > 0.0);
    let actor_later = Vector3::new(12.0, 0.0, 1.0);
    let planner_map = map.to_planner_map();
    assert!(
        line_of_sight_is_clear(&planner_map, &start, &actor_later, 0.5),
        "unknown space hid the actor"
    );

    // Once the space is known free, the same shot is flown.
    map.seed_free(&Vector3::new(15.0, 0.0, 8.0), 30.0).unwrap();
    let result = plan(&map);
    assert!(result.collision_free && result.braking.is_none());
    let end = *result.trajectory.positions.last().unwrap();
    assert!(
        (end - ideal_end).norm() < 2.0,
        "the known-free shot ends at {end:?}"
    );
    assert!(map.collision_field().distance(&ahead) > 0.0);
}

//! What the map makes of surfaces scanned by a depth camera and a LiDAR: the surface where the
//! truth is, free space in front of it, and unknown (solid for collision) wherever no view
//! reached, including behind a wall that sparse beams sampled.

mod support;

use std::f64::consts::PI;

use mapper::{PointBatch, VoxelState};
use nalgebra::Vector3;
use support::{mapper, ring_of_views, scan, Pinhole, Scene};
use world::geometry::{AxisAlignedBox, Primitive};

#[test]
fn a_box_seen_from_one_side_has_its_surface_within_a_voxel_free_space_before_it_and_unknown_inside_and_behind(
) {
    let h = 0.25;
    let scene = Scene::a_box();
    let mut map = mapper([-10.0, -10.0, -1.0], [10.0, 10.0, 6.0], h);
    // Five views from the -x side, spread over 100 degrees.
    let target = Vector3::new(0.0, 0.0, 1.5);
    let views = ring_of_views(target, 7.0, 3.0, PI - 0.9, PI + 0.9, 5);
    scan(&mut map, &scene, &Pinhole::small(), &views);

    let err = map.surface_error(|p| scene.truth(p)).unwrap();
    assert!(err.points > 500, "{err:?}");
    assert!(
        err.max_m <= h,
        "surface points off the box by up to {} m: {err:?}",
        err.max_m
    );

    // Free along the sight line from 1 m ahead of each camera up to two voxels before the box.
    for pose in &views {
        let eye = pose.translation.vector;
        let dir = (target - eye).normalize();
        for s in 10..200 {
            let p = eye + dir * (0.1 * s as f64);
            if scene.truth(&p) < 2.0 * h {
                break;
            }
            assert_eq!(
                map.state_at(&p),
                Some(VoxelState::Free),
                "{p:?} before the box"
            );
        }
    }
    let collision = map.collision_field();
    let sight = map.sight_field();
    // Deeper inside than the band, and in the shadow behind the box (+x, which no view saw):
    // unknown, solid
    // for collision, transparent for sight.
    for p in [
        [0.0, 0.0, 1.5],
        [0.5, 0.3, 1.2],
        [3.0, 0.0, 1.5],
        [2.75, 0.3, 1.0],
    ] {
        let p = Vector3::from(p);
        assert_eq!(map.state_at(&p), Some(VoxelState::Unknown), "{p:?}");
        assert!(
            collision.distance(&p) < 0.0,
            "{p:?} is not solid for collision"
        );
    }
    let behind = Vector3::new(3.0, 0.0, 1.5);
    assert!(
        sight.distance(&behind) > 0.0,
        "unknown space hides the actor"
    );
    // The seen faces are occupied, and the stats say so.
    assert_eq!(
        map.state_at(&Vector3::new(-2.0, 0.0, 1.5)),
        Some(VoxelState::Occupied)
    );
    let stats = map.stats();
    assert!(stats.occupied_voxels > 0 && stats.known_voxels > stats.occupied_voxels);
    assert_eq!(stats.integrations, 5);
}

#[test]
fn a_sphere_seen_from_all_around_has_its_surface_within_a_voxel_and_most_of_it_covered() {
    let h = 0.25;
    let scene = Scene::a_sphere();
    let mut map = mapper([-8.0, -8.0, -1.0], [8.0, 8.0, 7.0], h);
    let target = Vector3::new(0.0, 0.0, 2.5);
    let mut views = ring_of_views(target, 6.0, 2.5, 0.0, 2.0 * PI * 7.0 / 8.0, 8);
    views.extend(ring_of_views(
        target,
        5.0,
        6.0,
        0.3,
        0.3 + 2.0 * PI * 2.0 / 3.0,
        3,
    ));
    scan(&mut map, &scene, &Pinhole::small(), &views);
    let err = map.surface_error(|p| scene.truth(p)).unwrap();
    assert!(err.max_m <= h, "{err:?}");
    assert!(err.median_m <= 0.25 * h, "{err:?}");
    let sphere = &scene.primitives[1];
    let coverage = map.coverage(|p| sphere.signed_distance(p), h);
    assert!(
        coverage > 0.8,
        "only {coverage} of the sphere's voxels observed"
    );
    // The sphere's core stays unknown.
    assert_eq!(map.state_at(&target), Some(VoxelState::Unknown));
}

#[test]
fn a_lidar_ring_of_a_wall_at_20_m_leaves_no_free_voxel_behind_it() {
    let h = 0.5;
    let wall = Scene {
        primitives: vec![Primitive::Box(AxisAlignedBox {
            center: Vector3::new(20.5, 0.0, 3.0),
            half_extents: Vector3::new(0.5, 12.0, 3.0),
        })],
    };
    let origin = Vector3::new(0.0, 0.0, 2.0);
    for spacing_deg in [1.0_f64, 2.0] {
        let mut map = mapper([-2.0, -16.0, -1.0], [26.0, 16.0, 8.0], h);
        let step = spacing_deg.to_radians();
        let mut points = Vec::new();
        for e in -4..=4 {
            for a in -18..=18 {
                let (el, az) = (e as f64 * step, a as f64 * step);
                let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                if let Some(t) = wall.cast(&origin, &dir) {
                    points.push(origin + dir * t);
                }
            }
        }
        let batch = PointBatch {
            origin,
            points: &points,
            open: &[],
        };
        map.integrate_points(0, &batch).unwrap();
        let g = map.config().grid;
        let (mut free_before, mut free_behind) = (0, 0);
        for k in 0..g.dims[2] {
            for j in 0..g.dims[1] {
                for i in 0..g.dims[0] {
                    if map.voxel_state([i, j, k]) != VoxelState::Free {
                        continue;
                    }
                    let x = g.center(i, j, k).x;
                    if x >= 20.0 + 0.5 * h {
                        free_behind += 1;
                    } else if x < 19.0 {
                        free_before += 1;
                    }
                }
            }
        }
        assert_eq!(
            free_behind, 0,
            "{spacing_deg} deg beams: free voxels behind the wall"
        );
        assert!(
            free_before > 1000,
            "{spacing_deg} deg beams: {free_before} free"
        );
        assert_eq!(
            map.state_at(&Vector3::new(20.0, 0.0, 2.0)),
            Some(VoxelState::Occupied)
        );
    }
}

#[test]
fn a_lidar_sweep_frees_the_sky_it_saw_through_and_leaves_what_it_never_sampled_unknown() {
    let h = 0.5;
    // A fan of beams from -10 to +20 degrees, all round; the ground is far below the range.
    let origin = Vector3::new(0.0, 0.0, 40.0);
    let mut map = mapper([-12.0, -12.0, 30.0], [12.0, 12.0, 52.0], h);
    let mut open = Vec::new();
    for e in -10..=20 {
        for a in 0..360 {
            let (el, az) = ((e as f64).to_radians(), (a as f64).to_radians());
            open.push(Vector3::new(
                el.cos() * az.cos(),
                el.cos() * az.sin(),
                el.sin(),
            ));
        }
    }
    let batch = PointBatch {
        origin,
        points: &[],
        open: &open,
    };
    map.integrate_points(0, &batch).unwrap();
    // Within the fan, 8 m out: free. Straight above and below (outside the fan): unknown.
    for p in [
        Vector3::new(8.0, 0.0, 41.0),
        Vector3::new(-6.0, -5.0, 39.5),
        Vector3::new(0.0, 8.0, 43.0),
    ] {
        assert_eq!(map.state_at(&p), Some(VoxelState::Free), "{p:?}");
    }
    for p in [Vector3::new(0.0, 0.0, 48.0), Vector3::new(0.5, 0.0, 33.0)] {
        assert_eq!(map.state_at(&p), Some(VoxelState::Unknown), "{p:?}");
    }
    let field = map.collision_field();
    assert!(field.distance(&Vector3::new(8.0, 0.0, 41.0)) > 0.0);
    assert!(field.distance(&Vector3::new(0.0, 0.0, 48.0)) < 0.0);
}

#[test]
fn a_view_of_the_empty_sky_is_free_only_when_no_return_is_said_to_be_free() {
    let grid = mapper::GridSpec::from_bounds(
        Vector3::new(-5.0, -5.0, 0.0),
        Vector3::new(45.0, 5.0, 10.0),
        0.5,
    )
    .unwrap();
    let camera = Pinhole::small();
    let sky = vec![0.0_f32; camera.width * camera.height];
    let pose = support::look_at(Vector3::new(0.0, 0.0, 5.0), Vector3::new(10.0, 0.0, 5.0));
    let ahead = Vector3::new(20.0, 0.0, 5.0);
    let beyond_range = Vector3::new(40.0, 0.0, 5.0);
    for no_return_is_free in [false, true] {
        let config = mapper::MapperConfig {
            no_return_is_free,
            ..mapper::MapperConfig::new(grid)
        };
        let mut map = mapper::Mapper::new(config).unwrap();
        map.integrate_depth(0, &camera.image(&sky), &pose).unwrap();
        let expected = if no_return_is_free {
            VoxelState::Free
        } else {
            VoxelState::Unknown
        };
        assert_eq!(map.state_at(&ahead), Some(expected));
        assert_eq!(map.state_at(&beyond_range), Some(VoxelState::Unknown));
        assert_eq!(
            map.collision_field().distance(&ahead) > 0.0,
            no_return_is_free
        );
    }
}

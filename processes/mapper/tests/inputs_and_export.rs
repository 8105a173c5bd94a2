//! The mapper's edges: inputs it cannot use are refused with the field named (never a panic),
//! and what a flight leaves behind (the surface as PLY, the map as a planner cache) reads back
//! as the map it was.

mod support;

use std::f64::consts::PI;

use mapper::{DepthImage, Mapper, MapperConfig, MapperError, PointBatch};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use planner::map::cache::{self, CacheOutcome};
use support::{mapper, ring_of_views, scan, Pinhole, Scene};

fn field_of(result: Result<(), MapperError>) -> String {
    match result {
        Err(MapperError::Invalid { field, .. }) => field,
        other => panic!("expected a refused field, got {other:?}"),
    }
}

#[test]
fn bad_inputs_are_refused_with_the_field_named() {
    let mut map = mapper([-2.0, -2.0, -2.0], [2.0, 2.0, 2.0], 0.25);
    let depth = vec![1.0_f32; 4 * 3];
    let good = DepthImage {
        width: 4,
        height: 3,
        fx: 2.0,
        fy: 2.0,
        cx: 1.5,
        cy: 1.0,
        depth_m: &depth,
    };
    let pose = Isometry3::identity();
    let cases: Vec<(DepthImage, Isometry3<f64>, &str)> = vec![
        (DepthImage { fx: 0.0, ..good }, pose, "depth.fx"),
        (
            DepthImage {
                fy: f64::NAN,
                ..good
            },
            pose,
            "depth.fy",
        ),
        (
            DepthImage {
                cx: f64::INFINITY,
                ..good
            },
            pose,
            "depth.cx",
        ),
        (DepthImage { width: 5, ..good }, pose, "depth.depth_m"),
        (DepthImage { height: 0, ..good }, pose, "depth.width"),
        (
            good,
            Isometry3::from_parts(
                Translation3::new(0.0, f64::NAN, 0.0),
                UnitQuaternion::identity(),
            ),
            "pose.translation",
        ),
        (
            good,
            Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::new_unchecked(Quaternion::new(f64::NAN, 0.0, 0.0, 0.0)),
            ),
            "pose.rotation",
        ),
    ];
    for (image, pose, field) in cases {
        assert_eq!(field_of(map.integrate_depth(0, &image, &pose)), field);
    }
    // Depth values with no return (0, NaN, inf) are not errors.
    let holes = [0.0, f32::NAN, f32::INFINITY, -1.0].repeat(3);
    let image = DepthImage {
        depth_m: &holes,
        ..good
    };
    map.integrate_depth(0, &image, &pose).unwrap();

    let points = vec![Vector3::new(1.0, 0.0, 0.0); 3]
        .into_iter()
        .chain([Vector3::new(1.0, f64::NAN, 0.0)])
        .collect::<Vec<_>>();
    let batch = PointBatch {
        origin: Vector3::zeros(),
        points: &points,
        open: &[],
    };
    assert_eq!(
        field_of(map.integrate_points(0, &batch)),
        "points.points[3]"
    );
    let batch = PointBatch {
        origin: Vector3::new(f64::INFINITY, 0.0, 0.0),
        points: &points[..3],
        open: &[],
    };
    assert_eq!(field_of(map.integrate_points(0, &batch)), "points.origin");
    assert_eq!(
        field_of(map.seed_free(&Vector3::zeros(), f64::NAN)),
        "seed_free.radius_m"
    );
    assert_eq!(map.stats().integrations, 1);

    let grid = map.config().grid;
    for (config, field) in [
        (
            MapperConfig {
                max_range_m: 0.0,
                ..MapperConfig::new(grid)
            },
            "config.max_range_m",
        ),
        (
            MapperConfig {
                tsdf_truncation_m: 0.01,
                ..MapperConfig::new(grid)
            },
            "config.tsdf_truncation_m",
        ),
        (
            MapperConfig {
                esdf_truncation_m: f64::NAN,
                ..MapperConfig::new(grid)
            },
            "config.esdf_truncation_m",
        ),
    ] {
        assert_eq!(field_of(Mapper::new(config).map(|_| ())), field);
    }
}

/// A sphere mapped from all around.
fn mapped_sphere() -> (Mapper, Scene) {
    let scene = Scene::a_sphere();
    let mut map = mapper([-6.0, -6.0, -1.0], [6.0, 6.0, 6.0], 0.25);
    let views = ring_of_views(Vector3::new(0.0, 0.0, 2.5), 6.0, 3.0, 0.0, 1.75 * PI, 8);
    scan(&mut map, &scene, &Pinhole::small(), &views);
    (map, scene)
}

#[test]
fn the_surface_written_as_ply_reads_back_with_the_world_loader() {
    let (map, scene) = mapped_sphere();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("surface.ply");
    map.write_surface_ply(&path).unwrap();
    let read = world::map::load_point_cloud(&path).unwrap();
    let points = map.surface_points();
    assert!(points.len() > 1000);
    assert_eq!(read, points);
    let worst = read
        .iter()
        .map(|p| scene.truth(p).abs())
        .fold(0.0, f64::max);
    assert!(worst <= 0.25, "a surface point is {worst} m off");
}

#[test]
fn the_map_written_as_a_cache_loads_as_the_planner_map_next_time() {
    let (map, _) = mapped_sphere();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("learnt.sdf");
    let key = cache::source_key(&[b"flight 1"]);
    map.write_cache(&path, key).unwrap();
    let (read, outcome) =
        cache::load_or_build(&path, key, || panic!("the learnt map was not read")).unwrap();
    assert_eq!(outcome, CacheOutcome::Hit);
    assert!(read == map.to_planner_map());
    assert!(read.has_sight_field());
}

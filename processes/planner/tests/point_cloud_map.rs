//! A point cloud read by the world's loaders becomes the planner's distance map through the exact
//! distance transform (the loaders themselves are tested in `processes/lib/world/tests/loaders.rs`).

use std::path::Path;

use nalgebra::Vector3;
use planner::{GridSpec, OccupancyGrid, SignedDistanceMap};
use world::map::load_point_cloud;

#[test]
fn point_cloud_terrain_becomes_a_distance_map_through_the_edt() {
    let points = load_point_cloud(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../lib/world/tests/data/terrain_binary.ply"),
    )
    .unwrap();
    let grid = GridSpec::from_bounds(
        Vector3::new(-4.0, -3.0, -1.0),
        Vector3::new(4.0, 3.0, 4.0),
        0.1,
    )
    .unwrap();
    let mut occ = OccupancyGrid::new(grid);
    assert_eq!(occ.insert_points(&points), 0);
    let map = SignedDistanceMap::from_occupancy(&occ, 2.0).unwrap();
    for p in &points {
        assert!(
            map.distance(p) <= 0.05 + 1e-6,
            "surface point {p:?} at {}",
            map.distance(p)
        );
    }
    let above = points[50] + Vector3::new(0.0, 0.0, 1.0);
    assert!(
        (map.distance(&above) - 1.0).abs() < 0.2,
        "{}",
        map.distance(&above)
    );
}

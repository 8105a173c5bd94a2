//! Lines of sight through the distance map, for every kind of map (primitives, point clouds,
//! terrain): a camera sees the actor when the segment between them never enters an obstacle.
//! The exact primitives have their own exact test (`world::geometry::segment_is_clear`); clouds
//! and terrain exist only as the map, so the segment is marched through it (its sight field:
//! unknown space does not hide the actor).

use nalgebra::Vector3;

use crate::sdf::SignedDistanceMap;

/// Whether the segment from `camera` to `actor` stays outside every obstacle of `map` until it
/// reaches the actor's own sphere of `actor_radius_m` (the actor stands on the ground; a sight
/// line grazing the ground at its feet still sees the actor's body).
///
/// Marched from the camera in steps of the distance found, less half a voxel (the interpolated
/// field's error), and never shorter than half a voxel.
pub fn line_of_sight_is_clear(
    map: &SignedDistanceMap,
    camera: &Vector3<f64>,
    actor: &Vector3<f64>,
    actor_radius_m: f64,
) -> bool {
    let map = map.sight();
    let h = map.grid().voxel_size;
    let along = actor - camera;
    let length = along.norm();
    if !length.is_finite() {
        return false;
    }
    let end = length - actor_radius_m.max(h);
    let dir = along / length;
    let mut t = 0.0;
    while t < end {
        let d = map.distance(&(camera + dir * t));
        if d < 0.0 {
            return false;
        }
        t += (d - 0.5 * h).max(0.5 * h);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use crate::occupancy::OccupancyGrid;

    #[test]
    fn a_thin_wall_blocks_the_sight_line_and_the_ground_under_the_actor_does_not() {
        let grid = GridSpec::from_bounds(
            Vector3::new(-10.0, -10.0, -2.0),
            Vector3::new(10.0, 10.0, 10.0),
            0.25,
        )
        .unwrap();
        let mut occ = OccupancyGrid::new(grid);
        // The ground (z <= 0) and a wall one voxel thick at x = 3.
        occ.mark_where(|c| c.z <= 0.0 || ((c.x - 3.0).abs() < 0.1 && c.z < 4.0));
        let map = SignedDistanceMap::from_occupancy(&occ, 3.0).unwrap();
        let actor = Vector3::new(6.0, 0.0, 0.0);
        assert!(!line_of_sight_is_clear(
            &map,
            &Vector3::new(-4.0, 0.0, 2.0),
            &actor,
            1.0
        ));
        assert!(line_of_sight_is_clear(
            &map,
            &Vector3::new(6.0, -8.0, 3.0),
            &actor,
            1.0
        ));
        assert!(line_of_sight_is_clear(
            &map,
            &Vector3::new(0.0, 0.0, 9.5),
            &actor,
            1.0
        ));
        // Under the ground nothing is seen.
        assert!(!line_of_sight_is_clear(
            &map,
            &Vector3::new(6.0, -8.0, -1.5),
            &actor,
            1.0
        ));
    }
}

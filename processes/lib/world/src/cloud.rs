//! A point cloud as an obstacle in the exact world: every point is a ball of a fixed radius (half
//! the map's voxel size, the size the planner's voxel map gives it), and the distance to the cloud
//! is the distance to the nearest point minus that radius, found in a k-d tree. A cloud has no
//! surface of its own, so this is the world's honest approximation of one, independent of the
//! planner's distance transform (which the simulator's scoring must not share).

use nalgebra::Vector3;

/// The points of a cloud, ordered as an implicit k-d tree: each slice's middle element splits it
/// on the axis of its depth (x, y, z, x, ...), smaller coordinates before it, larger after.
#[derive(Debug, Clone)]
pub struct PointCloudObstacle {
    tree: Vec<Vector3<f64>>,
    radius_m: f64,
}

impl PointCloudObstacle {
    /// The cloud of `points`, each a ball of `radius_m`.
    pub fn new(mut points: Vec<Vector3<f64>>, radius_m: f64) -> Self {
        build(&mut points, 0);
        Self {
            tree: points,
            radius_m,
        }
    }

    /// Distance from `p` to the nearest ball's surface, negative inside one, m. Infinity for an
    /// empty cloud.
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        let mut best_sq = f64::INFINITY;
        nearest(&self.tree, 0, p, -1.0, &mut best_sq);
        best_sq.sqrt() - self.radius_m
    }

    /// The cloud's typical point spacing: the median distance from a point to its nearest
    /// other point (duplicates ignored), over up to `samples` points spread through the cloud.
    /// `None` with fewer than two distinct points.
    pub fn median_spacing(&self, samples: usize) -> Option<f64> {
        let stride = (self.tree.len() / samples.max(1)).max(1);
        let mut d: Vec<f64> = self
            .tree
            .iter()
            .step_by(stride)
            .filter_map(|p| {
                let mut best_sq = f64::INFINITY;
                nearest(&self.tree, 0, p, 0.0, &mut best_sq);
                best_sq.is_finite().then(|| best_sq.sqrt())
            })
            .collect();
        if d.is_empty() {
            return None;
        }
        let mid = d.len() / 2;
        Some(*d.select_nth_unstable_by(mid, f64::total_cmp).1)
    }
}

fn build(points: &mut [Vector3<f64>], depth: usize) {
    if points.len() <= 1 {
        return;
    }
    let axis = depth % 3;
    let mid = points.len() / 2;
    points.select_nth_unstable_by(mid, |a, b| a[axis].total_cmp(&b[axis]));
    let (left, right) = points.split_at_mut(mid);
    build(left, depth + 1);
    build(&mut right[1..], depth + 1);
}

/// The squared distance from `p` to its nearest point farther than `floor_sq` (squared), into
/// `best_sq`.
fn nearest(
    tree: &[Vector3<f64>],
    depth: usize,
    p: &Vector3<f64>,
    floor_sq: f64,
    best_sq: &mut f64,
) {
    if tree.is_empty() {
        return;
    }
    let mid = tree.len() / 2;
    let split = &tree[mid];
    let d_sq = (p - split).norm_squared();
    if d_sq > floor_sq {
        *best_sq = best_sq.min(d_sq);
    }
    let axis = depth % 3;
    let offset = p[axis] - split[axis];
    let (near, far) = if offset < 0.0 {
        (&tree[..mid], &tree[mid + 1..])
    } else {
        (&tree[mid + 1..], &tree[..mid])
    };
    nearest(near, depth + 1, p, floor_sq, best_sq);
    if offset * offset < *best_sq {
        nearest(far, depth + 1, p, floor_sq, best_sq);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_ball_distance_matches_a_brute_force_search() {
        // Additive-recurrence (quasi-random) points filling a 20 m cube, and queries around it.
        let spread = |i: usize, step: [f64; 3], size: f64| {
            Vector3::from_fn(|k, _| ((i as f64 * step[k]).fract() - 0.5) * size)
        };
        let points: Vec<Vector3<f64>> = (0..500)
            .map(|i| spread(i, [0.754_877_67, 0.569_840_29, 0.429_961_58], 20.0))
            .collect();
        let cloud = PointCloudObstacle::new(points.clone(), 0.05);
        for i in 0..300 {
            let p = spread(i, [0.381_966_01, 0.723_606_80, 0.236_067_98], 30.0);
            let brute = points
                .iter()
                .map(|q| (p - q).norm())
                .fold(f64::INFINITY, f64::min)
                - 0.05;
            assert!((cloud.distance(&p) - brute).abs() < 1e-12);
        }
        assert!(
            cloud.distance(&points[7]) < 0.0,
            "a point is inside its ball"
        );
        assert_eq!(
            PointCloudObstacle::new(Vec::new(), 0.05).distance(&Vector3::zeros()),
            f64::INFINITY
        );
    }
}

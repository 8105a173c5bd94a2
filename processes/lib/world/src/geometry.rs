//! Exact geometry of obstacle primitives, independent of any voxel map.
//!
//! The planner's voxel map (its `sdf` module) is what its optimiser reads; this module is the ground truth the
//! evaluation (actor visibility along a trajectory) and the simulator (collision scoring) check
//! plans against, so it must not share the map's discretisation error.
//!
//! Every primitive is convex, so its signed distance is a convex function of position and its
//! restriction to a segment is a convex function of the segment parameter: the segment clearance
//! is found by golden-section search to [`CLEARANCE_TOLERANCE_M`], while intersection tests are
//! closed-form.

use nalgebra::{UnitQuaternion, Vector2, Vector3};

/// Parameter tolerance of the golden-section search in [`Primitive::segment_clearance`], in
/// metres along the segment.
pub const CLEARANCE_TOLERANCE_M: f64 = 1e-9;

/// A ball.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    /// Centre, m (ENU).
    pub center: Vector3<f64>,
    /// Radius, m.
    pub radius: f64,
}

/// A box aligned with the map axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisAlignedBox {
    /// Centre, m.
    pub center: Vector3<f64>,
    /// Half the edge lengths along x, y, z, m.
    pub half_extents: Vector3<f64>,
}

/// A box rotated about its centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientedBox {
    /// Centre, m.
    pub center: Vector3<f64>,
    /// Half the edge lengths along the box's own axes, m.
    pub half_extents: Vector3<f64>,
    /// Rotation from the box frame to the world frame.
    pub rotation: UnitQuaternion<f64>,
}

/// A cylinder with a vertical axis (trees, poles, towers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VerticalCylinder {
    /// Axis position in the horizontal plane, m.
    pub center_xy: Vector2<f64>,
    /// Radius, m.
    pub radius: f64,
    /// Bottom face height, m.
    pub z_min: f64,
    /// Top face height, m.
    pub z_max: f64,
}

/// One convex obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Primitive {
    Sphere(Sphere),
    Box(AxisAlignedBox),
    OrientedBox(OrientedBox),
    Cylinder(VerticalCylinder),
}

/// Signed distance of a box centred at the origin: negative inside.
fn box_signed_distance(local: Vector3<f64>, half: Vector3<f64>) -> f64 {
    let q = local.abs() - half;
    let outside = q.sup(&Vector3::zeros()).norm();
    let inside = q.max().min(0.0);
    outside + inside
}

/// Clips the segment `a + s (b - a)`, s in [0, 1], to the slab `lo <= x <= hi` along one axis;
/// narrows `[s0, s1]` and returns false when the clipped segment is empty.
pub fn clip_slab(a: f64, d: f64, lo: f64, hi: f64, s0: &mut f64, s1: &mut f64) -> bool {
    if d.abs() < 1e-300 {
        return a >= lo && a <= hi;
    }
    let (mut t0, mut t1) = ((lo - a) / d, (hi - a) / d);
    if t0 > t1 {
        std::mem::swap(&mut t0, &mut t1);
    }
    *s0 = s0.max(t0);
    *s1 = s1.min(t1);
    *s0 <= *s1
}

/// Closest parameter in [0, 1] on the segment `a + s d` to the point `c`.
fn closest_parameter<const D: usize>(
    a: &nalgebra::SVector<f64, D>,
    d: &nalgebra::SVector<f64, D>,
    c: &nalgebra::SVector<f64, D>,
) -> f64 {
    let dd = d.norm_squared();
    if dd < 1e-300 {
        0.0
    } else {
        ((c - a).dot(d) / dd).clamp(0.0, 1.0)
    }
}

impl Primitive {
    /// Exact signed distance from `p` to the primitive's surface: negative inside, m.
    pub fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Primitive::Sphere(s) => (p - s.center).norm() - s.radius,
            Primitive::Box(b) => box_signed_distance(p - b.center, b.half_extents),
            Primitive::OrientedBox(b) => box_signed_distance(
                b.rotation.inverse_transform_vector(&(p - b.center)),
                b.half_extents,
            ),
            Primitive::Cylinder(c) => {
                let radial = (p.xy() - c.center_xy).norm() - c.radius;
                let half = 0.5 * (c.z_max - c.z_min);
                let axial = (p.z - 0.5 * (c.z_max + c.z_min)).abs() - half;
                let outside = Vector2::new(radial.max(0.0), axial.max(0.0)).norm();
                outside + radial.max(axial).min(0.0)
            }
        }
    }

    /// Whether `p` is inside or on the surface.
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        self.signed_distance(p) <= 0.0
    }

    /// Axis-aligned bounding box `(min, max)` of the primitive.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Primitive::Sphere(s) => {
                let r = Vector3::repeat(s.radius);
                (s.center - r, s.center + r)
            }
            Primitive::Box(b) => (b.center - b.half_extents, b.center + b.half_extents),
            Primitive::OrientedBox(b) => {
                let m = b.rotation.to_rotation_matrix();
                let extent = m.matrix().abs() * b.half_extents;
                (b.center - extent, b.center + extent)
            }
            Primitive::Cylinder(c) => (
                Vector3::new(c.center_xy.x - c.radius, c.center_xy.y - c.radius, c.z_min),
                Vector3::new(c.center_xy.x + c.radius, c.center_xy.y + c.radius, c.z_max),
            ),
        }
    }

    /// Whether the closed segment `a`–`b` touches the primitive (closed-form test).
    pub fn segment_intersects(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        let d = b - a;
        match self {
            Primitive::Sphere(s) => {
                let t = closest_parameter(a, &d, &s.center);
                (a + d * t - s.center).norm() <= s.radius
            }
            Primitive::Box(bx) => segment_hits_box(a - bx.center, d, bx.half_extents),
            Primitive::OrientedBox(bx) => segment_hits_box(
                bx.rotation.inverse_transform_vector(&(a - bx.center)),
                bx.rotation.inverse_transform_vector(&d),
                bx.half_extents,
            ),
            Primitive::Cylinder(c) => {
                let (mut s0, mut s1) = (0.0, 1.0);
                if !clip_slab(a.z, d.z, c.z_min, c.z_max, &mut s0, &mut s1) {
                    return false;
                }
                let a2 = a.xy() + d.xy() * s0;
                let d2 = d.xy() * (s1 - s0);
                let t = closest_parameter(&a2, &d2, &c.center_xy);
                (a2 + d2 * t - c.center_xy).norm() <= c.radius
            }
        }
    }

    /// Minimum signed distance from the segment `a`–`b` to the primitive, m: positive is the
    /// clearance of a free segment, negative the deepest penetration of one that crosses it.
    pub fn segment_clearance(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        let d = b - a;
        if let Primitive::Sphere(s) = self {
            let t = closest_parameter(a, &d, &s.center);
            return (a + d * t - s.center).norm() - s.radius;
        }
        let f = |t: f64| self.signed_distance(&(a + d * t));
        let length = d.norm();
        let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
        let ratio = 0.5 * (5.0_f64.sqrt() - 1.0);
        let mut x1 = hi - ratio * (hi - lo);
        let mut x2 = lo + ratio * (hi - lo);
        let (mut f1, mut f2) = (f(x1), f(x2));
        while (hi - lo) * length > CLEARANCE_TOLERANCE_M && hi - lo > 1e-15 {
            if f1 <= f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - ratio * (hi - lo);
                f1 = f(x1);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + ratio * (hi - lo);
                f2 = f(x2);
            }
        }
        f(0.0).min(f(1.0)).min(f1).min(f2)
    }
}

/// Slab test of the segment `a + s d`, s in [0, 1], against a box centred at the origin.
fn segment_hits_box(a: Vector3<f64>, d: Vector3<f64>, half: Vector3<f64>) -> bool {
    box_entry(a, d, &half, 1.0).is_some()
}

/// Where the ray `a + t d`, `t` in `[0, limit]`, enters a box of half extents `half` centred at
/// the origin (`0` when it starts inside), by the slab test.
pub fn box_entry(a: Vector3<f64>, d: Vector3<f64>, half: &Vector3<f64>, limit: f64) -> Option<f64> {
    let (mut t0, mut t1) = (0.0, limit);
    (0..3)
        .all(|k| clip_slab(a[k], d[k], -half[k], half[k], &mut t0, &mut t1))
        .then_some(t0)
}

/// Exact signed distance from `p` to the union of `primitives` (infinity when there are none).
pub fn signed_distance(primitives: &[Primitive], p: &Vector3<f64>) -> f64 {
    primitives
        .iter()
        .map(|o| o.signed_distance(p))
        .fold(f64::INFINITY, f64::min)
}

/// Whether the segment `a`–`b` (e.g. drone camera to actor) touches none of `primitives`.
pub fn segment_is_clear(primitives: &[Primitive], a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    !primitives.iter().any(|o| o.segment_intersects(a, b))
}

/// Minimum over `primitives` of [`Primitive::segment_clearance`] (infinity when there are none).
pub fn segment_clearance(primitives: &[Primitive], a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    primitives
        .iter()
        .map(|o| o.segment_clearance(a, b))
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_kinds() -> Vec<Primitive> {
        vec![
            Primitive::Sphere(Sphere {
                center: Vector3::new(1.0, 2.0, 3.0),
                radius: 1.5,
            }),
            Primitive::Box(AxisAlignedBox {
                center: Vector3::new(-1.0, 0.5, 2.0),
                half_extents: Vector3::new(1.0, 2.0, 0.5),
            }),
            Primitive::OrientedBox(OrientedBox {
                center: Vector3::new(0.5, -1.0, 1.0),
                half_extents: Vector3::new(2.0, 0.5, 1.0),
                rotation: UnitQuaternion::from_euler_angles(0.2, -0.3, 0.7),
            }),
            Primitive::Cylinder(VerticalCylinder {
                center_xy: Vector2::new(2.0, -1.0),
                radius: 0.8,
                z_min: 0.0,
                z_max: 4.0,
            }),
        ]
    }

    /// Deterministic pseudo-random points without pulling rand into the library's unit tests.
    fn points(count: usize) -> Vec<Vector3<f64>> {
        let mut state = 0x9e3779b97f4a7c15_u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 10.0 - 5.0
        };
        (0..count)
            .map(|_| Vector3::new(next(), next(), next() + 2.0))
            .collect()
    }

    #[test]
    fn signed_distance_is_one_lipschitz_and_zero_on_surface_crossings() {
        for prim in all_kinds() {
            let pts = points(400);
            for w in pts.windows(2) {
                let (da, db) = (prim.signed_distance(&w[0]), prim.signed_distance(&w[1]));
                assert!((da - db).abs() <= (w[0] - w[1]).norm() + 1e-12);
                if da * db < 0.0 {
                    assert!(prim.segment_intersects(&w[0], &w[1]));
                }
            }
        }
    }

    #[test]
    fn oriented_box_with_identity_rotation_matches_axis_aligned_box() {
        let aabb = AxisAlignedBox {
            center: Vector3::new(0.3, 0.2, 1.0),
            half_extents: Vector3::new(1.0, 0.4, 2.0),
        };
        let obb = OrientedBox {
            center: aabb.center,
            half_extents: aabb.half_extents,
            rotation: UnitQuaternion::identity(),
        };
        for p in points(200) {
            let a = Primitive::Box(aabb).signed_distance(&p);
            let b = Primitive::OrientedBox(obb).signed_distance(&p);
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn segment_clearance_agrees_with_dense_sampling_and_intersection() {
        for prim in all_kinds() {
            let pts = points(200);
            for w in pts.windows(2) {
                let (a, b) = (w[0], w[1]);
                let clearance = prim.segment_clearance(&a, &b);
                let sampled = (0..=4000)
                    .map(|k| prim.signed_distance(&(a + (b - a) * (k as f64 / 4000.0))))
                    .fold(f64::INFINITY, f64::min);
                assert!(clearance <= sampled + 1e-9, "{prim:?}");
                assert!(
                    clearance >= sampled - 2e-3,
                    "{prim:?} {clearance} {sampled}"
                );
                assert_eq!(
                    prim.segment_intersects(&a, &b),
                    clearance <= 1e-9,
                    "{prim:?}"
                );
            }
        }
    }

    #[test]
    fn bounds_contain_every_inside_point() {
        for prim in all_kinds() {
            let (lo, hi) = prim.bounds();
            for p in points(2000).iter().filter(|p| prim.contains(p)) {
                assert!((0..3).all(|k| p[k] >= lo[k] - 1e-12 && p[k] <= hi[k] + 1e-12));
            }
        }
    }
}

//! Ray casting against the simulator's static world ([`WorldMap`]): the range a LiDAR beam
//! measures.
//!
//! - Primitives (spheres, boxes, oriented boxes, vertical cylinders) are exact: closed-form
//!   entry of the ray into each convex solid.
//! - The ground is exact too: the height map's bilinear patches, walked cell by cell along the
//!   ray (the height along a ray over one patch is a quadratic in the ray parameter), and the
//!   plane z = 0 where there is no height map (outside it, or in a world without one), as
//!   [`WorldMap::ground`] defines it; the step at the height map's edge is a wall.
//! - Point-cloud obstacles (balls of half the map's voxel, [`world::cloud`]) have no closed
//!   form: the ray is sphere-traced on their distance and stops within [`TRACE_HIT_M`] in front
//!   of a ball, or gives up after [`MAX_TRACE_STEPS`] (a beam grazing many balls then sees
//!   through them), its long steps from a cache of distances ([`CloudCache`]). Approximate.

use nalgebra::{Vector2, Vector3};
use std::sync::Arc;
use world::cloud::PointCloudObstacle;

pub use super::cloud_cache::CloudCache;
use world::geometry::{box_entry, clip_slab, Primitive};
use world::map::heightmap::HeightMap;
use world::WorldMap;

/// [m] a sphere-traced beam counts as a return this close to a point cloud's ball.
pub const TRACE_HIT_M: f64 = 0.005;
/// Most sphere-tracing steps per beam through a point cloud.
pub const MAX_TRACE_STEPS: usize = 256;
/// [m] sphere tracing steps by the cached lower bound when it is longer than this.
pub const CACHED_STEP_M: f64 = 0.5;

/// A half-line `origin + t dir`, `dir` a unit vector, `t` in metres.
#[derive(Debug, Clone, Copy)]
pub struct Ray {
    pub origin: Vector3<f64>,
    pub dir: Vector3<f64>,
}

impl Ray {
    pub fn at(&self, t_m: f64) -> Vector3<f64> {
        self.origin + self.dir * t_m
    }
}

/// [m] distance along `ray` to the first surface of `world` within `max_range_m`, or `None`
/// when the beam sees through. 0 when the origin is inside a solid (see [`inside_solid`]).
/// `cache` speeds up sphere tracing through the world's point clouds.
pub fn cast(world: &WorldMap, ray: &Ray, max_range_m: f64, cache: &mut CloudCache) -> Option<f64> {
    let mut hit: Option<f64> = None;
    let limit = |hit: Option<f64>| hit.unwrap_or(max_range_m);
    for p in &world.primitives {
        if let Some(t) = primitive_entry(p, ray, limit(hit)) {
            hit = Some(t);
        }
    }
    if let Some(t) = ground_entry(world.terrain.as_ref(), ray, limit(hit)) {
        hit = Some(t);
    }
    if let Some(t) = world
        .clouds
        .as_ref()
        .and_then(|c| cloud_entry(c, ray, limit(hit), cache))
    {
        hit = Some(t);
    }
    hit
}

/// Whether `p` is below the ground or inside an obstacle: a sensor there sees nothing.
pub fn inside_solid(world: &WorldMap, p: &Vector3<f64>) -> bool {
    world.height_above_ground(p) <= 0.0 || world.obstacle_distance(p) <= 0.0
}

/// [m] where the ray enters the convex `prim` within `[0, limit_m]` (0 from inside it).
pub fn primitive_entry(prim: &Primitive, ray: &Ray, limit_m: f64) -> Option<f64> {
    match prim {
        Primitive::Sphere(s) => {
            let oc = ray.origin - s.center;
            let b = oc.dot(&ray.dir);
            let c = oc.norm_squared() - s.radius * s.radius;
            if c <= 0.0 {
                return Some(0.0);
            }
            let disc = b * b - c;
            if disc < 0.0 {
                return None;
            }
            let t = -b - disc.sqrt();
            (t >= 0.0 && t <= limit_m).then_some(t)
        }
        Primitive::Box(b) => box_entry(ray.origin - b.center, ray.dir, &b.half_extents, limit_m),
        Primitive::OrientedBox(b) => box_entry(
            b.rotation
                .inverse_transform_vector(&(ray.origin - b.center)),
            b.rotation.inverse_transform_vector(&ray.dir),
            &b.half_extents,
            limit_m,
        ),
        Primitive::Cylinder(c) => {
            let (mut t0, mut t1) = (0.0, limit_m);
            if !clip_slab(ray.origin.z, ray.dir.z, c.z_min, c.z_max, &mut t0, &mut t1) {
                return None;
            }
            let oc: Vector2<f64> = ray.origin.xy() - c.center_xy;
            let d = ray.dir.xy();
            let a = d.norm_squared();
            let cq = oc.norm_squared() - c.radius * c.radius;
            if a < 1e-18 {
                return (cq <= 0.0).then_some(t0);
            }
            let b = oc.dot(&d);
            let disc = b * b - a * cq;
            if disc < 0.0 {
                return None;
            }
            let s = disc.sqrt();
            t0 = t0.max((-b - s) / a);
            t1 = t1.min((-b + s) / a);
            (t0 <= t1).then_some(t0)
        }
    }
}

/// [m] where the ray meets the ground within `[0, limit_m]`: the height map's patches where it
/// has samples, the plane z = 0 elsewhere.
pub fn ground_entry(terrain: Option<&HeightMap>, ray: &Ray, limit_m: f64) -> Option<f64> {
    let Some(hm) = terrain else {
        return plane_entry(ray, 0.0, limit_m);
    };
    let lo = hm.origin;
    let hi = lo + Vector2::new((hm.cols - 1) as f64, (hm.rows - 1) as f64) * hm.cell_size;
    let (mut t_in, mut t_out) = (0.0, limit_m);
    let crosses = clip_slab(ray.origin.x, ray.dir.x, lo.x, hi.x, &mut t_in, &mut t_out)
        && clip_slab(ray.origin.y, ray.dir.y, lo.y, hi.y, &mut t_in, &mut t_out);
    if !crosses {
        return plane_entry(ray, 0.0, limit_m);
    }
    (t_in > 0.0)
        .then(|| plane_entry(ray, 0.0, t_in))
        .flatten()
        .or_else(|| height_map_entry(hm, ray, t_in, t_out))
        .or_else(|| {
            let after = Ray {
                origin: ray.at(t_out),
                dir: ray.dir,
            };
            (t_out < limit_m)
                .then(|| plane_entry(&after, 0.0, limit_m - t_out))
                .flatten()
                .map(|t| t + t_out)
        })
}

/// [m] where the ray meets the plane `z = z_m` from above within `[0, limit_m]` (0 when it
/// starts below it).
fn plane_entry(ray: &Ray, z_m: f64, limit_m: f64) -> Option<f64> {
    if ray.origin.z <= z_m {
        return Some(0.0);
    }
    if ray.dir.z >= 0.0 {
        return None;
    }
    let t = (z_m - ray.origin.z) / ray.dir.z;
    (t <= limit_m).then_some(t)
}

/// [m] where the ray meets the height map's surface within `[t_in, t_out]`, the part of the
/// ray over its samples: a walk over the cells the ray crosses (Amanatides–Woo), each cell's
/// bilinear patch solved exactly.
fn height_map_entry(hm: &HeightMap, ray: &Ray, t_in: f64, t_out: f64) -> Option<f64> {
    let cs = hm.cell_size;
    let (o, d) = (ray.origin, ray.dir);
    let entry = ray.at(t_in);
    let cell = |p: f64, origin: f64, n: usize| {
        (((p - origin) / cs).floor().max(0.0) as usize).min(n.saturating_sub(2))
    };
    let (mut c, mut r) = (
        cell(entry.x, hm.origin.x, hm.cols),
        cell(entry.y, hm.origin.y, hm.rows),
    );
    // Parameter of the next cell boundary along one axis, and the parameter per cell.
    let next = |k: usize, i: usize, origin: f64| -> (f64, f64) {
        if d[k].abs() < 1e-300 {
            return (f64::INFINITY, f64::INFINITY);
        }
        let edge = origin + (i + usize::from(d[k] > 0.0)) as f64 * cs;
        ((edge - o[k]) / d[k], cs / d[k].abs())
    };
    let (mut tx, dtx) = next(0, c, hm.origin.x);
    let (mut ty, dty) = next(1, r, hm.origin.y);
    let mut t = t_in;
    loop {
        let t_end = tx.min(ty).min(t_out);
        if let Some(hit) = patch_entry(hm, c, r, ray, t, t_end.max(t)) {
            return Some(hit);
        }
        if t_end >= t_out {
            return None;
        }
        if tx <= ty {
            c = step(c, d.x, hm.cols)?;
            t = tx;
            tx += dtx;
        } else {
            r = step(r, d.y, hm.rows)?;
            t = ty;
            ty += dty;
        }
    }
}

/// The neighbouring cell index along the direction's sign, `None` past the map's last cell.
fn step(i: usize, d: f64, n: usize) -> Option<usize> {
    if d > 0.0 {
        (i + 1 < n - 1).then_some(i + 1)
    } else {
        i.checked_sub(1)
    }
}

/// [m] the first parameter in `[ta, tb]` where the ray is at or below the bilinear patch of
/// cell (column `c`, row `r`): `z(t) - h(t)` is a quadratic in `t` over one patch.
fn patch_entry(hm: &HeightMap, c: usize, r: usize, ray: &Ray, ta: f64, tb: f64) -> Option<f64> {
    let at = |r: usize, c: usize| hm.heights[r * hm.cols + c];
    let (h00, h10, h01, h11) = (at(r, c), at(r, c + 1), at(r + 1, c), at(r + 1, c + 1));
    let (b, cc, e) = (h10 - h00, h01 - h00, h00 - h10 - h01 + h11);
    let cs = hm.cell_size;
    let u0 = (ray.origin.x - hm.origin.x) / cs - c as f64;
    let v0 = (ray.origin.y - hm.origin.y) / cs - r as f64;
    let (du, dv) = (ray.dir.x / cs, ray.dir.y / cs);
    // f(t) = z(t) - h(u(t), v(t)) = qa t^2 + qb t + qc.
    let qa = -e * du * dv;
    let qb = ray.dir.z - b * du - cc * dv - e * (u0 * dv + v0 * du);
    let qc = ray.origin.z - h00 - b * u0 - cc * v0 - e * u0 * v0;
    let f = |t: f64| (qa * t + qb) * t + qc;
    if f(ta) <= 0.0 {
        return Some(ta);
    }
    let inside = |t: f64| (ta..=tb).contains(&t);
    let scale = qb.abs().max(qc.abs()).max(1e-300);
    let root = if qa.abs() <= 1e-12 * scale {
        (qb != 0.0).then(|| -qc / qb).filter(|t| inside(*t))
    } else {
        let disc = qb * qb - 4.0 * qa * qc;
        if disc < 0.0 {
            None
        } else {
            let s = disc.sqrt();
            let (r0, r1) = ((-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa));
            let (r0, r1) = (r0.min(r1), r0.max(r1));
            [r0, r1].into_iter().find(|t| inside(*t))
        }
    };
    // A root lost to rounding still ends below the surface at the cell's far edge.
    root.or_else(|| (f(tb) <= 0.0).then_some(tb))
}

/// [m] where sphere tracing on the cloud's distance comes within [`TRACE_HIT_M`] of a ball,
/// within `limit_m`; steps from `cache` where it bounds the distance by more than
/// [`CACHED_STEP_M`], from the cloud itself nearer.
pub fn cloud_entry(
    cloud: &Arc<PointCloudObstacle>,
    ray: &Ray,
    limit_m: f64,
    cache: &mut CloudCache,
) -> Option<f64> {
    let mut t = 0.0;
    for _ in 0..MAX_TRACE_STEPS {
        let p = ray.at(t);
        let bound = cache.lower_bound(cloud, &p);
        let d = if bound > CACHED_STEP_M {
            bound
        } else {
            cloud.distance(&p)
        };
        if d < TRACE_HIT_M {
            return Some(t);
        }
        t += d;
        if t > limit_m {
            return None;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
        Ray {
            origin: Vector3::from(o),
            dir: Vector3::from(d).normalize(),
        }
    }

    /// Deterministic pseudo-random numbers in [-1, 1).
    fn noise() -> impl FnMut() -> f64 {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
    }

    #[test]
    fn every_primitive_is_entered_where_the_segment_test_first_touches_it() {
        let spec: world::MapSpec = serde_json::from_str(
            r#"{"bounds":{"min":[-10,-10,0],"max":[10,10,10]},"voxel_size_m":0.5,"primitives":[
            {"type":"sphere","center":[1,2,3],"radius":1.5},
            {"type":"box","center":[-1,0.5,2],"half_extents":[1,2,0.5]},
            {"type":"oriented_box","center":[0.5,-1,1],"half_extents":[2,0.5,1],"quaternion_wxyz":[0.9,0.2,-0.3,0.25]},
            {"type":"cylinder","center_xy":[2,-1],"radius":0.8,"z_min":0,"z_max":4}]}"#,
        )
        .unwrap();
        let prims = WorldMap::from_spec(&spec, std::path::Path::new("x.json"))
            .unwrap()
            .primitives;
        let mut n = noise();
        let mut hits = 0;
        for _ in 0..2000 {
            // From around the primitives towards their middle, so that most beams hit.
            let o = [8.0 * n(), 8.0 * n(), 2.0 + 8.0 * n()];
            let r = ray(
                o,
                [2.0 * n() - o[0], 2.0 * n() - o[1], 2.0 + 2.0 * n() - o[2]],
            );
            for p in &prims {
                let far = r.at(20.0);
                match primitive_entry(p, &r, 20.0) {
                    None => assert!(!p.segment_intersects(&r.origin, &far), "{p:?}"),
                    Some(0.0) => assert!(p.contains(&r.origin)),
                    Some(t) => {
                        hits += 1;
                        assert!(p.signed_distance(&r.at(t)).abs() < 1e-9, "{p:?}");
                        assert!(!p.segment_intersects(&r.origin, &r.at(t - 1e-6)));
                    }
                }
            }
        }
        assert!(hits > 2000, "{hits}");
    }

    #[test]
    fn a_beam_over_a_height_map_meets_it_where_dense_sampling_does() {
        let hm = HeightMap {
            origin: Vector2::new(-10.0, -5.0),
            cell_size: 2.5,
            rows: 5,
            cols: 9,
            heights: (0..45).map(|i| ((i * 7919) % 13) as f64 * 0.4).collect(),
        };
        let ground = |x: f64, y: f64| hm.height_at(x, y).unwrap_or(0.0);
        let mut n = noise();
        let mut on_map = 0;
        for _ in 0..1500 {
            let r = ray(
                [15.0 * n(), 10.0 * n(), 6.0 + 2.0 * n()],
                [n(), n(), -0.6 + 0.5 * n()],
            );
            let got = ground_entry(Some(&hm), &r, 30.0);
            let step = 1e-3;
            let dense = (0..=30_000).map(|k| k as f64 * step).find(|&t| {
                let p = r.at(t);
                p.z <= ground(p.x, p.y)
            });
            match (got, dense) {
                (Some(a), Some(b)) => {
                    assert!((a - b).abs() < 2.0 * step, "{a} vs {b} along {r:?}");
                    let p = r.at(a);
                    on_map += usize::from(hm.height_at(p.x, p.y).is_some());
                }
                (None, None) => {}
                other => panic!("{other:?} along {r:?}"),
            }
        }
        assert!(on_map > 300, "{on_map}");
    }

    #[test]
    fn a_beam_through_a_point_cloud_stops_at_its_first_ball_and_never_behind_it() {
        // A wall of balls 0.2 m apart in the plane x = 6, and a loose cluster before it.
        let mut points: Vec<Vector3<f64>> = (-20..=20)
            .flat_map(|i| (0..=30).map(move |k| Vector3::new(6.0, 0.2 * i as f64, 0.2 * k as f64)))
            .collect();
        let mut n = noise();
        points.extend((0..40).map(|_| Vector3::new(3.0 + n(), 2.0 * n(), 3.0 + 2.0 * n())));
        let radius = 0.15;
        let cloud = Arc::new(PointCloudObstacle::new(points.clone(), radius));
        let mut cache = CloudCache::default();
        let (mut hits, mut close) = (0, 0);
        for _ in 0..600 {
            let r = ray([0.0, 0.0, 3.0], [1.0, 0.8 * n(), 0.8 * n()]);
            let exact = points
                .iter()
                .filter_map(|c| {
                    let ball = Primitive::Sphere(world::geometry::Sphere { center: *c, radius });
                    primitive_entry(&ball, &r, 20.0)
                })
                .fold(None, |a: Option<f64>, t| Some(a.map_or(t, |a| a.min(t))));
            let traced = cloud_entry(&cloud, &r, 20.0, &mut cache);
            if let Some(t) = traced {
                assert!(exact.is_some_and(|e| t <= e + 1e-9) || exact.is_none());
                assert!(cloud.distance(&r.at(t)) < TRACE_HIT_M);
            }
            if let Some(e) = exact {
                hits += 1;
                close += usize::from(traced.is_some_and(|t| (t - e).abs() < 0.05));
            }
        }
        assert!(
            hits > 300 && close as f64 > 0.95 * hits as f64,
            "{close} of {hits}"
        );
    }
}

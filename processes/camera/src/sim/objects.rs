//! What the simulated camera's rays hit besides the sky and flat ground: the map's primitives as
//! shaded objects (f32, bounds precomputed for the per-primitive pixel rectangles), the actor's
//! vehicle as a box, and a height-map terrain with its ray march. The renderer
//! ([`super::render`]) owns the image; this module owns the geometry.

use nalgebra::{UnitQuaternion, Vector3};
use shared_types::{ActorKind, SimTruth};
use world::geometry::Primitive;
use world::map::heightmap::HeightMap;

pub(super) type V3 = Vector3<f32>;

/// Rays closer than this (m) see nothing: the camera's near plane.
pub(super) const NEAR_M: f32 = 0.05;

/// A primitive in the form the ray caster wants (f32, precomputed).
#[derive(Debug, Clone, Copy)]
pub(super) enum Shape {
    Sphere {
        c: V3,
        r2: f32,
        inv_r: f32,
    },
    /// A box centred at `c` with axes `axes` (rows of R^T) and half extents `h`.
    Box {
        c: V3,
        axes: [V3; 3],
        h: V3,
    },
    Cylinder {
        cx: f32,
        cy: f32,
        r: f32,
        z0: f32,
        z1: f32,
    },
}

#[derive(Debug, Clone, Copy)]
pub(super) enum Material {
    Foliage,
    Bark,
    Building,
    Vehicle,
}

impl Material {
    pub(super) fn rgb(self) -> V3 {
        match self {
            Material::Foliage => V3::new(55.0, 105.0, 40.0),
            Material::Bark => V3::new(95.0, 70.0, 48.0),
            Material::Building => V3::new(178.0, 165.0, 148.0),
            Material::Vehicle => V3::new(170.0, 30.0, 30.0),
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub(super) struct Object {
    pub(super) shape: Shape,
    pub(super) material: Material,
    pub(super) lo: V3,
    pub(super) hi: V3,
}

impl Object {
    pub(super) fn from_primitive(p: &Primitive) -> Self {
        let (lo, hi) = p.bounds();
        let (shape, material) = match p {
            Primitive::Sphere(s) => (
                Shape::Sphere {
                    c: s.center.cast(),
                    r2: (s.radius * s.radius) as f32,
                    inv_r: (1.0 / s.radius) as f32,
                },
                Material::Foliage,
            ),
            Primitive::Box(b) => (
                Shape::Box {
                    c: b.center.cast(),
                    axes: [V3::x(), V3::y(), V3::z()],
                    h: b.half_extents.cast(),
                },
                Material::Building,
            ),
            Primitive::OrientedBox(b) => {
                let m = b.rotation.to_rotation_matrix();
                let m = m.matrix();
                (
                    Shape::Box {
                        c: b.center.cast(),
                        axes: [
                            m.column(0).into_owned().cast(),
                            m.column(1).into_owned().cast(),
                            m.column(2).into_owned().cast(),
                        ],
                        h: b.half_extents.cast(),
                    },
                    Material::Building,
                )
            }
            Primitive::Cylinder(c) => (
                Shape::Cylinder {
                    cx: c.center_xy.x as f32,
                    cy: c.center_xy.y as f32,
                    r: c.radius as f32,
                    z0: c.z_min as f32,
                    z1: c.z_max as f32,
                },
                Material::Bark,
            ),
        };
        Self {
            shape,
            material,
            lo: lo.cast(),
            hi: hi.cast(),
        }
    }

    /// The nearest hit `t > NEAR_M` of the ray `o + t d`, with the outward normal.
    #[inline]
    pub(super) fn hit(&self, o: &V3, d: &V3) -> Option<(f32, V3)> {
        match self.shape {
            Shape::Sphere { c, r2, inv_r } => {
                let oc = o - c;
                let a = d.dot(d);
                let b = oc.dot(d);
                let cc = oc.dot(&oc) - r2;
                let disc = b * b - a * cc;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                let mut t = (-b - sq) / a;
                if t <= NEAR_M {
                    t = (-b + sq) / a;
                    if t <= NEAR_M {
                        return None;
                    }
                }
                Some((t, (oc + d * t) * inv_r))
            }
            Shape::Box { c, axes, h } => {
                let oc = o - c;
                let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
                let mut axis = 0;
                let mut sign = 1.0;
                for (k, ax) in axes.iter().enumerate() {
                    let ok = ax.dot(&oc);
                    let dk = ax.dot(d);
                    if dk.abs() < 1e-12 {
                        if ok.abs() > h[k] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / dk;
                    let (mut a, mut b) = ((-h[k] - ok) * inv, (h[k] - ok) * inv);
                    let mut s = -1.0;
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                        s = 1.0;
                    }
                    if a > t0 {
                        t0 = a;
                        axis = k;
                        sign = s;
                    }
                    t1 = t1.min(b);
                    if t0 > t1 {
                        return None;
                    }
                }
                if t0 > NEAR_M {
                    Some((t0, axes[axis] * sign))
                } else if t1 > NEAR_M {
                    // Inside the box: everything is wall.
                    Some((NEAR_M, -d.normalize()))
                } else {
                    None
                }
            }
            Shape::Cylinder { cx, cy, r, z0, z1 } => {
                let (ox, oy) = (o.x - cx, o.y - cy);
                let a = d.x * d.x + d.y * d.y;
                let mut best: Option<(f32, V3)> = None;
                if a > 1e-12 {
                    let b = ox * d.x + oy * d.y;
                    let cc = ox * ox + oy * oy - r * r;
                    let disc = b * b - a * cc;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / a;
                        let z = o.z + t * d.z;
                        if t > NEAR_M && z >= z0 && z <= z1 {
                            best = Some((t, V3::new(ox + t * d.x, oy + t * d.y, 0.0) / r));
                        }
                    }
                }
                if d.z.abs() > 1e-12 {
                    for (zc, n) in [(z1, 1.0), (z0, -1.0)] {
                        let t = (zc - o.z) / d.z;
                        if t > NEAR_M && best.is_none_or(|(bt, _)| t < bt) {
                            let (x, y) = (ox + t * d.x, oy + t * d.y);
                            if x * x + y * y <= r * r {
                                best = Some((t, V3::new(0.0, 0.0, n)));
                            }
                        }
                    }
                }
                best
            }
        }
    }
}

/// A car, bicycle or motorcycle as a box of the actor's height along its heading.
pub(super) fn vehicle(truth: &SimTruth, kind: ActorKind) -> Object {
    let h = truth.actor_height_m.max(0.3);
    let (half_len, half_width) = match kind {
        ActorKind::Car => (2.2, 0.9),
        _ => (0.9, 0.3),
    };
    let a = truth.actor_pos_enu_m;
    let p = Primitive::OrientedBox(world::geometry::OrientedBox {
        center: Vector3::new(a[0], a[1], a[2] + 0.5 * h),
        half_extents: Vector3::new(half_len, half_width, 0.5 * h),
        rotation: UnitQuaternion::from_euler_angles(0.0, 0.0, truth.actor_yaw_enu_rad),
    });
    let mut o = Object::from_primitive(&p);
    o.material = Material::Vehicle;
    o
}

/// Terrain and its height range [m] (outside the samples the ground is flat at z = 0, which the
/// range includes).
pub(super) struct Terrain {
    pub(super) map: HeightMap,
    /// The samples as f32, for the inner loop.
    pub(super) heights: Vec<f32>,
    pub(super) z_min: f32,
    pub(super) z_max: f32,
    /// The highest sample of each block of [`BLOCK_CELLS`]² cells (its corner samples
    /// included), row-major: a ray that passes over a block above this cannot meet the surface
    /// there, so the march skips the block instead of stepping through it.
    block_max: Vec<f32>,
    /// The lowest sample of each block, as `block_max`: with it a block's bounding box, which
    /// the rasterizer tests against the view.
    block_min: Vec<f32>,
    pub(super) block_cols: usize,
}

/// Cells per edge of a [`Terrain`] block.
pub(super) const BLOCK_CELLS: usize = 8;

impl Terrain {
    pub(super) fn new(map: HeightMap) -> Self {
        let (lo, hi) = map
            .heights
            .iter()
            .fold((0.0f64, 0.0f64), |(lo, hi), &h| (lo.min(h), hi.max(h)));
        let heights: Vec<f32> = map.heights.iter().map(|&h| h as f32).collect();
        let cells = (map.cols - 1, map.rows - 1);
        let (bc, br) = (cells.0.div_ceil(BLOCK_CELLS), cells.1.div_ceil(BLOCK_CELLS));
        let mut block_max = vec![f32::NEG_INFINITY; bc * br];
        let mut block_min = vec![f32::INFINITY; bc * br];
        for r in 0..map.rows {
            for c in 0..map.cols {
                let h = heights[r * map.cols + c];
                // A sample is a corner of the cells on both sides of it.
                for rb in [
                    r.saturating_sub(1) / BLOCK_CELLS,
                    r.min(cells.1 - 1) / BLOCK_CELLS,
                ] {
                    for cb in [
                        c.saturating_sub(1) / BLOCK_CELLS,
                        c.min(cells.0 - 1) / BLOCK_CELLS,
                    ] {
                        let m = &mut block_max[rb * bc + cb];
                        *m = m.max(h);
                        let m = &mut block_min[rb * bc + cb];
                        *m = m.min(h);
                    }
                }
            }
        }
        Self {
            heights,
            map,
            z_min: lo as f32,
            z_max: hi as f32,
            block_max,
            block_min,
            block_cols: bc,
        }
    }

    /// Blocks per column of the map.
    pub(super) fn block_rows(&self) -> usize {
        self.block_max.len() / self.block_cols
    }

    /// The lowest and highest sample of block (`row`, `col`).
    pub(super) fn block_range(&self, row: usize, col: usize) -> (f32, f32) {
        let i = row * self.block_cols + col;
        (self.block_min[i], self.block_max[i])
    }

    /// The sample (`row`, `col`) as an ENU point.
    #[inline]
    pub(super) fn sample(&self, row: usize, col: usize) -> V3 {
        let m = &self.map;
        let cell = m.cell_size as f32;
        V3::new(
            m.origin.x as f32 + col as f32 * cell,
            m.origin.y as f32 + row as f32 * cell,
            self.heights[row * m.cols + col],
        )
    }

    /// The block under (x, y) (clamped into the map), its highest sample and the x, y bounds of
    /// its cells.
    #[inline]
    fn block_at(&self, x: f32, y: f32) -> (f32, [f32; 2], [f32; 2]) {
        let m = &self.map;
        let cell = m.cell_size as f32;
        let span = BLOCK_CELLS as f32 * cell;
        let (ox, oy) = (m.origin.x as f32, m.origin.y as f32);
        let rows = self.block_max.len() / self.block_cols;
        let bx = (((x - ox) / span).max(0.0) as usize).min(self.block_cols - 1);
        let by = (((y - oy) / span).max(0.0) as usize).min(rows - 1);
        let lo = [ox + bx as f32 * span, oy + by as f32 * span];
        (
            self.block_max[by * self.block_cols + bx],
            lo,
            [lo[0] + span, lo[1] + span],
        )
    }

    /// Bilinear height at (x, y), 0 outside the samples (the plane beyond the map).
    #[inline]
    pub(super) fn height_at(&self, x: f32, y: f32) -> f32 {
        let m = &self.map;
        let inv = 1.0 / m.cell_size as f32;
        let u = (x - m.origin.x as f32) * inv;
        let v = (y - m.origin.y as f32) * inv;
        let (cmax, rmax) = ((m.cols - 1) as f32, (m.rows - 1) as f32);
        if !(0.0..=cmax).contains(&u) || !(0.0..=rmax).contains(&v) {
            return 0.0;
        }
        let c = (u as usize).min(m.cols - 2);
        let r = (v as usize).min(m.rows - 2);
        let (fu, fv) = (u - c as f32, v - r as f32);
        let i = r * m.cols + c;
        let h = &self.heights;
        let bottom = h[i] + fu * (h[i + 1] - h[i]);
        let top = h[i + m.cols] + fu * (h[i + m.cols + 1] - h[i + m.cols]);
        bottom + fv * (top - bottom)
    }

    /// The first depth at or beyond `t_start` at which the ray `o + t d` meets the terrain,
    /// infinity if none. Inside the map's samples and height range it marches in steps of half
    /// a cell growing with distance (2 % of it), refining the crossing by bisection; outside the
    /// samples the ground is the plane z = 0, intersected directly.
    pub(super) fn march(&self, o: &V3, d: &V3, t_start: f32) -> f32 {
        let plane = if d.z < -1e-9 && o.z > 0.0 {
            -o.z / d.z
        } else {
            f32::INFINITY
        };
        // The part of the ray over the samples: a 2D slab test.
        let hm = &self.map;
        let lo = [hm.origin.x as f32, hm.origin.y as f32];
        let hi = [
            lo[0] + ((hm.cols - 1) as f64 * hm.cell_size) as f32,
            lo[1] + ((hm.rows - 1) as f64 * hm.cell_size) as f32,
        ];
        let (mut t0, mut t1) = (NEAR_M, f32::INFINITY);
        for k in 0..2 {
            let (ok, dk) = (o[k], d[k]);
            if dk.abs() < 1e-12 {
                if ok < lo[k] || ok > hi[k] {
                    t1 = f32::NEG_INFINITY;
                }
                continue;
            }
            let (a, b) = ((lo[k] - ok) / dk, (hi[k] - ok) / dk);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 > t1 {
            // Never over the samples: the flat ground only.
            return plane;
        }
        if plane < t0 {
            return plane;
        }
        // Within the height range only, and a centimetre below it: a ray that ends exactly at
        // the lowest height, on flat ground there, must not miss it by rounding.
        if d.z > 0.0 {
            t1 = t1.min((self.z_max - o.z) / d.z);
        } else if d.z < 0.0 {
            t0 = t0.max((self.z_max - o.z) / d.z);
            t1 = t1.min((self.z_min - 0.01 - o.z) / d.z);
        } else if o.z > self.z_max {
            t1 = f32::NEG_INFINITY;
        }
        #[inline(always)]
        fn above(terrain: &Terrain, o: &V3, d: &V3, t: f32) -> f32 {
            let (x, y, z) = (o.x + d.x * t, o.y + d.y * t, o.z + d.z * t);
            z - terrain.height_at(x, y)
        }
        let clearance = |t: f32| above(self, o, d, t);
        let mut t = t0.max(NEAR_M);
        if t_start > t && t_start < t1 && clearance(t_start) > 0.0 {
            t = t_start;
        }
        if t <= t1 {
            let mut c_t = clearance(t);
            if c_t <= 0.0 {
                return t;
            }
            let horizontal = (d.x * d.x + d.y * d.y).sqrt().max(1e-6);
            let step0 = 0.5 * hm.cell_size as f32 / horizontal;
            // The smallest advance: past a block's edge without stalling on rounding.
            let nudge = 1e-3 * step0;
            while t < t1 {
                // The block ahead of the ray and where the ray leaves it (2D slab exit).
                let p = o + d * (t + nudge);
                let (top, lo, hi) = self.block_at(p.x, p.y);
                let mut exit = t1;
                for k in 0..2 {
                    if d[k] > 1e-12 {
                        exit = exit.min((hi[k] - o[k]) / d[k]);
                    } else if d[k] < -1e-12 {
                        exit = exit.min((lo[k] - o[k]) / d[k]);
                    }
                }
                let exit = exit.max(t + nudge).min(t1);
                // The ray is lowest over the block at one end of its stretch there.
                if (o.z + d.z * t).min(o.z + d.z * exit) > top {
                    t = exit;
                    c_t = clearance(t);
                    continue;
                }
                while t < exit {
                    let t_next = (t + step0.max(0.02 * t)).min(exit);
                    let c_next = clearance(t_next);
                    if c_next <= 0.0 {
                        // The crossing by false position: the clearance is smooth within a
                        // step, so two secant steps on the bracket are as close as five halvings.
                        let (mut a, mut ca, mut b, mut cb) = (t, c_t, t_next, c_next);
                        for _ in 0..2 {
                            let m = a + (b - a) * ca / (ca - cb).max(1e-12);
                            let cm = clearance(m);
                            if cm > 0.0 {
                                (a, ca) = (m, cm);
                            } else {
                                (b, cb) = (m, cm);
                            }
                        }
                        return a + (b - a) * ca / (ca - cb).max(1e-12);
                    }
                    (t, c_t) = (t_next, c_next);
                }
            }
        }
        // Past the samples (or the height range) without a hit: the plane beyond them, or the
        // step up to it at the map's edge when the ray leaves the samples below z = 0.
        if plane > t1 {
            plane
        } else if t1.is_finite() && o.z + d.z * t1 <= 0.0 && t1 >= t0 {
            t1
        } else {
            f32::INFINITY
        }
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// Hills and a ridge on a 101 x 101 map of 2 m cells (features wider than the march's
    /// steps of half a cell: a crest narrower than a step could always slip between two).
    pub(in crate::sim) fn hills() -> Terrain {
        let (rows, cols, cell) = (101usize, 101usize, 2.0);
        let mut heights = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                let (x, y) = (c as f64 * cell - 100.0, r as f64 * cell - 100.0);
                let hill = 12.0 * (-((x - 30.0).powi(2) + (y + 10.0).powi(2)) / 900.0).exp();
                let ridge = 6.0 * (-(x + y).powi(2) / 50.0).exp();
                heights.push(hill + ridge + 0.5 * (0.3 * x).sin());
            }
        }
        Terrain::new(HeightMap {
            origin: Vector2::new(-100.0, -100.0),
            cell_size: cell,
            rows,
            cols,
            heights,
        })
    }

    /// The first crossing by tiny fixed steps: slow and sure.
    fn reference(t: &Terrain, o: &V3, d: &V3) -> f32 {
        let mut s = NEAR_M;
        while s < 400.0 {
            let p = o + d * s;
            if p.z <= t.height_at(p.x, p.y) {
                return s;
            }
            s += 0.01;
        }
        f32::INFINITY
    }

    #[test]
    fn the_block_skipping_march_finds_the_same_terrain_as_a_fine_march() {
        let t = hills();
        let mut seed = 99u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as f32 / (1u64 << 31) as f32
        };
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..400 {
            let o = V3::new(
                200.0 * rnd() - 100.0,
                200.0 * rnd() - 100.0,
                4.0 + 30.0 * rnd(),
            );
            let az = std::f32::consts::TAU * rnd();
            let el = -0.6 + 0.7 * rnd();
            let d = V3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let (fast, slow) = (t.march(&o, &d, NEAR_M), reference(&t, &o, &d));
            // How deep the ray goes under the surface within 2 m past its first contact: a ray
            // that only grazes a crest may pass between two march steps, as it always could.
            let depth = (0..200)
                .map(|i| {
                    let p = o + d * (slow + 0.01 * i as f32);
                    t.height_at(p.x, p.y) - p.z
                })
                .fold(0.0f32, f32::max);
            if slow.is_finite() && depth > 0.3 {
                hits += 1;
                assert!(
                    (fast - slow).abs() <= 0.05 + 0.01 * slow,
                    "ray {o:?} {d:?}: march {fast}, reference {slow}"
                );
            } else if !slow.is_finite() {
                misses += 1;
                assert!(
                    !fast.is_finite() || fast > 390.0,
                    "ray {o:?} {d:?}: march {fast}, reference none"
                );
            }
        }
        assert!(hits > 100 && misses > 20, "{hits} hits, {misses} misses");
    }
}

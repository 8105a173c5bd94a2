//! The terrain drawn into the depth buffer as triangles instead of marched per pixel: two
//! triangles per cell of the height map, vertical walls between the map's edge and z = 0, and
//! the plane z = 0 beyond the map, as [`Terrain::march`] sees them.
//!
//! Why: a march costs about a hundred nanoseconds a ray however the camera is posed; drawing
//! costs a few nanoseconds a pixel covered plus one triangle set-up per cell in view, and it is
//! exact for any pitch and roll. The depth of a pixel is that of the ray's crossing with the
//! triangle's plane. The triangles meet the bilinear surface of [`Terrain::height_at`] along
//! every cell edge and differ from it inside a cell by at most a quarter of the cell's twist
//! |h00 + h11 - h01 - h10| (a few centimetres on hills sampled every metre or two).
//!
//! Only triangles facing the camera are drawn, which is exact while the camera is above the
//! surface (a ray from above meets the surface first from its upper side); the caller marches
//! the rays instead when it is not ([`Terrain::is_below`]).
//!
//! No holes: a pixel is covered when its centre is inside a triangle or on its edge, and the
//! two triangles of an edge compute its crossing of a pixel row from the same vertices in the
//! same order, so the row spans of neighbouring triangles meet exactly.

use super::objects::{Terrain, BLOCK_CELLS, NEAR_M, V3};

/// The camera of one frame as the rasterizer needs it.
pub(super) struct View<'a> {
    /// [m] ENU position and the columns of camera(FLU) -> ENU.
    pub(super) o: V3,
    pub(super) axes: [V3; 3],
    /// [px] fx, fy, cx, cy.
    pub(super) k: [f64; 4],
    pub(super) width: usize,
    pub(super) height: usize,
    /// A pixel's ray in camera coordinates is (1, `col_a[u]`, `row_b[v]`).
    pub(super) col_a: &'a [f32],
    pub(super) row_b: &'a [f32],
}

/// A vertex in camera coordinates (depth, left, up) and, in front of the near plane, its image
/// position [px].
#[derive(Debug, Clone, Copy, Default)]
struct Vertex {
    q: V3,
    uv: [f64; 2],
}

impl View<'_> {
    fn vertex(&self, p: &V3) -> Vertex {
        let d = p - self.o;
        let q = V3::new(
            d.dot(&self.axes[0]),
            d.dot(&self.axes[1]),
            d.dot(&self.axes[2]),
        );
        Vertex {
            q,
            uv: if q.x >= NEAR_M {
                self.project(&q)
            } else {
                [0.0; 2]
            },
        }
    }

    #[inline]
    fn project(&self, q: &V3) -> [f64; 2] {
        let [fx, fy, cx, cy] = self.k;
        let x = q.x as f64;
        [cx - fx * q.y as f64 / x, cy - fy * q.z as f64 / x]
    }

    /// Whether some of the ENU box from `lo` to `hi` may be in view: false when all its corners are
    /// behind the near plane or beyond one edge of the image (with a pixel to spare).
    fn may_see(&self, lo: &V3, hi: &V3) -> bool {
        let [fx, fy, cx, cy] = self.k.map(|v| v as f32);
        let (w, h) = (self.width as f32 + 1.0, self.height as f32 + 1.0);
        let (cx0, cy0) = (cx + 1.0, cy + 1.0);
        // Each row: the coefficients of a half-space of camera coordinates the view is in.
        let planes = [
            [1.0, 0.0, 0.0, -NEAR_M],
            [cx0, -fx, 0.0, 0.0],
            [w - cx, fx, 0.0, 0.0],
            [cy0, 0.0, -fy, 0.0],
            [h - cy, 0.0, fy, 0.0],
        ];
        let corners: [V3; 8] = std::array::from_fn(|i| {
            let p = V3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            self.vertex(&p).q
        });
        planes.iter().all(|[a, b, c, d]| {
            corners
                .iter()
                .any(|q| a * q.x + b * q.y + c * q.z + d >= 0.0)
        })
    }

    /// Draws the triangle `tri` into `depth` where it is nearer. With `cull`, only if the camera
    /// is on the side of its plane the counter-clockwise (seen from there) order faces. A
    /// triangle of a curved cell (`patch`) draws the depth of the cell's bilinear surface.
    fn triangle(&self, tri: [&Vertex; 3], cull: bool, patch: Curved, depth: &mut [f32]) {
        let [a, b, c] = tri;
        if a.q.x < NEAR_M && b.q.x < NEAR_M && c.q.x < NEAR_M {
            return;
        }
        // The plane n . q = k; the ray t (1, a, b) meets it at t = k / (n . (1, a, b)).
        let n = (b.q - a.q).cross(&(c.q - a.q));
        let k = n.dot(&a.q);
        if k == 0.0 || (cull && k > 0.0) {
            return;
        }
        // The outline clipped at the near plane; an edge's crossing is computed from its
        // vertex in front, so both triangles of an edge find the same point.
        let mut poly = [[0.0f64; 2]; 4];
        let mut len = 0;
        for i in 0..3 {
            let (p, q) = (tri[i], tri[(i + 1) % 3]);
            if p.q.x >= NEAR_M {
                poly[len] = p.uv;
                len += 1;
            }
            if (p.q.x >= NEAR_M) != (q.q.x >= NEAR_M) {
                let (front, back) = if p.q.x >= NEAR_M { (p, q) } else { (q, p) };
                let s = (NEAR_M - front.q.x) / (back.q.x - front.q.x);
                poly[len] = self.project(&(front.q + (back.q - front.q) * s));
                len += 1;
            }
        }
        self.fill(&poly[..len], n, k, patch, depth);
    }

    /// Fills the convex outline `poly` [px] with the depth of the plane `n . q = k`, or of
    /// `patch` near it.
    fn fill(&self, poly: &[[f64; 2]], n: V3, k: f32, patch: Curved, depth: &mut [f32]) {
        let (mut u_lo, mut u_hi, mut v_lo, mut v_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in poly {
            u_lo = u_lo.min(p[0]);
            u_hi = u_hi.max(p[0]);
            v_lo = v_lo.min(p[1]);
            v_hi = v_hi.max(p[1]);
        }
        // Pixel centres at half-integers.
        let (w, h) = (self.width as f64, self.height as f64);
        if u_hi < 0.5 || u_lo > w - 0.5 || v_hi < 0.5 || v_lo > h - 0.5 {
            return;
        }
        let row0 = (v_lo - 0.5).ceil().max(0.0) as usize;
        let row1 = ((v_hi - 0.5).floor() as usize).min(self.height - 1);
        // Each edge from its upper end (smaller v, then smaller u): the same arithmetic in
        // both triangles that share it.
        let mut edges = [([0.0f64; 2], [0.0f64; 2]); 4];
        for (i, e) in edges.iter_mut().enumerate().take(poly.len()) {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            *e = if (p[1], p[0]) <= (q[1], q[0]) {
                (p, q)
            } else {
                (q, p)
            };
        }
        let edges = &edges[..poly.len()];
        for row in row0..=row1 {
            let yc = row as f64 + 0.5;
            let (mut x_lo, mut x_hi) = (f64::MAX, f64::MIN);
            for (p, q) in edges {
                if !(p[1] <= yc && yc <= q[1]) {
                    continue;
                }
                let (xa, xb) = if q[1] > p[1] {
                    let x = p[0] + (yc - p[1]) * (q[0] - p[0]) / (q[1] - p[1]);
                    (x, x)
                } else {
                    // Along the row: both ends.
                    (p[0], q[0])
                };
                x_lo = x_lo.min(xa.min(xb));
                x_hi = x_hi.max(xa.max(xb));
            }
            if x_lo > x_hi {
                continue;
            }
            let col0 = (x_lo - 0.5).ceil().max(0.0) as usize;
            let col1 = (x_hi - 0.5).floor().min(w - 1.0);
            if col1 < col0 as f64 {
                continue;
            }
            let col1 = col1 as usize;
            let den_row = n.x + n.z * self.row_b[row];
            let out = &mut depth[row * self.width + col0..=row * self.width + col1];
            let cols = &self.col_a[col0..=col1];
            match patch {
                None => {
                    for (d, a) in out.iter_mut().zip(cols) {
                        let t = k / (den_row + n.y * a);
                        // A centre on an edge may miss the plane's part in front by rounding.
                        if t > 0.0 && t < *d {
                            *d = t.max(NEAR_M);
                        }
                    }
                }
                Some((patch, terrain)) => {
                    let [c0, c1, c2] = self.axes;
                    let ray_row = c0 + c2 * self.row_b[row];
                    for (d, a) in out.iter_mut().zip(cols) {
                        let t = k / (den_row + n.y * a);
                        if t > 0.0 && t < *d {
                            let ray = ray_row + c1 * *a;
                            let t = patch
                                .refine(&self.o, &ray, t)
                                .unwrap_or_else(|| terrain.march(&self.o, &ray, t));
                            if t < *d {
                                *d = t.max(NEAR_M);
                            }
                        }
                    }
                }
            }
        }
    }
}

/// A triangle's cell when it is curved, and the terrain to march a ray on that passes above it.
type Curved<'a> = Option<(&'a Patch, &'a Terrain)>;

/// The bilinear surface of one cell, `h00 + a fu + b fv + twist fu fv` over the cell's
/// fractions (`fu`, `fv`) in [0, 1]².
struct Patch {
    /// [m] the cell's corner (row, col) and 1 / its size.
    corner: [f32; 2],
    inv_cell: f32,
    h00: f32,
    a: f32,
    b: f32,
    twist: f32,
}

impl Patch {
    /// Where the ray `o + t d` that meets the cell's triangle at `t` meets the cell's surface
    /// instead: `Some` depth (`t` if the ray is under the surface at `t` and entered it in a
    /// neighbouring cell, which draws it), `None` if it passes above this cell's surface, to
    /// be marched on from `t`.
    #[inline]
    fn refine(&self, o: &V3, d: &V3, t: f32) -> Option<f32> {
        let p = o + d * t;
        let (pu, pv) = (
            (p.x - self.corner[0]) * self.inv_cell,
            (p.y - self.corner[1]) * self.inv_cell,
        );
        let (du, dv) = (d.x * self.inv_cell, d.y * self.inv_cell);
        let tw = self.twist;
        // Clearance above the surface after a step s: c + b s + a s^2.
        let c = p.z - (self.h00 + self.a * pu + self.b * pv + tw * pu * pv);
        let b = d.z - (self.a + tw * pv) * du - (self.b + tw * pu) * dv;
        let a = -tw * du * dv;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return if c > 0.0 { None } else { Some(t) };
        }
        // Both roots, in the forms that do not cancel.
        let q = -0.5 * (b + disc.sqrt().copysign(b));
        let (r1, r2) = (
            if a != 0.0 { q / a } else { f32::NAN },
            if q != 0.0 { c / q } else { f32::NAN },
        );
        let (lo, hi) = (r1.min(r2), r1.max(r2));
        // Above the surface the first crossing ahead, under it the last one behind.
        let s = if c > 0.0 {
            if lo > 0.0 {
                lo
            } else {
                hi
            }
        } else if hi <= 0.0 {
            hi
        } else {
            lo
        };
        let inside = |x: f32| (-1e-3..=1.0 + 1e-3).contains(&x);
        let found = (s > 0.0) == (c > 0.0) && inside(pu + s * du) && inside(pv + s * dv);
        match (found, c > 0.0) {
            (true, _) => Some(t + s),
            (false, true) => None,
            (false, false) => Some(t),
        }
    }
}

impl Terrain {
    /// The bilinear surface of cell (`row`, `col`), if it is curved enough to matter: its
    /// triangles are off it by up to a quarter of the twist, and 5 mm is less than a pixel
    /// spans on the ground wherever the camera can tell the difference.
    fn patch(&self, row: usize, col: usize) -> Option<Patch> {
        let cols = self.map.cols;
        let h = |r: usize, c: usize| self.heights[r * cols + c];
        let h00 = h(row, col);
        let (a, b) = (h(row, col + 1) - h00, h(row + 1, col) - h00);
        let twist = h(row + 1, col + 1) - h(row, col + 1) - h(row + 1, col) + h00;
        (twist.abs() > 0.02).then(|| {
            let corner = self.sample(row, col);
            Patch {
                corner: [corner.x, corner.y],
                inv_cell: 1.0 / self.map.cell_size as f32,
                h00,
                a,
                b,
                twist,
            }
        })
    }

    /// Whether a camera at `o` is on or under the surface (the plane z = 0 beyond the map), where
    /// drawing only the triangles facing it would be wrong.
    pub(super) fn is_below(&self, o: &V3) -> bool {
        o.z <= self.height_at(o.x, o.y)
    }

    /// The terrain's depth per pixel (row-major, infinity: none) as seen by `view`, which must be
    /// above it ([`Terrain::is_below`]).
    pub(super) fn draw(&self, view: &View, depth: &mut [f32]) {
        depth.fill(f32::INFINITY);
        self.draw_plane(view, depth);
        let cols = self.map.cols;
        let mut verts = [Vertex::default(); (BLOCK_CELLS + 1) * (BLOCK_CELLS + 1)];
        const STRIDE: usize = BLOCK_CELLS + 1;
        for br in 0..self.block_rows() {
            for bc in 0..self.block_cols {
                let (r0, c0) = (br * BLOCK_CELLS, bc * BLOCK_CELLS);
                let r1 = (r0 + BLOCK_CELLS).min(self.map.rows - 1);
                let c1 = (c0 + BLOCK_CELLS).min(cols - 1);
                let (z_lo, z_hi) = self.block_range(br, bc);
                let (lo, hi) = (self.sample(r0, c0), self.sample(r1, c1));
                if !view.may_see(&V3::new(lo.x, lo.y, z_lo), &V3::new(hi.x, hi.y, z_hi)) {
                    continue;
                }
                for r in r0..=r1 {
                    for c in c0..=c1 {
                        verts[(r - r0) * STRIDE + c - c0] = view.vertex(&self.sample(r, c));
                    }
                }
                for r in 0..r1 - r0 {
                    for c in 0..c1 - c0 {
                        let v00 = &verts[r * STRIDE + c];
                        let v10 = &verts[r * STRIDE + c + 1];
                        let v01 = &verts[(r + 1) * STRIDE + c];
                        let v11 = &verts[(r + 1) * STRIDE + c + 1];
                        let patch = self.patch(r0 + r, c0 + c);
                        // Counter-clockwise seen from above (x east, y north).
                        let curved = patch.as_ref().map(|p| (p, self));
                        view.triangle([v00, v10, v11], true, curved, depth);
                        view.triangle([v00, v11, v01], true, curved, depth);
                    }
                }
            }
        }
        self.draw_walls(view, depth);
    }

    /// The plane z = 0 where a ray meets it beyond the map (and in a millimetre's band inside
    /// its edge, under the triangles, so that no rounding at the seam leaves a hole).
    fn draw_plane(&self, view: &View, depth: &mut [f32]) {
        let o = view.o;
        if o.z <= 0.0 {
            return;
        }
        let m = &self.map;
        let band = 1e-3;
        let lo = [m.origin.x as f32 + band, m.origin.y as f32 + band];
        let hi = [
            (m.origin.x + (m.cols - 1) as f64 * m.cell_size) as f32 - band,
            (m.origin.y + (m.rows - 1) as f64 * m.cell_size) as f32 - band,
        ];
        let [c0, c1, c2] = view.axes;
        for (row, b) in view.row_b.iter().enumerate() {
            let base = c0 + c2 * *b;
            let out = &mut depth[row * view.width..(row + 1) * view.width];
            for (d, a) in out.iter_mut().zip(view.col_a) {
                let ray = base + c1 * *a;
                if ray.z < -1e-9 {
                    let t = -o.z / ray.z;
                    let (x, y) = (o.x + t * ray.x, o.y + t * ray.y);
                    if !(lo[0] < x && x < hi[0] && lo[1] < y && y < hi[1]) {
                        *d = t;
                    }
                }
            }
        }
    }

    /// The vertical walls between each edge of the map and z = 0, where the terrain there is off
    /// zero (seen from both sides).
    fn draw_walls(&self, view: &View, depth: &mut [f32]) {
        let (rows, cols) = (self.map.rows, self.map.cols);
        let edge = |i: usize| -> (usize, usize) {
            // Walk the border once: bottom row, right column, top row, left column.
            if i < cols - 1 {
                (0, i)
            } else if i < cols - 1 + rows - 1 {
                (i - (cols - 1), cols - 1)
            } else if i < 2 * (cols - 1) + rows - 1 {
                (rows - 1, cols - 1 - (i - (cols - 1 + rows - 1)))
            } else {
                (rows - 1 - (i - (2 * (cols - 1) + rows - 1)), 0)
            }
        };
        let n = 2 * (cols - 1 + rows - 1);
        for i in 0..n {
            let (ra, ca) = edge(i);
            let (rb, cb) = edge((i + 1) % n);
            let (a, b) = (self.sample(ra, ca), self.sample(rb, cb));
            if a.z.abs() < 1e-6 && b.z.abs() < 1e-6 {
                continue;
            }
            let foot = |p: V3| V3::new(p.x, p.y, 0.0);
            if a.z * b.z < 0.0 {
                // The top crosses z = 0: a triangle on each side of the crossing.
                let s = a.z / (a.z - b.z);
                let x = foot(a + (b - a) * s);
                let [va, vb, vx, fa, fb] = [a, b, x, foot(a), foot(b)].map(|p| view.vertex(&p));
                view.triangle([&fa, &vx, &va], false, None, depth);
                view.triangle([&vx, &fb, &vb], false, None, depth);
            } else {
                let [va, vb, fa, fb] = [a, b, foot(a), foot(b)].map(|p| view.vertex(&p));
                view.triangle([&fa, &fb, &vb], false, None, depth);
                view.triangle([&fa, &vb, &va], false, None, depth);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::objects::tests::hills;
    use nalgebra::UnitQuaternion;

    const W: usize = 640;
    const H: usize = 480;

    /// The first crossing by steps of 5 mm growing by 0.02 % of the distance (4 cm at 200 m),
    /// to 1 km: finer than the march, which may step over a crest a ray only grazes.
    fn fine(t: &Terrain, o: &V3, d: &V3) -> f32 {
        let mut s = NEAR_M;
        while s < 1000.0 {
            let p = o + d * s;
            if p.z <= t.height_at(p.x, p.y) {
                return s;
            }
            s += 0.005 + 2e-4 * s;
        }
        f32::INFINITY
    }

    /// Whether two depths [m] agree: both sky, or within 5 cm and 1 %.
    fn agree(a: f32, b: f32) -> bool {
        (a.is_infinite() && b.is_infinite()) || (a - b).abs() <= 0.05 + 0.01 * a.min(b)
    }

    /// Draws `t` from each pose (eye [m]; yaw, pitch positive nose down, roll [rad]) and
    /// checks it per pixel against the march: at least 99.5 % of the pixels alike, at most
    /// 0.1 % off a finer march where the two differ, and no holes.
    fn check_against_the_march(t: &Terrain, poses: &[([f32; 3], [f32; 3])]) {
        let f = 0.5 * H as f64 / 30f64.to_radians().tan();
        let (cx, cy) = (0.5 * W as f64, 0.5 * H as f64);
        let col_a: Vec<f32> = (0..W)
            .map(|u| (-(u as f64 + 0.5 - cx) / f) as f32)
            .collect();
        let row_b: Vec<f32> = (0..H)
            .map(|v| (-(v as f64 + 0.5 - cy) / f) as f32)
            .collect();
        for &(eye, [yaw, pitch, roll]) in poses {
            let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            let m = q.to_rotation_matrix().into_inner();
            let axes = [0, 1, 2].map(|i| m.column(i).into_owned());
            let view = View {
                o: V3::from(eye),
                axes,
                k: [f, f, cx, cy],
                width: W,
                height: H,
                col_a: &col_a,
                row_b: &row_b,
            };
            assert!(!t.is_below(&view.o));
            let mut raster = vec![0.0; W * H];
            t.draw(&view, &mut raster);
            let ray = |i: usize| axes[0] + axes[1] * col_a[i % W] + axes[2] * row_b[i / W];
            let march: Vec<f32> = (0..W * H)
                .map(|i| t.march(&view.o, &ray(i), NEAR_M))
                .collect();
            let (mut same, mut terrain, mut holes) = (0, 0, 0);
            // Where the two disagree, the finer march decides.
            let (mut disputed, mut raster_right) = (0, 0);
            for i in 0..W * H {
                let (r, m) = (raster[i], march[i]);
                terrain += m.is_finite() as usize;
                if agree(r, m) {
                    same += 1;
                } else {
                    disputed += 1;
                    raster_right += agree(r, fine(t, &view.o, &ray(i))) as usize;
                }
                // A hole: sky drawn where the march and all eight of its neighbours meet ground.
                let (u, v) = (i % W, i / W);
                if r.is_infinite() && (1..W - 1).contains(&u) && (1..H - 1).contains(&v) {
                    let ground = |j: usize| march[j].is_finite();
                    holes += (v - 1..=v + 1).all(|y| (u - 1..=u + 1).all(|x| ground(y * W + x)))
                        as usize;
                }
            }
            let share = same as f64 / (W * H) as f64;
            let wrong = (disputed - raster_right) as f64 / (W * H) as f64;
            println!(
                "eye {eye:?} yaw, pitch, roll {:?}: {:.3} % of the pixels as marched; of the \
                 {disputed} others the finer march agrees on {raster_right}; {terrain} \
                 terrain pixels, {holes} holes",
                [yaw, pitch, roll],
                100.0 * share
            );
            assert!(terrain > W * H / 5, "{eye:?}: too little terrain in view");
            assert!(
                share >= 0.995,
                "{eye:?}: {share:.4} of the pixels as marched"
            );
            assert!(
                wrong <= 0.001,
                "{eye:?}: {wrong:.4} of the pixels off the fine march"
            );
            assert_eq!(holes, 0, "{eye:?}");
        }
    }

    #[test]
    fn the_drawn_terrain_has_the_marched_depth_at_nearly_every_pixel_from_any_pose() {
        // Eye [m] and yaw, pitch (positive: nose down), roll [rad]: low and high, level and
        // steep, rolled both ways, straight down, from beyond the map's edge, and 5 m up in a
        // valley looking a little up at a ridge.
        let poses = [
            ([-60.0, -40.0, 20.0], [0.6, 0.25, 0.0]),
            ([-60.0, -40.0, 20.0], [0.6, 0.25, 0.35]),
            ([10.0, -80.0, 8.0], [1.3, 0.05, -0.5]),
            ([40.0, 60.0, 30.0], [-2.0, 0.7, 0.2]),
            ([0.0, 0.0, 60.0], [0.3, 1.57, 0.0]),
            ([-130.0, 20.0, 10.0], [-0.2, 0.1, 0.1]),
            ([-70.0, 80.0, 5.0], [-0.9, -0.1, 0.0]),
            ([30.0, -10.0, 16.0], [2.5, 0.4, -1.2]),
        ];
        check_against_the_march(&hills(), &poses);
    }

    #[test]
    fn the_hill_of_car_by_a_hill_is_drawn_as_marched() {
        let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../sim/examples/hill.txt");
        let map = world::map::heightmap::load_text(std::path::Path::new(file)).unwrap();
        // Beside the road, level at the hill; from the road's start along it; from above it.
        let poses = [
            ([60.0, 10.0, 5.0], [1.57, 0.0, 0.05]),
            ([-5.0, 5.0, 6.0], [0.2, 0.1, 0.0]),
            ([40.0, 0.0, 25.0], [0.9, 0.6, -0.2]),
        ];
        check_against_the_march(&Terrain::new(map), &poses);
    }
}

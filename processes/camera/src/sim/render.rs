//! The simulated camera image: a pinhole camera at the drone's true position, looking along the
//! camera's true attitude, ray cast per pixel against the sky, the ground (flat at z = 0 or a
//! height map, drawn as triangles: [`super::terrain_raster`]), the map's primitives and the
//! actor.
//!
//! Conventions:
//! * World: local ENU, metres. Camera: FLU (x forward along the optical axis, y left, z up),
//!   rotated into ENU by `SimTruth::camera_q_enu_flu`. Image: u right, v down, pixel centres at
//!   half-integers, `u = cx - fx * y/x`, `v = cy - fy * z/x` for a camera-frame point (x, y, z).
//! * Depth is the distance along the optical axis (camera x), so a ray's parameter `t` is its
//!   depth: ray(u, v) = origin + t * R * (1, -(u - cx)/fx, -(v - cy)/fy).
//! * Work per frame: one plane intersection per pixel below the horizon (flat ground) or the
//!   height map's cells in view drawn into the depth buffer, and per primitive only the pixels
//!   inside the primitive's projected bounding rectangle.
//!
//! The person is composited from real pedestrian imagery (see [`super::sprites`]) as an upright
//! billboard anchored at the projected ground point, depth-tested per pixel against obstacles
//! and terrain. Cars, bicycles and motorcycles are drawn as shaded oriented boxes of the actor's
//! height (enough for geometry, not for a detector).

use super::sprites::SpriteSet;
use crate::params::Intrinsics;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use opencv::core::{Mat, Rect, Size, CV_8UC3};
use opencv::imgproc;
use opencv::prelude::*;
use shared_types::{ActorKind, SimTruth};
use std::sync::Arc;
use world::geometry::Primitive;
use world::map::heightmap::HeightMap;

use super::objects::{vehicle, Material, Object, Terrain, NEAR_M, V3};
use super::terrain_raster::View;
/// [m] the actor's billboard is hidden by terrain only where the terrain is this much nearer
/// than the actor's ground point (the ground just behind its feet must not hide it).
const GROUND_SLACK_M: f32 = 1.0;
/// [m] ground distance per sprite frame of the walk cycle (vtest walks ~1.4 m/s at 10 fps).
const WALK_M_PER_FRAME: f64 = 0.14;

/// Colours [R, G, B] of the scene.
#[derive(Debug, Clone, Copy)]
pub struct Palette {
    pub sky_zenith_rgb: [u8; 3],
    pub sky_horizon_rgb: [u8; 3],
    pub ground_rgb: [u8; 3],
}

/// What the renderer draws besides the actor.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    pub primitives: Vec<Primitive>,
    pub terrain: Option<HeightMap>,
}

/// What the last frame showed of the actor.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ActorInView {
    /// The unoccluded box the actor would cover (x, y, width, height) [px], if in front of the
    /// camera and at least partly inside the image.
    pub bbox: Option<Rect>,
    /// Opaque actor pixels actually drawn (after the depth test).
    pub pixels_drawn: usize,
    /// Opaque actor pixels inside the image before the depth test.
    pub pixels_in_image: usize,
    /// [m] depth of the actor's ground point along the optical axis.
    pub depth_m: f64,
}

/// Renders the simulated camera image. Create once; [`Renderer::render`] reuses its buffers.
pub struct Renderer {
    width: usize,
    height: usize,
    k: Intrinsics,
    palette: Palette,
    objects: Vec<Object>,
    terrain: Option<Terrain>,
    sprites: Arc<SpriteSet>,
    /// Per column: -(u + 0.5 - cx) / fx; per row: -(v + 0.5 - cy) / fy.
    col_a: Vec<f32>,
    row_b: Vec<f32>,
    image: Mat,
    /// Depth of the nearest obstacle per pixel (infinity: none).
    obstacle_t: Vec<f32>,
    /// Depth of the ground per pixel (infinity: sky).
    ground_t: Vec<f32>,
    sprite_scratch: (Mat, Mat),
    walked_m: f64,
    last_actor_xy: Option<[f64; 2]>,
    actor: ActorInView,
}

/// Pixels of a float RGB colour as BGR bytes (`as` saturates to 0..=255).
#[inline]
fn bgr(c: V3) -> [u8; 3] {
    [c.z as u8, c.y as u8, c.x as u8]
}

/// Aerial perspective: distant surfaces fade toward the horizon's colour.
#[inline]
fn fog(c: V3, t: f32, horizon: V3) -> V3 {
    // A rational stand-in for exp(-t / 600 m), close enough for haze and much cheaper.
    let f = 1.0 / (1.0 + t * (1.0 / 600.0) + 0.5 * (t * t) * (1.0 / 360_000.0));
    c * f + horizon * (1.0 - f)
}

fn rgb(c: [u8; 3]) -> V3 {
    V3::new(c[0] as f32, c[1] as f32, c[2] as f32)
}

/// A cheap integer hash of a lattice cell to [0, 1).
#[inline]
fn hash2(x: i32, y: i32) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343) ^ (y as u32).wrapping_mul(0xd816_3841);
    h ^= h >> 13;
    h = h.wrapping_mul(0x85eb_ca6b);
    h ^= h >> 16;
    (h & 0xffff) as f32 / 65536.0
}

impl Renderer {
    pub fn new(
        width: u32,
        height: u32,
        k: Intrinsics,
        palette: Palette,
        scene: Scene,
        sprites: Arc<SpriteSet>,
    ) -> opencv::Result<Self> {
        let (w, h) = (width as usize, height as usize);
        let col_a = (0..w)
            .map(|u| (-(u as f64 + 0.5 - k.cx) / k.fx) as f32)
            .collect();
        let row_b = (0..h)
            .map(|v| (-(v as f64 + 0.5 - k.cy) / k.fy) as f32)
            .collect();
        let image = Mat::new_rows_cols_with_default(
            h as i32,
            w as i32,
            CV_8UC3,
            opencv::core::Scalar::all(0.0),
        )?;
        Ok(Self {
            width: w,
            height: h,
            k,
            palette,
            objects: scene
                .primitives
                .iter()
                .map(Object::from_primitive)
                .collect(),
            terrain: scene.terrain.map(Terrain::new),
            sprites,
            col_a,
            row_b,
            image,
            obstacle_t: vec![f32::INFINITY; w * h],
            ground_t: vec![f32::INFINITY; w * h],
            sprite_scratch: (Mat::default(), Mat::default()),
            walked_m: 0.0,
            last_actor_xy: None,
            actor: ActorInView::default(),
        })
    }

    /// The image of the last [`Renderer::render`] (BGR, `width` x `height`).
    pub fn image(&self) -> &Mat {
        &self.image
    }

    /// What the last frame showed of the actor.
    pub fn actor_in_view(&self) -> ActorInView {
        self.actor
    }

    /// Depth along the optical axis of the nearest surface at pixel (u, v), infinity for sky.
    pub fn depth_at(&self, u: usize, v: usize) -> f32 {
        let i = v * self.width + u;
        self.obstacle_t[i].min(self.ground_t[i])
    }

    /// Renders the view of `truth` into [`Renderer::image`].
    pub fn render(&mut self, truth: &SimTruth) -> opencv::Result<&Mat> {
        let [w, x, y, z] = truth.camera_q_enu_flu;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let r = q.to_rotation_matrix();
        let m = r.matrix();
        let cam = Camera {
            o: Vector3::from(truth.drone_pos_enu_m).cast(),
            c0: m.column(0).into_owned().cast(),
            c1: m.column(1).into_owned().cast(),
            c2: m.column(2).into_owned().cast(),
        };
        let mut objects = std::mem::take(&mut self.objects);
        let n_static = objects.len();
        let kind = ActorKind::from_u8(truth.actor_kind).unwrap_or(ActorKind::Person);
        if kind != ActorKind::Person {
            objects.push(vehicle(truth, kind));
        }
        self.draw_background(&cam)?;
        for obj in &objects {
            self.draw_object(&cam, obj)?;
        }
        objects.truncate(n_static);
        self.objects = objects;
        self.actor = ActorInView::default();
        if kind == ActorKind::Person {
            self.draw_person(&cam, truth)?;
        }
        Ok(&self.image)
    }

    /// Sky and ground for every pixel; resets the depth buffers.
    fn draw_background(&mut self, cam: &Camera) -> opencv::Result<()> {
        let (w, h) = (self.width, self.height);
        let zenith = rgb(self.palette.sky_zenith_rgb);
        let horizon = rgb(self.palette.sky_horizon_rgb);
        let ground = rgb(self.palette.ground_rgb);
        let fy = self.k.fy as f32;
        let oz = cam.o.z;
        let terrain = self.terrain.take();
        if let Some(terrain) = &terrain {
            if terrain.is_below(&cam.o) {
                // Under the surface every ray meets it at once; rare (a crash), so marched.
                for v in 0..h {
                    for u in 0..w {
                        let d = cam.c0 + cam.c2 * self.row_b[v] + cam.c1 * self.col_a[u];
                        self.ground_t[v * w + u] = terrain.march(&cam.o, &d, NEAR_M);
                    }
                }
            } else {
                let view = View {
                    o: cam.o,
                    axes: [cam.c0, cam.c1, cam.c2],
                    k: [self.k.fx, self.k.fy, self.k.cx, self.k.cy],
                    width: w,
                    height: h,
                    col_a: &self.col_a,
                    row_b: &self.row_b,
                };
                terrain.draw(&view, &mut self.ground_t);
            }
        }
        let pixels = self.image.data_bytes_mut()?;
        for v in 0..h {
            let base = cam.c0 + cam.c2 * self.row_b[v];
            let row = &mut pixels[v * w * 3..(v + 1) * w * 3];
            let gt = &mut self.ground_t[v * w..(v + 1) * w];
            self.obstacle_t[v * w..(v + 1) * w].fill(f32::INFINITY);
            for u in 0..w {
                let d = base + cam.c1 * self.col_a[u];
                let t = match &terrain {
                    None if d.z < -1e-6 && oz > 0.0 => -oz / d.z,
                    None => f32::INFINITY,
                    Some(_) => gt[u],
                };
                let px = &mut row[u * 3..u * 3 + 3];
                if t.is_finite() {
                    gt[u] = t;
                    let (gx, gy) = (cam.o.x + t * d.x, cam.o.y + t * d.y);
                    // Metres a pixel spans on the ground, to fade detail before it aliases.
                    let footprint = t / fy * (d.norm() / d.z.abs().max(1e-3)).min(30.0);
                    let c = ground * ground_texture(gx, gy, footprint);
                    px.copy_from_slice(&bgr(fog(c, t, horizon)));
                } else {
                    gt[u] = f32::INFINITY;
                    let s = (d.z / d.norm()).max(0.0);
                    let k = s.sqrt();
                    px.copy_from_slice(&bgr(horizon * (1.0 - k) + zenith * k));
                }
            }
        }
        self.terrain = terrain;
        Ok(())
    }

    /// The pixel rectangle `[u0, u1) x [v0, v1)` an axis-aligned box can cover: the bounds of
    /// the projection of its part in front of the near plane (corners in front, and the points
    /// where its edges cross the near plane).
    fn screen_rect(&self, cam: &Camera, lo: &V3, hi: &V3) -> Option<(usize, usize, usize, usize)> {
        let corner = |i: usize| {
            let p = V3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            ) - cam.o;
            // Camera coordinates: depth, left, up.
            V3::new(p.dot(&cam.c0), p.dot(&cam.c1), p.dot(&cam.c2))
        };
        let corners: [V3; 8] = std::array::from_fn(corner);
        let (mut u0, mut u1, mut v0, mut v1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN);
        let (fx, fy, cx, cy) = (
            self.k.fx as f32,
            self.k.fy as f32,
            self.k.cx as f32,
            self.k.cy as f32,
        );
        let mut add = |q: &V3| {
            let u = cx - fx * q.y / q.x;
            let v = cy - fy * q.z / q.x;
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
        };
        let near = NEAR_M;
        for q in &corners {
            if q.x >= near {
                add(q);
            }
        }
        // The 12 edges join corners that differ in one bit.
        for i in 0..8 {
            for bit in [1, 2, 4] {
                let j = i | bit;
                if j == i {
                    continue;
                }
                let (a, b) = (corners[i], corners[j]);
                if (a.x < near) != (b.x < near) {
                    let s = (near - a.x) / (b.x - a.x);
                    add(&(a + (b - a) * s));
                }
            }
        }
        if u0 > u1 {
            return None;
        }
        let clip = |a: f32, n: usize| (a.clamp(0.0, n as f32) as usize).min(n);
        let r = (
            clip(u0 - 1.0, self.width),
            clip(u1 + 2.0, self.width),
            clip(v0 - 1.0, self.height),
            clip(v1 + 2.0, self.height),
        );
        (r.0 < r.1 && r.2 < r.3).then_some(r)
    }

    fn draw_object(&mut self, cam: &Camera, obj: &Object) -> opencv::Result<()> {
        let Some((u0, u1, v0, v1)) = self.screen_rect(cam, &obj.lo, &obj.hi) else {
            return Ok(());
        };
        let w = self.width;
        let sun = V3::new(0.4, 0.3, 0.85).normalize();
        let base = obj.material.rgb();
        let horizon = rgb(self.palette.sky_horizon_rgb);
        let pixels = self.image.data_bytes_mut()?;
        for v in v0..v1 {
            let rowd = cam.c0 + cam.c2 * self.row_b[v];
            for u in u0..u1 {
                let i = v * w + u;
                let d = rowd + cam.c1 * self.col_a[u];
                let Some((t, n)) = obj.hit(&cam.o, &d) else {
                    continue;
                };
                if t >= self.obstacle_t[i] || t >= self.ground_t[i] {
                    continue;
                }
                self.obstacle_t[i] = t;
                let p = cam.o + d * t;
                let mut c = base * (0.45 + 0.55 * n.dot(&sun).max(0.0));
                c *= match obj.material {
                    // Leaves: a coarse random pattern over the crown.
                    Material::Foliage => {
                        0.8 + 0.4
                            * hash2((p.x * 3.0) as i32 ^ (p.z * 3.0) as i32, (p.y * 3.0) as i32)
                    }
                    // Walls: a darker band of windows per 3 m storey.
                    Material::Building if n.z.abs() < 0.5 => {
                        let storey = fract(p.z / 3.0);
                        let bay = fract((p.x + p.y) / 2.5);
                        if (0.35..0.75).contains(&storey) && (0.2..0.8).contains(&bay) {
                            0.55
                        } else {
                            1.0
                        }
                    }
                    _ => 1.0,
                };
                pixels[i * 3..i * 3 + 3].copy_from_slice(&bgr(fog(c, t, horizon)));
            }
        }
        Ok(())
    }

    /// Projects an ENU point: (u, v, depth), or `None` behind the near plane.
    fn project(&self, cam: &Camera, p: &V3) -> Option<(f32, f32, f32)> {
        let q = p - cam.o;
        let x = q.dot(&cam.c0);
        (x > NEAR_M).then(|| {
            (
                self.k.cx as f32 - self.k.fx as f32 * q.dot(&cam.c1) / x,
                self.k.cy as f32 - self.k.fy as f32 * q.dot(&cam.c2) / x,
                x,
            )
        })
    }

    fn draw_person(&mut self, cam: &Camera, truth: &SimTruth) -> opencv::Result<()> {
        let a = truth.actor_pos_enu_m;
        if let Some([lx, ly]) = self.last_actor_xy {
            self.walked_m += ((a[0] - lx).powi(2) + (a[1] - ly).powi(2)).sqrt().min(5.0);
        }
        self.last_actor_xy = Some([a[0], a[1]]);
        let sprites = Arc::clone(&self.sprites);
        let Some(track) = sprites.tracks.first() else {
            return Ok(());
        };
        let frame_index = (self.walked_m / WALK_M_PER_FRAME) as usize % track.frames.len();
        let sprite = &track.frames[frame_index];
        let foot = V3::new(a[0] as f32, a[1] as f32, a[2] as f32);
        let head = foot + V3::new(0.0, 0.0, truth.actor_height_m as f32);
        let (Some((uf, vf, tf)), Some((_, vh, _))) =
            (self.project(cam, &foot), self.project(cam, &head))
        else {
            return Ok(());
        };
        let (sw, sh) = (sprite.bgr.cols() as f32, sprite.bgr.rows() as f32);
        let height_px = vf - vh;
        // Width from the unforeshortened scale: a pitched camera shortens the person, not
        // their width.
        let width_px = sw * (self.k.fx as f32 * truth.actor_height_m as f32 / tf) / sh;
        if height_px < 2.0 || width_px < 1.0 || height_px > 4.0 * self.height as f32 {
            return Ok(());
        }
        let (dw, dh) = (width_px.round() as i32, height_px.round() as i32);
        // Mirror so the person walks the way the actor faces on screen (sprites walk right).
        let yaw = truth.actor_yaw_enu_rad as f32;
        let heading = V3::new(yaw.cos(), yaw.sin(), 0.0);
        let faces_left = heading.dot(&cam.c1) > 0.0;
        let anchor = if faces_left {
            1.0 - sprite.anchor_x
        } else {
            sprite.anchor_x
        };
        let x0 = (uf - anchor * width_px).round() as i32;
        let y0 = (vf - height_px).round() as i32;
        self.actor.depth_m = tf as f64;
        let full = Rect::new(x0, y0, dw, dh);
        let image_rect = Rect::new(0, 0, self.width as i32, self.height as i32);
        let visible = full & image_rect;
        if visible.width <= 0 || visible.height <= 0 {
            return Ok(());
        }
        self.actor.bbox = Some(full);
        let interpolation = if dh < sprite.bgr.rows() {
            imgproc::INTER_AREA
        } else {
            imgproc::INTER_LINEAR
        };
        let (scaled_bgr, scaled_alpha) = &mut self.sprite_scratch;
        imgproc::resize(
            &sprite.bgr,
            scaled_bgr,
            Size::new(dw, dh),
            0.0,
            0.0,
            interpolation,
        )?;
        imgproc::resize(
            &sprite.alpha,
            scaled_alpha,
            Size::new(dw, dh),
            0.0,
            0.0,
            interpolation,
        )?;
        let src = scaled_bgr.data_bytes()?;
        let alpha = scaled_alpha.data_bytes()?;
        let (w, dwu) = (self.width, dw as usize);
        let pixels = self.image.data_bytes_mut()?;
        for y in visible.y..visible.y + visible.height {
            let sy = (y - y0) as usize;
            for x in visible.x..visible.x + visible.width {
                let sx = (x - x0) as usize;
                let sx = if faces_left { dwu - 1 - sx } else { sx };
                let a = alpha[sy * dwu + sx] as u32;
                if a == 0 {
                    continue;
                }
                if a > 127 {
                    self.actor.pixels_in_image += 1;
                }
                let i = y as usize * w + x as usize;
                if tf >= self.obstacle_t[i] || tf >= self.ground_t[i] + GROUND_SLACK_M {
                    continue;
                }
                if a > 127 {
                    self.actor.pixels_drawn += 1;
                }
                let s = &src[(sy * dwu + sx) * 3..(sy * dwu + sx) * 3 + 3];
                let p = &mut pixels[i * 3..i * 3 + 3];
                for c in 0..3 {
                    p[c] = ((s[c] as u32 * a + p[c] as u32 * (255 - a)) / 255) as u8;
                }
            }
        }
        Ok(())
    }
}

/// The camera of one frame: origin and the columns of camera(FLU) -> ENU.
struct Camera {
    o: V3,
    c0: V3,
    c1: V3,
    c2: V3,
}

/// Brightness factor of the ground at (x, y): 2 m tiles of varying shade and a fine grain, both
/// faded out when a pixel covers more ground than their scale.
#[inline]
fn ground_texture(x: f32, y: f32, footprint_m: f32) -> f32 {
    let checker = if (floor_i32(x * 0.1) + floor_i32(y * 0.1)) & 1 == 0 {
        0.06
    } else {
        -0.06
    };
    let mut k = 1.0 + checker;
    // Each hash only where it shows.
    let tile_k = (1.5 - footprint_m).clamp(0.0, 1.0);
    if tile_k > 0.0 {
        let tile = hash2(floor_i32(x * 0.5), floor_i32(y * 0.5)) - 0.5;
        k += 0.25 * tile * tile_k;
    }
    let grain_k = (1.0 - footprint_m * 5.0).clamp(0.0, 1.0);
    if grain_k > 0.0 {
        let grain = hash2(floor_i32(x * 4.0), floor_i32(y * 4.0)) - 0.5;
        k += 0.2 * grain * grain_k;
    }
    k
}

/// `x.rem_euclid(1.0)` without libm's `fmodf`.
#[inline]
fn fract(x: f32) -> f32 {
    x - floor_i32(x) as f32
}

/// `x.floor() as i32` without a call to libm's `floorf` (x86-64's baseline has no rounding
/// instruction); the same for |x| < 2^31.
#[inline]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i - (x < i as f32) as i32
}

//! Shared by the mapper's tests and its benchmark (included there with `#[path]`): scenes of
//! boxes and spheres, a pinhole depth camera and a LiDAR that ray-cast them analytically, and
//! camera poses looking at a target.

#![allow(dead_code)] // each test file uses its own part

use mapper::{DepthImage, GridSpec, Mapper, MapperConfig};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use world::geometry::{AxisAlignedBox, Primitive, Sphere};

/// A scene: the primitives the sensors see.
pub struct Scene {
    pub primitives: Vec<Primitive>,
}

impl Scene {
    /// A 4 x 3 x 3 m box standing on the ground (z = 0) at the origin.
    pub fn a_box() -> Self {
        Self {
            primitives: vec![
                ground(),
                Primitive::Box(AxisAlignedBox {
                    center: Vector3::new(0.0, 0.0, 1.5),
                    half_extents: Vector3::new(2.0, 1.5, 1.5),
                }),
            ],
        }
    }

    /// A sphere of 2 m radius centred 2.5 m above the ground.
    pub fn a_sphere() -> Self {
        Self {
            primitives: vec![
                ground(),
                Primitive::Sphere(Sphere {
                    center: Vector3::new(0.0, 0.0, 2.5),
                    radius: 2.0,
                }),
            ],
        }
    }

    /// The true signed distance at `p`, m.
    pub fn truth(&self, p: &Vector3<f64>) -> f64 {
        world::geometry::signed_distance(&self.primitives, p)
    }

    /// The first hit along `origin + t dir` (`t > 0`), as `t`.
    pub fn cast(&self, origin: &Vector3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        self.primitives
            .iter()
            .filter_map(|p| match p {
                Primitive::Box(b) => cast_box(origin, dir, b),
                Primitive::Sphere(s) => cast_sphere(origin, dir, s),
                _ => None,
            })
            .min_by(f64::total_cmp)
    }
}

/// The ground: a slab 1 m thick whose top is z = 0, 100 m across.
fn ground() -> Primitive {
    Primitive::Box(AxisAlignedBox {
        center: Vector3::new(0.0, 0.0, -0.5),
        half_extents: Vector3::new(50.0, 50.0, 0.5),
    })
}

fn cast_box(o: &Vector3<f64>, d: &Vector3<f64>, b: &AxisAlignedBox) -> Option<f64> {
    let (mut near, mut far) = (0.0_f64, f64::INFINITY);
    for a in 0..3 {
        let (lo, hi) = (
            b.center[a] - b.half_extents[a],
            b.center[a] + b.half_extents[a],
        );
        if d[a].abs() < 1e-12 {
            if o[a] < lo || o[a] > hi {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((lo - o[a]) / d[a], (hi - o[a]) / d[a]);
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
    }
    (near <= far && near > 0.0).then_some(near)
}

fn cast_sphere(o: &Vector3<f64>, d: &Vector3<f64>, s: &Sphere) -> Option<f64> {
    let oc = o - s.center;
    let (a, b, c) = (
        d.dot(d),
        2.0 * d.dot(&oc),
        oc.dot(&oc) - s.radius * s.radius,
    );
    let disc = b * b - 4.0 * a * c;
    let t = (-b - disc.max(0.0).sqrt()) / (2.0 * a);
    (disc >= 0.0 && t > 0.0).then_some(t)
}

/// A pinhole camera's intrinsics (square pixels, principal point at the centre).
#[derive(Clone, Copy)]
pub struct Pinhole {
    pub width: usize,
    pub height: usize,
    pub focal_px: f64,
}

impl Pinhole {
    pub fn vga() -> Self {
        Self {
            width: 640,
            height: 480,
            focal_px: 400.0,
        }
    }

    pub fn small() -> Self {
        Self {
            width: 160,
            height: 120,
            focal_px: 100.0,
        }
    }

    fn cx(&self) -> f64 {
        (self.width as f64 - 1.0) / 2.0
    }

    fn cy(&self) -> f64 {
        (self.height as f64 - 1.0) / 2.0
    }

    /// The z-depth image of `scene` from `pose` (camera to world, optical frame); 0 where
    /// nothing is hit.
    pub fn render(&self, scene: &Scene, pose: &Isometry3<f64>) -> Vec<f32> {
        let origin = pose.translation.vector;
        let mut depth = vec![0.0_f32; self.width * self.height];
        for row in 0..self.height {
            for col in 0..self.width {
                let ray = Vector3::new(
                    (col as f64 - self.cx()) / self.focal_px,
                    (row as f64 - self.cy()) / self.focal_px,
                    1.0,
                );
                // `ray` has unit z, so the ray parameter at the hit is its z-depth.
                if let Some(t) = scene.cast(&origin, &(pose.rotation * ray)) {
                    depth[row * self.width + col] = t as f32;
                }
            }
        }
        depth
    }

    /// `depth` as the mapper's input.
    pub fn image<'a>(&self, depth: &'a [f32]) -> DepthImage<'a> {
        DepthImage {
            width: self.width,
            height: self.height,
            fx: self.focal_px,
            fy: self.focal_px,
            cx: self.cx(),
            cy: self.cy(),
            depth_m: depth,
        }
    }
}

/// The camera at `eye` looking at `target`, level (optical frame: z forward, x right, y down).
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(eye),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// `n` cameras on a circle of `radius` m at `height` m around `target`, from azimuth
/// `from_rad` to `to_rad`, all looking at it.
pub fn ring_of_views(
    target: Vector3<f64>,
    radius: f64,
    height: f64,
    from_rad: f64,
    to_rad: f64,
    n: usize,
) -> Vec<Isometry3<f64>> {
    (0..n)
        .map(|i| {
            let a = from_rad + (to_rad - from_rad) * i as f64 / (n.max(2) - 1) as f64;
            let eye = Vector3::new(
                target.x + radius * a.cos(),
                target.y + radius * a.sin(),
                height,
            );
            look_at(eye, target)
        })
        .collect()
}

/// A mapper on the box `lo`..`hi` in voxels of `voxel_m`, default settings.
pub fn mapper(lo: [f64; 3], hi: [f64; 3], voxel_m: f64) -> Mapper {
    let grid = GridSpec::from_bounds(Vector3::from(lo), Vector3::from(hi), voxel_m).unwrap();
    Mapper::new(MapperConfig::new(grid)).unwrap()
}

/// Integrates the views of `scene` from `poses`, one after the other.
pub fn scan(mapper: &mut Mapper, scene: &Scene, camera: &Pinhole, poses: &[Isometry3<f64>]) {
    for (n, pose) in poses.iter().enumerate() {
        let depth = camera.render(scene, pose);
        mapper
            .integrate_depth(n as u64 * 33_000_000, &camera.image(&depth), pose)
            .unwrap();
    }
}

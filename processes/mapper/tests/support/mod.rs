//! Shared by the mapper's tests and its benchmark (included there with `#[path]`): scenes of
//! boxes and spheres, a pinhole depth camera and a LiDAR that ray-cast them analytically, and
//! camera poses looking at a target.

#![allow(dead_code)] // each test file uses its own part

use mapper::{DepthImage, GridSpec, Mapper, MapperConfig};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use world::geometry::{AxisAlignedBox, Primitive, Sphere, VerticalCylinder};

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

    /// A yard 60 m across: the ground, a dozen boxes (sheds, walls, a tall block) and a dozen
    /// vertical cylinders (trees, poles), placed around the origin and clear of a ring of
    /// 10 m radius at 3 m height where a drone can fly.
    pub fn a_yard() -> Self {
        let mut primitives = vec![ground()];
        let boxes = [
            ([0.0, 0.0, 2.0], [3.0, 2.0, 2.0]),
            ([16.0, 4.0, 3.0], [2.0, 5.0, 3.0]),
            ([-15.0, -6.0, 1.5], [4.0, 2.0, 1.5]),
            ([5.0, -17.0, 5.0], [3.0, 3.0, 5.0]),
            ([-6.0, 16.0, 1.0], [6.0, 0.5, 1.0]),
            ([22.0, -12.0, 2.5], [2.0, 2.0, 2.5]),
            ([-22.0, 12.0, 4.0], [3.0, 4.0, 4.0]),
            ([3.0, 5.0, 0.75], [1.0, 1.0, 0.75]),
            ([-4.0, -4.5, 1.25], [1.5, 1.0, 1.25]),
            ([12.0, 14.0, 1.0], [1.0, 3.0, 1.0]),
            ([-13.0, -16.0, 3.5], [2.5, 1.5, 3.5]),
            ([25.0, 20.0, 6.0], [4.0, 4.0, 6.0]),
        ];
        for (c, h) in boxes {
            primitives.push(Primitive::Box(AxisAlignedBox {
                center: Vector3::from(c),
                half_extents: Vector3::from(h),
            }));
        }
        let cylinders = [
            ([13.0, -3.0], 0.4, 6.0),
            ([-12.0, 3.0], 0.6, 8.0),
            ([7.0, 13.5], 0.3, 4.0),
            ([-8.0, -14.0], 0.5, 7.0),
            ([0.5, -14.0], 1.0, 3.0),
            ([-16.0, 8.0], 0.4, 5.0),
            ([18.0, -8.0], 0.8, 9.0),
            ([-3.0, 13.0], 0.3, 6.0),
            ([4.0, -5.5], 0.5, 2.5),
            ([-5.0, 5.0], 0.7, 4.5),
            ([20.0, 10.0], 1.5, 3.0),
            ([-20.0, -20.0], 0.5, 10.0),
        ];
        for (xy, r, top) in cylinders {
            primitives.push(Primitive::Cylinder(VerticalCylinder {
                center_xy: nalgebra::Vector2::from(xy),
                radius: r,
                z_min: 0.0,
                z_max: top,
            }));
        }
        Self { primitives }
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
                Primitive::Cylinder(c) => cast_cylinder(origin, dir, c),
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

fn cast_cylinder(o: &Vector3<f64>, d: &Vector3<f64>, c: &VerticalCylinder) -> Option<f64> {
    // The ray within the infinite cylinder's side, then clipped to the height slab.
    let (ox, oy) = (o.x - c.center_xy.x, o.y - c.center_xy.y);
    let (a, b, cc) = (
        d.x * d.x + d.y * d.y,
        2.0 * (ox * d.x + oy * d.y),
        ox * ox + oy * oy - c.radius * c.radius,
    );
    let (mut near, mut far) = if a < 1e-12 {
        if cc > 0.0 {
            return None;
        }
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        let disc = b * b - 4.0 * a * cc;
        if disc < 0.0 {
            return None;
        }
        let s = disc.sqrt();
        ((-b - s) / (2.0 * a), (-b + s) / (2.0 * a))
    };
    if d.z.abs() < 1e-12 {
        if o.z < c.z_min || o.z > c.z_max {
            return None;
        }
    } else {
        let (t0, t1) = ((c.z_min - o.z) / d.z, (c.z_max - o.z) / d.z);
        near = near.max(t0.min(t1));
        far = far.min(t0.max(t1));
    }
    (near <= far && near > 0.0).then_some(near)
}

/// A spinning LiDAR: `beams` beams spread evenly from `lowest_deg` to `highest_deg` of
/// elevation, fired every `azimuth_step_deg` all round, returning within `range_m`.
#[derive(Clone, Copy)]
pub struct Lidar {
    pub beams: usize,
    pub lowest_deg: f64,
    pub highest_deg: f64,
    pub azimuth_step_deg: f64,
    pub range_m: f64,
}

impl Lidar {
    /// 16 beams from -45 to +15 degrees, 1 degree of azimuth (360 columns), 20 m range.
    pub fn sixteen_beams() -> Self {
        Self {
            beams: 16,
            lowest_deg: -45.0,
            highest_deg: 15.0,
            azimuth_step_deg: 1.0,
            range_m: 20.0,
        }
    }

    /// One sweep of `scene` from `origin` (level sensor): the returns within range, and the
    /// directions of the beams that returned nothing.
    pub fn sweep(
        &self,
        scene: &Scene,
        origin: &Vector3<f64>,
    ) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let (mut points, mut open) = (Vec::new(), Vec::new());
        let columns = (360.0 / self.azimuth_step_deg).round() as usize;
        for b in 0..self.beams {
            let el = (self.lowest_deg
                + (self.highest_deg - self.lowest_deg) * b as f64 / (self.beams.max(2) - 1) as f64)
                .to_radians();
            for a in 0..columns {
                let az = (a as f64 * self.azimuth_step_deg).to_radians();
                let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
                match scene.cast(origin, &dir) {
                    Some(t) if t <= self.range_m => points.push(origin + dir * t),
                    _ => open.push(dir),
                }
            }
        }
        (points, open)
    }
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

    pub fn cx(&self) -> f64 {
        (self.width as f64 - 1.0) / 2.0
    }

    pub fn cy(&self) -> f64 {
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

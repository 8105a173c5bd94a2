//! Where the actor is, from the camera alone (the JFR 2020 successor of the paper does this
//! instead of a GPS module on the actor): the tracker's box, the camera's intrinsics, the
//! gimbal's attitude and the drone's pose give the actor's ground point with a covariance.
//!
//! Two estimates, from one box:
//! - **Foot ray.** The ray through the box's bottom centre (the actor's feet) meets the ground:
//!   a plane, a slope or the terrain's height map (marched, then refined by bisection). Precise
//!   across the line of sight; along it, a small tilt error moves the point far when the ray
//!   grazes the ground.
//! - **Size.** The box's top and bottom rays hold a vertical segment of the class's typical
//!   height at one distance only: independent of the ground, but only as good as the class
//!   height (a child is not an adult), and weak when the box is small.
//!
//! They are combined by their information at the nominal values, and the covariance of the
//! combination is the first-order propagation (Jacobian by central differences) of every error
//! source through the whole estimate: pixel noise on the box edges, the attitude's three small
//! rotations, the camera's position and the class height's spread. The two estimates share the
//! attitude and position errors, so the combination is not treated as two independent ones:
//! its covariance comes from the same propagation.
//!
//! Pure: no IPC, no clock.

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

/// A pinhole camera in pixels (origin top-left, x right, y down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    pub fx_px: f64,
    pub fy_px: f64,
    pub cx_px: f64,
    pub cy_px: f64,
}

impl Intrinsics {
    /// Square pixels, centred principal point, the vertical field of view of an image
    /// `width` x `height`.
    pub fn from_vertical_fov(width_px: f64, height_px: f64, vertical_fov_rad: f64) -> Self {
        let f = 0.5 * height_px / (0.5 * vertical_fov_rad).tan();
        Self {
            fx_px: f,
            fy_px: f,
            cx_px: 0.5 * width_px,
            cy_px: 0.5 * height_px,
        }
    }

    /// The direction of pixel `(u, v)` in the camera frame (FLU: x along the optical axis, y
    /// left, z up), not normalised (its x is 1).
    pub fn ray(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new(
            1.0,
            -(u - self.cx_px) / self.fx_px,
            -(v - self.cy_px) / self.fy_px,
        )
    }
}

/// The camera's pose: position and attitude (camera FLU -> ENU), with their uncertainty.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    pub pos_enu_m: Vector3<f64>,
    pub q_enu_cam: UnitQuaternion<f64>,
    /// [m] standard deviation of each position axis (the flight controller's estimate).
    pub pos_std_m: f64,
    /// [rad] standard deviation of each small rotation (the gimbal's and the vehicle's
    /// attitude estimate, and their time alignment with the frame).
    pub att_std_rad: f64,
}

/// The tracker's box, in pixels, with the noise of its edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting {
    pub x_px: f64,
    pub y_px: f64,
    pub w_px: f64,
    pub h_px: f64,
    /// [px] standard deviation of each edge.
    pub edge_std_px: f64,
}

/// What the actor is, for its size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorSize {
    /// [m] typical height (a standing adult 1.75, a car 1.5, a cyclist 1.7).
    pub height_m: f64,
    /// [m] its spread over the class.
    pub height_std_m: f64,
}

/// The ground the actor stands on.
pub trait Ground {
    /// [m] the ground's height at `(x, y)`, ENU; None where it is not known.
    fn height_at(&self, x: f64, y: f64) -> Option<f64>;
}

/// A plane through `(0, 0, z0_m)` rising `slope_e` per metre east and `slope_n` per metre north
/// (flat ground: slopes 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub z0_m: f64,
    pub slope_e: f64,
    pub slope_n: f64,
}

impl Ground for Plane {
    fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        Some(self.z0_m + self.slope_e * x + self.slope_n * y)
    }
}

impl Ground for world::map::heightmap::HeightMap {
    fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        world::map::heightmap::HeightMap::height_at(self, x, y)
    }
}

/// Which estimates the position combines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The foot ray met the ground and the size gave a depth: both, by their information.
    FootAndSize,
    /// The foot ray missed the ground (above the horizon, beyond the range, off the map).
    SizeOnly,
}

/// The actor's ground point from one sighting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Localised {
    /// [m] ENU: where the actor's feet are.
    pub pos_enu_m: Vector3<f64>,
    /// [m²] its covariance.
    pub cov_m2: Matrix3<f64>,
    pub method: Method,
    /// [m] camera to actor.
    pub range_m: f64,
}

/// Why a sighting gives no position.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LocaliseError {
    #[error("the box is not a box ({0})")]
    BadBox(&'static str),
    #[error("the actor is behind the camera")]
    Behind,
    #[error("the estimate is not a number")]
    NotFinite,
}

/// [m] the foot ray is followed no further than this.
pub const MAX_RANGE_M: f64 = 400.0;
/// [m] marching step along the foot ray over a height map (then refined to 1 mm).
const MARCH_STEP_M: f64 = 0.5;

/// The error sources, in the order the Jacobian takes them: the box's four edges (left, top,
/// right, bottom), three small rotations of the camera (about ENU x, y, z), the camera's three
/// position axes, the class height.
const SOURCES: usize = 11;

/// Localises the actor of `s` seen from `pose` with `k`, standing on `ground`.
pub fn localise(
    s: &Sighting,
    k: &Intrinsics,
    pose: &CameraPose,
    size: &ActorSize,
    ground: &dyn Ground,
) -> Result<Localised, LocaliseError> {
    if !(s.w_px > 0.0 && s.h_px > 1.0) {
        return Err(LocaliseError::BadBox("width or height not positive"));
    }
    if ![s.x_px, s.y_px, s.w_px, s.h_px, s.edge_std_px]
        .iter()
        .all(|v| v.is_finite())
    {
        return Err(LocaliseError::BadBox("not finite"));
    }
    let nominal = Inputs::of(s, pose, size);
    let foot_est = by_foot_ray(&nominal, k, ground);
    // Each estimate's own covariance at the nominal values fixes the weights.
    let sigma = source_std(s, pose, size);
    let cov_size = propagate(&nominal, &sigma, |i| by_size(i, k));
    let (weights, method) = match foot_est.and_then(|_| {
        let cov_foot = propagate(&nominal, &sigma, |i| by_foot_ray(i, k, ground))?;
        information_weights(&cov_foot, &cov_size?)
    }) {
        Some(w) => (w, Method::FootAndSize),
        None => ((Matrix3::zeros(), Matrix3::identity()), Method::SizeOnly),
    };
    // The combination as a function of the inputs, with the weights held fixed: a foot ray
    // that misses under a perturbation falls back on the size estimate.
    let combined = |i: &Inputs| -> Option<Vector3<f64>> {
        let b = by_size(i, k)?;
        let a = match method {
            Method::FootAndSize => by_foot_ray(i, k, ground).unwrap_or(b),
            Method::SizeOnly => b,
        };
        Some(weights.0 * a + weights.1 * b)
    };
    let pos = combined(&nominal).ok_or(LocaliseError::Behind)?;
    let cov = propagate(&nominal, &sigma, combined).ok_or(LocaliseError::NotFinite)?;
    if !(pos.iter().all(|v| v.is_finite()) && cov.iter().all(|v| v.is_finite())) {
        return Err(LocaliseError::NotFinite);
    }
    Ok(Localised {
        pos_enu_m: pos,
        cov_m2: cov,
        method,
        range_m: (pos - pose.pos_enu_m).norm(),
    })
}

/// Everything an estimate depends on, so that it can be perturbed source by source.
#[derive(Debug, Clone, Copy)]
struct Inputs {
    /// Left, top, right, bottom edges [px].
    edges: [f64; 4],
    q: UnitQuaternion<f64>,
    eye: Vector3<f64>,
    height_m: f64,
}

impl Inputs {
    fn of(s: &Sighting, pose: &CameraPose, size: &ActorSize) -> Self {
        Self {
            edges: [s.x_px, s.y_px, s.x_px + s.w_px, s.y_px + s.h_px],
            q: pose.q_enu_cam,
            eye: pose.pos_enu_m,
            height_m: size.height_m,
        }
    }

    /// These inputs with source `j` moved by `d`.
    fn moved(&self, j: usize, d: f64) -> Self {
        let mut i = *self;
        match j {
            0..=3 => i.edges[j] += d,
            4..=6 => {
                let mut axis = Vector3::zeros();
                axis[j - 4] = d;
                i.q = UnitQuaternion::from_scaled_axis(axis) * i.q;
            }
            7..=9 => i.eye[j - 7] += d,
            _ => i.height_m += d,
        }
        i
    }
}

fn source_std(s: &Sighting, pose: &CameraPose, size: &ActorSize) -> [f64; SOURCES] {
    let e = s.edge_std_px.max(0.0);
    let a = pose.att_std_rad.max(0.0);
    let p = pose.pos_std_m.max(0.0);
    [e, e, e, e, a, a, a, p, p, p, size.height_std_m.max(0.0)]
}

/// The ground point from the box's size: the actor is a vertical segment of the class height
/// whose feet lie on the ray through the box's bottom centre and whose head on the ray through
/// its top centre; the two distances along them (least squares over the three axes) place it.
/// Exact for a box that fits the actor, whatever the camera's tilt.
fn by_size(i: &Inputs, k: &Intrinsics) -> Option<Vector3<f64>> {
    let [l, t, r, b] = i.edges;
    if b - t <= 1.0 {
        return None;
    }
    let u = 0.5 * (l + r);
    let (down, up) = (i.q * k.ray(u, b), i.q * k.ray(u, t));
    // b_head * up - a_feet * down = (0, 0, height).
    let m = nalgebra::Matrix3x2::from_columns(&[-down, up]);
    let ab =
        (m.transpose() * m).try_inverse()? * m.transpose() * Vector3::new(0.0, 0.0, i.height_m);
    if !(ab[0] > 0.0 && ab[1] > 0.0) {
        return None;
    }
    Some(i.eye + down * ab[0])
}

/// The ground point where the ray through the box's bottom centre meets `ground`.
fn by_foot_ray(i: &Inputs, k: &Intrinsics, ground: &dyn Ground) -> Option<Vector3<f64>> {
    let [l, _, r, b] = i.edges;
    let d = (i.q * k.ray(0.5 * (l + r), b)).normalize();
    let above = |t: f64| {
        let p = i.eye + d * t;
        ground.height_at(p.x, p.y).map(|g| p.z - g)
    };
    // Start above the ground.
    if above(0.0)? <= 0.0 {
        return None;
    }
    let (mut t0, mut t1) = (0.0, MARCH_STEP_M);
    loop {
        if t1 > MAX_RANGE_M {
            return None;
        }
        if above(t1)? <= 0.0 {
            break;
        }
        (t0, t1) = (t1, t1 + MARCH_STEP_M);
    }
    // Bisection to 1 mm.
    while t1 - t0 > 1e-3 {
        let m = 0.5 * (t0 + t1);
        if above(m)? > 0.0 {
            t0 = m;
        } else {
            t1 = m;
        }
    }
    Some(i.eye + d * (0.5 * (t0 + t1)))
}

/// The covariance of `f` at `x` for independent sources of standard deviation `sigma`:
/// J diag(sigma²) Jᵀ, the Jacobian by central differences of one standard deviation's tenth.
fn propagate(
    x: &Inputs,
    sigma: &[f64; SOURCES],
    f: impl Fn(&Inputs) -> Option<Vector3<f64>>,
) -> Option<Matrix3<f64>> {
    let mut j = SMatrix::<f64, 3, SOURCES>::zeros();
    for (s, &sd) in sigma.iter().enumerate() {
        if sd == 0.0 {
            continue;
        }
        let h = 0.1 * sd;
        let (plus, minus) = (f(&x.moved(s, h))?, f(&x.moved(s, -h))?);
        // Each column already scaled by its standard deviation.
        j.set_column(s, &((plus - minus) / (2.0 * h) * sd));
    }
    Some(j * j.transpose())
}

/// Weights (Wa, Wb) with Wa + Wb = I combining estimates of covariance `a` and `b` by their
/// information; None when either covariance cannot be inverted.
fn information_weights(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    // A tiny floor keeps a direction one estimate does not constrain invertible.
    let floor = Matrix3::identity() * 1e-6;
    let (ia, ib) = ((a + floor).try_inverse()?, (b + floor).try_inverse()?);
    let p = (ia + ib).try_inverse()?;
    Some((p * ia, p * ib))
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::map::heightmap::HeightMap;

    const W: f64 = 640.0;
    const H: f64 = 480.0;

    fn k() -> Intrinsics {
        Intrinsics::from_vertical_fov(W, H, 60f64.to_radians())
    }

    /// A camera at `eye` looking at `target` (level horizon: camera y stays horizontal).
    fn looking_at(eye: Vector3<f64>, target: Vector3<f64>) -> CameraPose {
        let fwd = (target - eye).normalize();
        let left = Vector3::z().cross(&fwd).normalize();
        let up = fwd.cross(&left);
        let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[fwd, left, up]));
        CameraPose {
            pos_enu_m: eye,
            q_enu_cam: UnitQuaternion::from_rotation_matrix(&r),
            pos_std_m: 0.3,
            att_std_rad: 0.5f64.to_radians(),
        }
    }

    /// Pixel of ENU point `p` seen from `pose`.
    fn pixel(pose: &CameraPose, p: &Vector3<f64>) -> (f64, f64) {
        let c = pose.q_enu_cam.inverse() * (p - pose.pos_enu_m);
        let k = k();
        (k.cx_px - k.fx_px * c.y / c.x, k.cy_px - k.fy_px * c.z / c.x)
    }

    /// The box of a `height` m tall, 0.5 m wide actor standing at `feet`.
    fn box_of(pose: &CameraPose, feet: &Vector3<f64>, height: f64) -> Sighting {
        let (u_top, v_top) = pixel(pose, &(feet + Vector3::new(0.0, 0.0, height)));
        let (u_bot, v_bot) = pixel(pose, feet);
        let half_w = 0.25 * k().fy_px / (pose.q_enu_cam.inverse() * (feet - pose.pos_enu_m)).x;
        let u = 0.5 * (u_top + u_bot);
        Sighting {
            x_px: u - half_w,
            y_px: v_top,
            w_px: 2.0 * half_w,
            h_px: v_bot - v_top,
            edge_std_px: 1.5,
        }
    }

    const PERSON: ActorSize = ActorSize {
        height_m: 1.75,
        height_std_m: 0.1,
    };

    fn check(feet: Vector3<f64>, eye: Vector3<f64>, ground: &dyn Ground) -> Localised {
        let pose = looking_at(eye, feet + Vector3::new(0.0, 0.0, 0.9));
        let s = box_of(&pose, &feet, PERSON.height_m);
        let l = localise(&s, &k(), &pose, &PERSON, ground).unwrap();
        let err = (l.pos_enu_m - feet).norm();
        assert!(err < 0.05, "{:?} vs {feet:?}: {err:.3} m", l.pos_enu_m);
        assert_eq!(l.method, Method::FootAndSize);
        l
    }

    #[test]
    fn a_known_box_on_flat_ground_is_the_known_ground_point() {
        let flat = Plane {
            z0_m: 0.0,
            slope_e: 0.0,
            slope_n: 0.0,
        };
        let l = check(
            Vector3::new(12.0, 5.0, 0.0),
            Vector3::new(0.0, 0.0, 6.0),
            &flat,
        );
        assert!((l.range_m - Vector3::<f64>::new(12.0, 5.0, -6.0).norm()).abs() < 0.05);
    }

    #[test]
    fn a_known_box_on_a_slope_is_the_known_ground_point() {
        let slope = Plane {
            z0_m: 1.0,
            slope_e: 0.2,
            slope_n: -0.1,
        };
        let feet = Vector3::new(15.0, -4.0, 1.0 + 0.2 * 15.0 + 0.4);
        check(feet, Vector3::new(-2.0, 3.0, 12.0), &slope);
    }

    #[test]
    fn a_known_box_on_a_height_map_is_the_known_ground_point() {
        // A hill: z = 4 exp(-(r/10)^2) sampled every metre over 60 m.
        let n = 61;
        let heights: Vec<f64> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f64 - 30.0, (i / n) as f64 - 30.0);
                4.0 * (-(x * x + y * y) / 100.0).exp()
            })
            .collect();
        let map = HeightMap {
            origin: nalgebra::Vector2::new(-30.0, -30.0),
            cell_size: 1.0,
            rows: n,
            cols: n,
            heights,
        };
        let feet_xy = (3.0, 2.0);
        let z = map.height_at(feet_xy.0, feet_xy.1).unwrap();
        check(
            Vector3::new(feet_xy.0, feet_xy.1, z),
            Vector3::new(-15.0, -10.0, 10.0),
            &map,
        );
    }

    #[test]
    fn the_covariance_grows_with_range_and_along_the_line_of_sight() {
        let flat = Plane {
            z0_m: 0.0,
            slope_e: 0.0,
            slope_n: 0.0,
        };
        let eye = Vector3::new(0.0, 0.0, 5.0);
        let near = check(Vector3::new(10.0, 0.0, 0.0), eye, &flat);
        let far = check(Vector3::new(40.0, 0.0, 0.0), eye, &flat);
        assert!(far.cov_m2.trace() > 4.0 * near.cov_m2.trace());
        // Along the line of sight (east) more uncertain than across it (north).
        assert!(
            far.cov_m2[(0, 0)] > 3.0 * far.cov_m2[(1, 1)],
            "{}",
            far.cov_m2
        );
    }

    #[test]
    fn a_foot_ray_above_the_horizon_falls_back_on_the_size() {
        // The camera below a raised actor's feet: the foot ray never meets the flat ground.
        let flat = Plane {
            z0_m: -50.0,
            slope_e: 0.0,
            slope_n: 0.0,
        };
        let feet = Vector3::new(20.0, 0.0, 8.0);
        let pose = looking_at(
            Vector3::new(0.0, 0.0, 2.0),
            feet + Vector3::new(0.0, 0.0, 0.9),
        );
        let s = box_of(&pose, &feet, PERSON.height_m);
        let l = localise(&s, &k(), &pose, &PERSON, &flat).unwrap();
        assert_eq!(l.method, Method::SizeOnly);
        assert!((l.pos_enu_m - feet).norm() < 0.2, "{:?}", l.pos_enu_m);
    }

    #[test]
    fn a_degenerate_box_is_refused() {
        let flat = Plane {
            z0_m: 0.0,
            slope_e: 0.0,
            slope_n: 0.0,
        };
        let pose = looking_at(Vector3::new(0.0, 0.0, 5.0), Vector3::new(10.0, 0.0, 0.0));
        let mut s = box_of(&pose, &Vector3::new(10.0, 0.0, 0.0), 1.75);
        s.h_px = 0.0;
        assert!(localise(&s, &k(), &pose, &PERSON, &flat).is_err());
        s.h_px = f64::NAN;
        assert!(localise(&s, &k(), &pose, &PERSON, &flat).is_err());
    }

    #[test]
    fn the_stated_covariance_matches_the_errors_of_noisy_sightings() {
        use rand::{Rng, SeedableRng};
        use rand_distr::{Distribution, Normal};
        let flat = Plane {
            z0_m: 0.0,
            slope_e: 0.0,
            slope_n: 0.0,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut nees = Vec::new();
        for _ in 0..400 {
            let feet = Vector3::new(
                rng.random_range(8.0..30.0),
                rng.random_range(-8.0..8.0),
                0.0,
            );
            let truth = looking_at(
                Vector3::new(0.0, 0.0, 6.0),
                feet + Vector3::new(0.0, 0.0, 0.9),
            );
            let height = PERSON.height_m + PERSON.height_std_m * unit.sample(&mut rng);
            let mut s = box_of(&truth, &feet, height);
            let e = s.edge_std_px;
            let (l, t) = (
                s.x_px + e * unit.sample(&mut rng),
                s.y_px + e * unit.sample(&mut rng),
            );
            let (r, b) = (
                s.x_px + s.w_px + e * unit.sample(&mut rng),
                s.y_px + s.h_px + e * unit.sample(&mut rng),
            );
            (s.x_px, s.y_px, s.w_px, s.h_px) = (l, t, r - l, b - t);
            // What the drone believes: its pose and attitude with their errors.
            let mut believed = truth;
            let tilt = Vector3::from_fn(|_, _| truth.att_std_rad * unit.sample(&mut rng));
            believed.q_enu_cam = UnitQuaternion::from_scaled_axis(tilt) * truth.q_enu_cam;
            believed.pos_enu_m += Vector3::from_fn(|_, _| truth.pos_std_m * unit.sample(&mut rng));
            let Ok(est) = localise(&s, &k(), &believed, &PERSON, &flat) else {
                continue;
            };
            let err = est.pos_enu_m - feet;
            nees.push((err.transpose() * est.cov_m2.try_inverse().unwrap() * err)[0]);
        }
        let mean = nees.iter().sum::<f64>() / nees.len() as f64;
        eprintln!("mean NEES {mean:.2} over {} sightings", nees.len());
        // Consistent: the normalised error squared averages the dimension, 3.
        assert!(nees.len() > 390);
        assert!((2.2..4.0).contains(&mean), "mean NEES {mean:.2}");
    }
}

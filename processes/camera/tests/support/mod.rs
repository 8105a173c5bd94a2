//! Shared by the camera's simulated-view tests and its render benchmark (included there with
//! `#[path]`): the camera pose looking at a point, the trees both scenes are made of, and the
//! palette of the default parameters, so that what the benchmark times is what the tests check.

use camera::sim::Palette;
use camera::SimViewParams;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};
use world::geometry::{Primitive, Sphere, VerticalCylinder};

/// camera(FLU) -> ENU looking from `eye` at `target`, no roll.
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>) -> [f64; 4] {
    let f = (target - eye).normalize();
    let left = Vector3::z().cross(&f).normalize();
    let up = f.cross(&left);
    let m = Matrix3::from_columns(&[f, left, up]);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    [q.w, q.i, q.j, q.k]
}

/// A tree standing at ENU (`x_m`, `y_m`): a 3 m trunk and a 2 m crown centred 4.5 m up.
pub fn tree(x_m: f64, y_m: f64) -> [Primitive; 2] {
    [
        Primitive::Cylinder(VerticalCylinder {
            center_xy: Vector2::new(x_m, y_m),
            radius: 0.25,
            z_min: 0.0,
            z_max: 3.0,
        }),
        Primitive::Sphere(Sphere {
            center: Vector3::new(x_m, y_m, 4.5),
            radius: 2.0,
        }),
    ]
}

/// The sky and ground colours of `params`.
pub fn palette(params: &SimViewParams) -> Palette {
    Palette {
        sky_zenith_rgb: params.sky_zenith_rgb,
        sky_horizon_rgb: params.sky_horizon_rgb,
        ground_rgb: params.ground_rgb,
    }
}

//! WGS-84 geodetic coordinates, ECEF, and a local East-North-Up frame about a fixed origin.
//!
//! The whole system works in one local ENU frame; geodetic coordinates (the actor's GPS, the
//! simulator's GPS output) are converted here, once, with exact ellipsoid formulas rather than a
//! flat-earth approximation, so a few kilometres from the origin are still accurate to well
//! under a millimetre.

use nalgebra::{Matrix3, Vector3};
use serde::Deserialize;

/// WGS-84 semi-major axis [m].
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// WGS-84 first eccentricity squared.
const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A geodetic position on the WGS-84 ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geodetic {
    /// Latitude [deg], positive north.
    pub lat_deg: f64,
    /// Longitude [deg], positive east.
    pub lon_deg: f64,
    /// Height above the WGS-84 ellipsoid [m] (not above mean sea level).
    pub alt_m: f64,
}

/// Why a geodetic coordinate was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeodeticError {
    #[error(
        "geodetic coordinate is not finite: lat {lat_deg} deg, lon {lon_deg} deg, alt {alt_m} m"
    )]
    NonFinite {
        lat_deg: f64,
        lon_deg: f64,
        alt_m: f64,
    },
    #[error("latitude {0} deg is outside -90..=90")]
    LatitudeOutOfRange(f64),
    #[error("longitude {0} deg is outside -180..=180")]
    LongitudeOutOfRange(f64),
}

impl Geodetic {
    /// A checked geodetic position: finite, latitude within ±90°, longitude within ±180°.
    pub fn new(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Result<Self, GeodeticError> {
        let g = Self {
            lat_deg,
            lon_deg,
            alt_m,
        };
        g.validate()?;
        Ok(g)
    }

    /// Checks a position built field by field (for example from a config file or a packet).
    pub fn validate(&self) -> Result<(), GeodeticError> {
        let Self {
            lat_deg,
            lon_deg,
            alt_m,
        } = *self;
        if !(lat_deg.is_finite() && lon_deg.is_finite() && alt_m.is_finite()) {
            return Err(GeodeticError::NonFinite {
                lat_deg,
                lon_deg,
                alt_m,
            });
        }
        if !(-90.0..=90.0).contains(&lat_deg) {
            return Err(GeodeticError::LatitudeOutOfRange(lat_deg));
        }
        if !(-180.0..=180.0).contains(&lon_deg) {
            return Err(GeodeticError::LongitudeOutOfRange(lon_deg));
        }
        Ok(())
    }

    /// Earth-centred, earth-fixed coordinates [m].
    pub fn to_ecef(&self) -> Vector3<f64> {
        let (sin_lat, cos_lat) = self.lat_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = self.lon_deg.to_radians().sin_cos();
        let n = prime_vertical_radius(sin_lat);
        Vector3::new(
            (n + self.alt_m) * cos_lat * cos_lon,
            (n + self.alt_m) * cos_lat * sin_lon,
            (n * (1.0 - WGS84_E2) + self.alt_m) * sin_lat,
        )
    }

    /// The geodetic position of an ECEF point [m].
    ///
    /// Fixed-point iteration on latitude; each step shrinks the error by about e² (1/150), so it
    /// reaches 1e-12 rad (6 µm) in a handful of steps anywhere near the Earth's surface. The
    /// height formula stays well conditioned at the poles.
    pub fn from_ecef(ecef: &Vector3<f64>) -> Self {
        let p = ecef.x.hypot(ecef.y);
        let lon = ecef.y.atan2(ecef.x);
        let mut lat = ecef.z.atan2(p * (1.0 - WGS84_E2));
        for _ in 0..10 {
            let sin_lat = lat.sin();
            let n = prime_vertical_radius(sin_lat);
            let next = (ecef.z + WGS84_E2 * n * sin_lat).atan2(p);
            let done = (next - lat).abs() < 1e-13;
            lat = next;
            if done {
                break;
            }
        }
        let (sin_lat, cos_lat) = lat.sin_cos();
        let alt = p * cos_lat + ecef.z * sin_lat
            - WGS84_A_M * (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
        Self {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_m: alt,
        }
    }
}

/// Radius of curvature in the prime vertical, N(lat) [m].
fn prime_vertical_radius(sin_lat: f64) -> f64 {
    WGS84_A_M / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt()
}

/// A local East-North-Up tangent frame at a fixed geodetic origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    origin: Geodetic,
    origin_ecef: Vector3<f64>,
    /// Rows: the east, north and up unit vectors in ECEF.
    ecef_to_enu: Matrix3<f64>,
}

impl LocalFrame {
    /// The ENU frame whose origin is `origin` (checked with [`Geodetic::validate`]).
    pub fn new(origin: Geodetic) -> Result<Self, GeodeticError> {
        origin.validate()?;
        let (sin_lat, cos_lat) = origin.lat_deg.to_radians().sin_cos();
        let (sin_lon, cos_lon) = origin.lon_deg.to_radians().sin_cos();
        #[rustfmt::skip]
        let ecef_to_enu = Matrix3::new(
            -sin_lon,            cos_lon,           0.0,
            -sin_lat * cos_lon, -sin_lat * sin_lon, cos_lat,
             cos_lat * cos_lon,  cos_lat * sin_lon, sin_lat,
        );
        Ok(Self {
            origin,
            origin_ecef: origin.to_ecef(),
            ecef_to_enu,
        })
    }

    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// Local ENU position [m] of a geodetic point. Not validated: NaN in gives NaN out, so check
    /// untrusted input with [`Geodetic::validate`] first.
    pub fn to_enu(&self, g: &Geodetic) -> Vector3<f64> {
        self.ecef_to_enu * (g.to_ecef() - self.origin_ecef)
    }

    /// Geodetic position of a local ENU point [m].
    pub fn to_geodetic(&self, enu: &Vector3<f64>) -> Geodetic {
        Geodetic::from_ecef(&(self.origin_ecef + self.ecef_to_enu.transpose() * enu))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(lat: f64, lon: f64, alt: f64) -> LocalFrame {
        LocalFrame::new(Geodetic::new(lat, lon, alt).unwrap()).unwrap()
    }

    #[test]
    fn equator_prime_meridian_maps_to_semi_major_axis() {
        let ecef = Geodetic::new(0.0, 0.0, 0.0).unwrap().to_ecef();
        assert!((ecef - Vector3::new(WGS84_A_M, 0.0, 0.0)).norm() < 1e-9);
        let pole = Geodetic::new(90.0, 0.0, 0.0).unwrap().to_ecef();
        let b = WGS84_A_M * (1.0 - WGS84_F);
        assert!((pole - Vector3::new(0.0, 0.0, b)).norm() < 1e-6);
    }

    #[test]
    fn ecef_round_trip_is_sub_millimetre_everywhere() {
        for &lat in &[
            -90.0, -89.999, -45.0, -1e-9, 0.0, 12.3456, 47.3977, 89.9999, 90.0,
        ] {
            for &lon in &[-180.0, -73.9, 0.0, 8.5456, 179.999] {
                for &alt in &[-400.0, 0.0, 488.0, 10_000.0] {
                    let g = Geodetic::new(lat, lon, alt).unwrap();
                    let back = Geodetic::from_ecef(&g.to_ecef());
                    let err = (back.to_ecef() - g.to_ecef()).norm();
                    assert!(err < 1e-3, "{g:?} -> {back:?}: {err} m");
                    assert!((back.alt_m - alt).abs() < 1e-3, "{g:?} -> {back:?}");
                }
            }
        }
    }

    #[test]
    fn enu_round_trip_is_sub_millimetre_within_ten_kilometres() {
        let f = frame(47.397_742, 8.545_594, 488.0);
        for &(e, n, u) in &[
            (0.0, 0.0, 0.0),
            (1.0, -2.0, 3.0),
            (10_000.0, 0.0, 0.0),
            (-7_000.0, 7_000.0, 120.0),
            (3.3, 9_999.0, -50.0),
        ] {
            let enu = Vector3::new(e, n, u);
            let back = f.to_enu(&f.to_geodetic(&enu));
            assert!((back - enu).norm() < 1e-3, "{enu:?} -> {back:?}");
        }
    }

    #[test]
    fn one_arc_second_north_is_about_thirty_metres() {
        // Meridian radius of curvature M = a(1-e²)/(1-e² sin²φ)^1.5; at 45° it is 6 367 381.8 m,
        // so one arc-second is 30.870 m. The point at the same ellipsoidal height lies below
        // the tangent plane by d²/2R ≈ 0.07 mm.
        let f = frame(45.0 - 0.5 / 3600.0, 10.0, 0.0);
        let p = Geodetic::new(45.0 + 0.5 / 3600.0, 10.0, 0.0).unwrap();
        let enu = f.to_enu(&p) - f.to_enu(&Geodetic::new(45.0 - 0.5 / 3600.0, 10.0, 0.0).unwrap());
        let s = 45f64.to_radians().sin();
        let m = WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s).powf(1.5);
        let expected_north = m * (1.0 / 3600.0f64).to_radians();
        assert!((expected_north - 30.870).abs() < 1e-3);
        assert!((enu.y - expected_north).abs() < 1e-3, "north {} m", enu.y);
        assert!(enu.x.abs() < 1e-6, "east {} m", enu.x);
        assert!(enu.z.abs() < 1e-3 && enu.z < 0.0, "up {} m", enu.z);
    }

    #[test]
    fn one_arc_second_east_shrinks_with_cosine_of_latitude() {
        let f = frame(60.0, 0.0, 0.0);
        let enu = f.to_enu(&Geodetic::new(60.0, 1.0 / 3600.0, 0.0).unwrap());
        let n = prime_vertical_radius(60f64.to_radians().sin());
        let expected = n * 60f64.to_radians().cos() * (1.0 / 3600.0f64).to_radians();
        assert!(
            (enu.x - expected).abs() < 1e-3,
            "east {} m vs {expected}",
            enu.x
        );
        assert!(enu.y.abs() < 1e-3);
    }

    #[test]
    fn altitude_above_origin_is_up() {
        let f = frame(-33.9, 151.2, 20.0);
        let enu = f.to_enu(&Geodetic::new(-33.9, 151.2, 120.0).unwrap());
        assert!((enu - Vector3::new(0.0, 0.0, 100.0)).norm() < 1e-6);
    }

    #[test]
    fn invalid_coordinates_are_refused() {
        assert!(matches!(
            Geodetic::new(f64::NAN, 0.0, 0.0),
            Err(GeodeticError::NonFinite { .. })
        ));
        assert_eq!(
            Geodetic::new(91.0, 0.0, 0.0),
            Err(GeodeticError::LatitudeOutOfRange(91.0))
        );
        assert_eq!(
            Geodetic::new(0.0, -181.0, 0.0),
            Err(GeodeticError::LongitudeOutOfRange(-181.0))
        );
        let bad = Geodetic {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: f64::INFINITY,
        };
        assert!(LocalFrame::new(bad).is_err());
    }
}

//! The vision localiser: each box the tracker is tracking becomes an actor sighting, the
//! actor's ground point with its covariance ([`localise`]), stamped with
//! the frame's capture time so that the forecaster can place it against the GPS.
//!
//! The camera's pose at that time comes from the drone's position (`vehicle_state`) and the
//! gimbal's attitude (`gimbal_state`), each interpolated between the samples around the
//! frame's time (slerp for the attitude): a gimbal turning at 90 deg/s moves 9 degrees in the
//! 100 ms between two attitude reports, which would put a person 20 m away 3 m off. A frame
//! outside the samples (older than the history, or newer than the latest sample by more than
//! `max_extrapolation_ms`) is not localised, and counted.
//!
//! With each track it also places the latest forecast in that frame ([`in_view`]), for the
//! tracker to search around when it loses the actor.
//!
//! Pure: no IPC, no clock.

pub mod in_view;
pub mod localise;

use std::collections::VecDeque;

use crate::localise::{
    localise, ActorSize, CameraPose, Ground, Intrinsics, Method, Plane, Sighting,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rt_config::ParamError;
use serde::Deserialize;
use shared_types::{
    ActorForecast, ActorInView, ActorSighting, GimbalState, Message, SightingMethod, Track,
    VehicleState,
};
use world::map::heightmap::HeightMap;
use world::HeightMapSpec;

/// `[localiser.params]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocaliserParams {
    /// [deg] the camera's vertical field of view (square pixels, centred principal point) for
    /// the `[frames]` size; or give `intrinsics`.
    pub vertical_fov_deg: f64,
    /// [px] a calibrated camera's focal lengths and principal point, at the `[frames]` size.
    pub intrinsics: Option<IntrinsicsParams>,
    /// What the actor is, for its height: `person` (1.75 m), `car` (1.5 m), `bicycle` (1.7 m
    /// with its rider), or give `actor_height_m`.
    pub actor: ActorClass,
    /// [m] overrides the class's typical height.
    pub actor_height_m: Option<f64>,
    /// [m] overrides the class's height spread.
    pub actor_height_std_m: Option<f64>,
    /// [px] standard deviation of each edge of the tracker's box.
    pub edge_std_px: f64,
    /// [deg] standard deviation of the camera's attitude (the gimbal's and the vehicle's
    /// estimates, and their time alignment with the frame).
    pub attitude_std_deg: f64,
    /// [m] standard deviation of each axis of the drone's position.
    pub position_std_m: f64,
    /// [px] boxes shorter than this are not localised (too few pixels for a depth).
    pub min_box_height_px: f64,
    /// [ms] how far past the newest pose sample a frame may be and still be localised (the
    /// pose then extrapolated at its last rate).
    pub max_extrapolation_ms: f64,
    /// The ground: a height map (relative to the config file), flat at the origin's altitude
    /// without one.
    pub height_map: Option<HeightMapSpec>,
}

/// A camera's intrinsics, pixels.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsParams {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// An actor class by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActorClass {
    Person,
    Car,
    Bicycle,
}

impl Default for LocaliserParams {
    fn default() -> Self {
        Self {
            vertical_fov_deg: 60.0,
            intrinsics: None,
            actor: ActorClass::Person,
            actor_height_m: None,
            actor_height_std_m: None,
            edge_std_px: 2.0,
            attitude_std_deg: 0.7,
            position_std_m: 0.3,
            min_box_height_px: 16.0,
            max_extrapolation_ms: 60.0,
            height_map: None,
        }
    }
}

impl LocaliserParams {
    /// The actor's size.
    pub fn size(&self) -> ActorSize {
        let (h, sd) = match self.actor {
            ActorClass::Person => (1.75, 0.1),
            ActorClass::Car => (1.5, 0.15),
            ActorClass::Bicycle => (1.7, 0.15),
        };
        ActorSize {
            height_m: self.actor_height_m.unwrap_or(h),
            height_std_m: self.actor_height_std_m.unwrap_or(sd),
        }
    }

    /// The camera's intrinsics for frames `width` x `height`.
    pub fn intrinsics(&self, width_px: f64, height_px: f64) -> Intrinsics {
        match self.intrinsics {
            Some(k) => Intrinsics {
                fx_px: k.fx,
                fy_px: k.fy,
                cx_px: k.cx,
                cy_px: k.cy,
            },
            None => Intrinsics::from_vertical_fov(
                width_px,
                height_px,
                self.vertical_fov_deg.to_radians(),
            ),
        }
    }
}

impl rt_config::Params for LocaliserParams {
    fn validate(&self) -> Result<(), ParamError> {
        let check = ParamError::check_range;
        check("vertical_fov_deg", self.vertical_fov_deg, 1.0, 170.0)?;
        if let Some(k) = &self.intrinsics {
            check("intrinsics.fx", k.fx, 1.0, 1e6)?;
            check("intrinsics.fy", k.fy, 1.0, 1e6)?;
            check("intrinsics.cx", k.cx, -1e5, 1e5)?;
            check("intrinsics.cy", k.cy, -1e5, 1e5)?;
        }
        if let Some(h) = self.actor_height_m {
            check("actor_height_m", h, 0.1, 20.0)?;
        }
        if let Some(h) = self.actor_height_std_m {
            check("actor_height_std_m", h, 0.0, 5.0)?;
        }
        check("edge_std_px", self.edge_std_px, 0.0, 100.0)?;
        check("attitude_std_deg", self.attitude_std_deg, 0.0, 30.0)?;
        check("position_std_m", self.position_std_m, 0.0, 100.0)?;
        check("min_box_height_px", self.min_box_height_px, 2.0, 10_000.0)?;
        check(
            "max_extrapolation_ms",
            self.max_extrapolation_ms,
            0.0,
            1_000.0,
        )
    }
}

/// The ground of the localiser: the terrain's height map, or flat at 0 (the origin).
pub enum Terrain {
    Flat(Plane),
    Map(HeightMap),
}

impl Terrain {
    pub fn flat() -> Self {
        Terrain::Flat(Plane {
            z0_m: 0.0,
            slope_e: 0.0,
            slope_n: 0.0,
        })
    }

    fn ground(&self) -> &dyn Ground {
        match self {
            Terrain::Flat(p) => p,
            Terrain::Map(m) => m,
        }
    }
}

/// [ns] pose samples older than this behind the newest are forgotten.
const HISTORY_NS: u64 = 2_000_000_000;

/// Two samples (time, value) around a moment, and where the moment falls between them.
type Bracket<T> = ((u64, T), (u64, T), f64);

/// Samples of one pose quantity, oldest first.
#[derive(Debug, Default)]
struct History<T> {
    samples: VecDeque<(u64, T)>,
}

impl<T: Copy> History<T> {
    fn push(&mut self, t_ns: u64, v: T) {
        if self.samples.back().is_some_and(|(t, _)| *t >= t_ns) {
            return; // out of order or repeated: the newer one stays
        }
        self.samples.push_back((t_ns, v));
        while self
            .samples
            .front()
            .is_some_and(|(t, _)| t_ns - *t > HISTORY_NS)
        {
            self.samples.pop_front();
        }
    }

    /// The two samples around `t_ns` and where `t_ns` falls between them (0..1), or past the
    /// newest two by no more than `max_extra_ns` (a fraction above 1).
    fn around(&self, t_ns: u64, max_extra_ns: u64) -> Option<Bracket<T>> {
        let n = self.samples.len();
        if n < 2 {
            return None;
        }
        let i = self.samples.partition_point(|(t, _)| *t <= t_ns);
        let (a, b) = match i {
            0 => return None, // older than the history
            i if i == n => {
                let last = self.samples[n - 1];
                if t_ns - last.0 > max_extra_ns {
                    return None;
                }
                (self.samples[n - 2], last)
            }
            i => (self.samples[i - 1], self.samples[i]),
        };
        let x = (t_ns as f64 - a.0 as f64) / (b.0 as f64 - a.0 as f64);
        Some((a, b, x))
    }
}

/// What the localiser did with the boxes it got.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    pub sightings: u64,
    /// Not tracking (coasting or lost): no box to localise.
    pub not_tracking: u64,
    pub box_too_small: u64,
    /// No drone position or camera attitude around the frame's time.
    pub no_pose: u64,
    /// The geometry gave no position (behind the camera, not finite).
    pub not_localised: u64,
    pub size_only: u64,
    /// Frames the forecast was placed in (`actor_in_view`).
    pub in_view: u64,
}

/// Boxes in, sightings out.
pub struct Localiser {
    params: LocaliserParams,
    k: Intrinsics,
    size: ActorSize,
    terrain: Terrain,
    positions: History<Vector3<f64>>,
    attitudes: History<UnitQuaternion<f64>>,
    forecast: Option<Box<ActorForecast>>,
    size_px: (f64, f64),
    pub counters: Counters,
}

impl Localiser {
    /// For frames `width` x `height` on `terrain`.
    pub fn new(params: LocaliserParams, width_px: f64, height_px: f64, terrain: Terrain) -> Self {
        Self {
            k: params.intrinsics(width_px, height_px),
            size: params.size(),
            params,
            terrain,
            positions: History::default(),
            attitudes: History::default(),
            forecast: None,
            size_px: (width_px, height_px),
            counters: Counters::default(),
        }
    }

    pub fn on_vehicle_state(&mut self, s: &VehicleState) {
        self.positions
            .push(s.stamp.t_origin_ns, Vector3::from(s.pos_enu_m));
    }

    pub fn on_gimbal_state(&mut self, g: &GimbalState) {
        let [w, x, y, z] = g.q_enu_flu;
        self.attitudes.push(
            g.stamp.t_origin_ns,
            UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
        );
    }

    pub fn on_forecast(&mut self, f: &ActorForecast) {
        self.forecast = Some(Box::new(*f));
    }

    /// Where the latest forecast puts the actor's centre in track `t`'s frame (whatever the
    /// track's status), or `None` without a forecast covering the frame's time or a pose then.
    pub fn in_view(&mut self, t: &Track) -> Option<ActorInView> {
        let t_ns = t.stamp.t_origin_ns;
        let (pos, var, age_s) = in_view::forecast_at(self.forecast.as_deref()?, t_ns)?;
        let pose = self.pose_at(t_ns)?;
        let centre = pos + Vector3::new(0.0, 0.0, 0.5 * self.size.height_m);
        let mut v = in_view::view_of(
            &centre,
            self.size.height_m,
            &var,
            &pose,
            &self.k,
            self.size_px,
        )?;
        v.stamp.t_origin_ns = t_ns;
        v.frame_seq = t.frame_seq;
        v.forecast_age_s = age_s;
        v.validate().ok()?;
        self.counters.in_view += 1;
        Some(v)
    }

    /// The camera's pose at `t_ns`, interpolated (or extrapolated a little).
    pub fn pose_at(&self, t_ns: u64) -> Option<CameraPose> {
        let extra = (self.params.max_extrapolation_ms * 1e6) as u64;
        let ((_, p0), (_, p1), x) = self.positions.around(t_ns, extra)?;
        let ((_, q0), (_, q1), y) = self.attitudes.around(t_ns, extra)?;
        // slerp beyond 1 extrapolates along the same rotation.
        let q = q0.try_slerp(&q1, y, 1e-9).unwrap_or(q1);
        Some(CameraPose {
            pos_enu_m: p0 + (p1 - p0) * x,
            q_enu_cam: q,
            pos_std_m: self.params.position_std_m,
            att_std_rad: self.params.attitude_std_deg.to_radians(),
        })
    }

    /// The sighting of track `t`, if it is tracking and can be localised.
    pub fn on_track(&mut self, t: &Track) -> Option<ActorSighting> {
        let c = &mut self.counters;
        if t.status != shared_types::track_status::TRACKING {
            c.not_tracking += 1;
            return None;
        }
        let b = t.bbox;
        if (b.h as f64) < self.params.min_box_height_px {
            self.counters.box_too_small += 1;
            return None;
        }
        let t_ns = t.stamp.t_origin_ns;
        let Some(pose) = self.pose_at(t_ns) else {
            self.counters.no_pose += 1;
            return None;
        };
        let s = Sighting {
            x_px: b.x as f64,
            y_px: b.y as f64,
            w_px: b.w as f64,
            h_px: b.h as f64,
            edge_std_px: self.params.edge_std_px,
        };
        let Ok(l) = localise(&s, &self.k, &pose, &self.size, self.terrain.ground()) else {
            self.counters.not_localised += 1;
            return None;
        };
        let mut m = ActorSighting::zeroed();
        m.stamp.t_origin_ns = t_ns;
        m.frame_seq = t.frame_seq;
        m.pos_enu_m = l.pos_enu_m.into();
        for i in 0..3 {
            for j in 0..3 {
                m.cov_m2[i][j] = 0.5 * (l.cov_m2[(i, j)] + l.cov_m2[(j, i)]);
            }
        }
        m.range_m = l.range_m;
        m.method = match l.method {
            Method::FootAndSize => SightingMethod::FootAndSize,
            Method::SizeOnly => {
                self.counters.size_only += 1;
                SightingMethod::SizeOnly
            }
        } as u8;
        if m.validate().is_err() {
            self.counters.not_localised += 1;
            return None;
        }
        self.counters.sightings += 1;
        Some(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Rotation3};
    use shared_types::BoxPx;

    const W: f64 = 640.0;
    const H: f64 = 480.0;

    fn looking_at(eye: Vector3<f64>, target: Vector3<f64>) -> UnitQuaternion<f64> {
        let fwd = (target - eye).normalize();
        let left = Vector3::z().cross(&fwd).normalize();
        let up = fwd.cross(&left);
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[fwd, left, up]),
        ))
    }

    fn state(t_ns: u64, pos: Vector3<f64>) -> VehicleState {
        let mut s = VehicleState::zeroed();
        s.stamp.t_origin_ns = t_ns;
        s.pos_enu_m = pos.into();
        s.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
        s
    }

    fn gimbal(t_ns: u64, q: UnitQuaternion<f64>) -> GimbalState {
        let mut g = GimbalState::zeroed();
        g.stamp.t_origin_ns = t_ns;
        g.q_enu_flu = [q.w, q.i, q.j, q.k];
        g
    }

    /// The tracker's box of a person standing at `feet` seen with pose (`eye`, `q`).
    fn track(t_ns: u64, eye: Vector3<f64>, q: UnitQuaternion<f64>, feet: Vector3<f64>) -> Track {
        let k = Intrinsics::from_vertical_fov(W, H, 60f64.to_radians());
        let px = |p: Vector3<f64>| {
            let c = q.inverse() * (p - eye);
            (k.cx_px - k.fx_px * c.y / c.x, k.cy_px - k.fy_px * c.z / c.x)
        };
        let (u, v_bot) = px(feet);
        let (_, v_top) = px(feet + Vector3::new(0.0, 0.0, 1.75));
        let mut t = Track::zeroed();
        t.stamp.t_origin_ns = t_ns;
        t.status = shared_types::track_status::TRACKING;
        t.bbox = BoxPx {
            x: (u - 10.0) as f32,
            y: v_top as f32,
            w: 20.0,
            h: (v_bot - v_top) as f32,
        };
        t
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn a_tracked_box_becomes_a_sighting_at_the_frame_s_time_with_the_pose_then() {
        let mut l = Localiser::new(LocaliserParams::default(), W, H, Terrain::flat());
        let feet = Vector3::new(15.0, 4.0, 0.0);
        // The drone flies east and the gimbal pans while the frame is taken between samples.
        let eye = |t_ms: u64| Vector3::new(t_ms as f64 * 0.002, 0.0, 6.0);
        let pan = |t_ms: u64| {
            looking_at(eye(t_ms), feet + Vector3::new(0.0, 0.0, 0.9))
                * UnitQuaternion::from_euler_angles(0.0, 0.0, (t_ms as f64 - 150.0) * 1e-3)
        };
        for t_ms in [0, 100, 200, 300] {
            l.on_vehicle_state(&state(t_ms * MS, eye(t_ms)));
            l.on_gimbal_state(&gimbal(t_ms * MS, pan(t_ms)));
        }
        let s = l
            .on_track(&track(150 * MS, eye(150), pan(150), feet))
            .unwrap();
        assert_eq!(s.stamp.t_origin_ns, 150 * MS);
        let err = (Vector3::from(s.pos_enu_m) - feet).norm();
        assert!(err < 0.1, "{:?}: {err:.3} m", s.pos_enu_m);
        assert_eq!(s.method, SightingMethod::FootAndSize as u8);
        assert!(s.cov_m2[0][0] > 0.0 && s.cov_m2[0][1] == s.cov_m2[1][0]);
    }

    #[test]
    fn frames_outside_the_pose_history_or_not_tracked_are_counted_not_localised() {
        let mut l = Localiser::new(LocaliserParams::default(), W, H, Terrain::flat());
        let eye = Vector3::new(0.0, 0.0, 6.0);
        let feet = Vector3::new(15.0, 0.0, 0.0);
        let q = looking_at(eye, feet);
        assert!(
            l.on_track(&track(10 * MS, eye, q, feet)).is_none(),
            "no pose yet"
        );
        for t_ms in [100, 200] {
            l.on_vehicle_state(&state(t_ms * MS, eye));
            l.on_gimbal_state(&gimbal(t_ms * MS, q));
        }
        assert!(
            l.on_track(&track(50 * MS, eye, q, feet)).is_none(),
            "before the history"
        );
        assert!(
            l.on_track(&track(400 * MS, eye, q, feet)).is_none(),
            "too far ahead"
        );
        assert!(
            l.on_track(&track(240 * MS, eye, q, feet)).is_some(),
            "a little ahead"
        );
        let mut coasting = track(150 * MS, eye, q, feet);
        coasting.status = shared_types::track_status::COASTING;
        assert!(l.on_track(&coasting).is_none());
        let mut tiny = track(150 * MS, eye, q, feet);
        tiny.bbox.h = 5.0;
        assert!(l.on_track(&tiny).is_none());
        assert_eq!(
            l.counters,
            Counters {
                sightings: 1,
                not_tracking: 1,
                box_too_small: 1,
                no_pose: 3,
                not_localised: 0,
                size_only: 0,
                in_view: 0,
            }
        );
    }

    #[test]
    fn a_bad_parameter_is_refused_naming_its_key() {
        use rt_config::Params;
        let p: LocaliserParams = toml::from_str("vertical_fov_deg = 0.0").unwrap();
        assert_eq!(p.validate().unwrap_err().key, "vertical_fov_deg");
        assert!(toml::from_str::<LocaliserParams>("fov = 60").is_err());
        let p: LocaliserParams = toml::from_str("actor = \"car\"").unwrap();
        assert_eq!(p.size().height_m, 1.5);
    }
}

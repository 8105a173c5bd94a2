//! Search on loss: when the track is lost, the gimbal looks where the forecast says the actor
//! is (the localiser's `actor_in_view`, the forecast placed in each frame) and scans a circle
//! around it that starts at the forecast's own uncertainty and widens with time, until a
//! detection re-acquires the actor.
//!
//! The scan point moves along the circle at `sweep_deg_s` (slow enough for the detector, which
//! sees a frame in ten, to catch the actor as it passes), and the gimbal PD chases the point
//! as it chases a box: the point's angle from the optical axis is the error, against the shot's
//! screen position. Without a recent cue (no forecast, no pose) the gimbal holds, as before.

use serde::Deserialize;
use shared_types::ActorInView;

use crate::pd::{GimbalPd, PdParams};
use crate::track::Target;

/// `[tracker.params.search]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchParams {
    /// Search around the forecast when the track is lost (else hold).
    pub enabled: bool,
    /// [s] a cue from a frame older than this (against the current frame) is not searched around.
    pub max_cue_age_s: f64,
    /// [deg] radius of the scan when it starts, added to twice the forecast's uncertainty.
    pub start_radius_deg: f64,
    /// [deg/s] how fast the scan widens.
    pub widen_deg_s: f64,
    /// [deg] the widest scan.
    pub max_radius_deg: f64,
    /// [deg/s] speed of the scan point along its circle.
    pub sweep_deg_s: f64,
}

impl Default for SearchParams {
    fn default() -> Self {
        Self {
            enabled: true,
            max_cue_age_s: 0.5,
            start_radius_deg: 1.0,
            widen_deg_s: 3.0,
            max_radius_deg: 30.0,
            sweep_deg_s: 25.0,
        }
    }
}

impl SearchParams {
    /// Checks ranges; the error is (key, why).
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.max_cue_age_s, 0.01, 10.0) {
            return Err(("max_cue_age_s", "must be within 0.01..10 s"));
        }
        if !ok(self.start_radius_deg, 0.0, 90.0) {
            return Err(("start_radius_deg", "must be within 0..90 deg"));
        }
        if !ok(self.widen_deg_s, 0.0, 90.0) {
            return Err(("widen_deg_s", "must be within 0..90 deg/s"));
        }
        if !ok(self.max_radius_deg, self.start_radius_deg, 90.0) {
            return Err(("max_radius_deg", "must be within start_radius_deg..90 deg"));
        }
        if !ok(self.sweep_deg_s, 0.0, 360.0) {
            return Err(("sweep_deg_s", "must be within 0..360 deg/s"));
        }
        Ok(())
    }
}

/// What the search did, for the logs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SearchCounters {
    /// Losses the search started on.
    pub searches: u64,
    /// Frames it steered the gimbal.
    pub frames: u64,
    /// Lost frames without a recent cue (the gimbal held).
    pub no_cue: u64,
}

/// The search's state between frames.
#[derive(Debug, Clone)]
pub struct Search {
    params: SearchParams,
    /// The latest cue.
    cue: Option<ActorInView>,
    /// Frame time the current search started, and the scan point's angle on its circle.
    started_ns: Option<u64>,
    phase_rad: f64,
    last_ns: u64,
    pub counters: SearchCounters,
}

impl Search {
    pub fn new(params: SearchParams) -> Self {
        Self {
            params,
            cue: None,
            started_ns: None,
            phase_rad: 0.0,
            last_ns: 0,
            counters: SearchCounters::default(),
        }
    }

    /// A new cue (newer frames replace older ones).
    pub fn on_cue(&mut self, cue: &ActorInView) {
        if self
            .cue
            .is_none_or(|c| cue.stamp.t_origin_ns >= c.stamp.t_origin_ns)
        {
            self.cue = Some(*cue);
        }
    }

    /// The latest cue if it is recent against the frame at `t_ns`.
    pub fn fresh_cue(&self, t_ns: u64) -> Option<&ActorInView> {
        let max_ns = (self.params.max_cue_age_s * 1e9) as u64;
        self.cue
            .as_ref()
            .filter(|c| t_ns.abs_diff(c.stamp.t_origin_ns) <= max_ns)
    }

    /// The track is back (or there is one): the next loss starts a new search.
    pub fn end(&mut self) {
        self.started_ns = None;
    }

    /// Whether a search is under way.
    pub fn active(&self) -> bool {
        self.started_ns.is_some()
    }

    /// The scan point at frame time `t_ns`, as (yaw right, pitch up) from the optical axis
    /// in rad, or `None` (hold) when searching is off or there is no recent cue.
    pub fn aim(&mut self, t_ns: u64) -> Option<(f64, f64)> {
        if !self.params.enabled {
            return None;
        }
        let Some(cue) = self.fresh_cue(t_ns).copied() else {
            self.counters.no_cue += 1;
            return None;
        };
        let p = &self.params;
        let started = *self.started_ns.get_or_insert_with(|| {
            self.counters.searches += 1;
            self.phase_rad = 0.0;
            self.last_ns = t_ns;
            t_ns
        });
        let t_s = t_ns.saturating_sub(started) as f64 * 1e-9;
        let dt_s = (t_ns.saturating_sub(self.last_ns) as f64 * 1e-9).min(0.25);
        self.last_ns = t_ns;
        let start = p.start_radius_deg.to_radians() + 2.0 * cue.sigma_rad;
        let radius = (start + p.widen_deg_s.to_radians() * t_s).min(p.max_radius_deg.to_radians());
        // Constant speed along the circle: the phase advances by arc length over radius.
        self.phase_rad += p.sweep_deg_s.to_radians() * dt_s / radius.max(1e-3);
        self.phase_rad %= std::f64::consts::TAU;
        self.counters.frames += 1;
        Some((
            cue.yaw_rad + radius * self.phase_rad.cos(),
            cue.pitch_rad + radius * self.phase_rad.sin(),
        ))
    }
}

/// The normalised screen error (as the PD takes it from a box) of a point at `aim` (yaw right,
/// pitch up from the optical axis, rad) against the target's screen position.
pub fn aim_error(aim: (f64, f64), target: &Target, pd: &PdParams) -> (f64, f64) {
    let (hfov, vfov) = (pd.hfov_deg.to_radians(), pd.vfov_deg.to_radians());
    // The desired screen point is (sp - 0.5) fields of view right of and below the axis.
    let err_x = aim.0 / hfov - (target.sp_x - 0.5);
    let err_y = -aim.1 / vfov - (target.sp_y - 0.5);
    (err_x, err_y)
}

/// The gimbal command while searching: PD rates toward the scan point, or hold without one.
pub fn search_command(
    pd: &mut GimbalPd,
    search: &mut Search,
    target: &Target,
    t_ns: u64,
) -> (f32, f32, bool) {
    let Some(aim) = search.aim(t_ns) else {
        return (0.0, 0.0, true);
    };
    let (ex, ey) = aim_error(aim, target, pd.params());
    pd.command(ex, ey, t_ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::{ActorKind, Message};

    const FRAME_NS: u64 = 33_333_333;

    fn cue(t_ns: u64, yaw_rad: f64, pitch_rad: f64) -> ActorInView {
        let mut c = ActorInView::zeroed();
        c.stamp.t_origin_ns = t_ns;
        c.yaw_rad = yaw_rad;
        c.pitch_rad = pitch_rad;
        c.sigma_rad = 0.01;
        c.range_m = 20.0;
        c
    }

    const CENTRE: Target = Target {
        kind: ActorKind::Person,
        sp_x: 0.5,
        sp_y: 0.5,
    };

    #[test]
    fn a_lost_actor_forecast_off_to_the_right_turns_the_gimbal_right_and_down() {
        let mut pd = GimbalPd::new(PdParams::default());
        let mut s = Search::new(SearchParams::default());
        // Forecast 40 degrees right and 10 below, far outside the image.
        s.on_cue(&cue(0, 40f64.to_radians(), -10f64.to_radians()));
        let (yaw, pitch, hold) = search_command(&mut pd, &mut s, &CENTRE, FRAME_NS);
        assert!(!hold && yaw > 0.5 && pitch < 0.0, "{yaw} {pitch}");
        assert_eq!(s.counters.searches, 1);
    }

    #[test]
    fn the_scan_circles_the_forecast_and_widens_with_time_up_to_its_limit() {
        let p = SearchParams::default();
        let mut s = Search::new(p.clone());
        let (mut near, mut late) = (0.0f64, 0.0f64);
        for k in 0..(40 * 30) {
            let t = k as u64 * FRAME_NS;
            s.on_cue(&cue(t, 0.2, 0.05));
            let (y, pi) = s.aim(t).unwrap();
            let r = (y - 0.2).hypot(pi - 0.05);
            if k < 30 {
                near = near.max(r);
            }
            late = late.max(r);
        }
        // Within its first second: the start radius, twice the cue's sigma, one second's widening.
        let first_s = (p.start_radius_deg + p.widen_deg_s).to_radians() + 2.0 * 0.01;
        assert!(
            near > 0.5 * first_s && near <= first_s + 1e-9,
            "first second: {near}"
        );
        assert!(
            (late - p.max_radius_deg.to_radians()).abs() < 1e-6,
            "{late}"
        );
        assert_eq!(s.counters.searches, 1, "one loss, one search");
        s.end();
        s.on_cue(&cue(41 * 30 * FRAME_NS, 0.2, 0.05));
        s.aim(41 * 30 * FRAME_NS).unwrap();
        assert_eq!(s.counters.searches, 2);
    }

    #[test]
    fn without_a_recent_cue_the_gimbal_holds() {
        let mut pd = GimbalPd::new(PdParams::default());
        let mut s = Search::new(SearchParams::default());
        assert_eq!(
            search_command(&mut pd, &mut s, &CENTRE, 0),
            (0.0, 0.0, true)
        );
        s.on_cue(&cue(0, 0.3, 0.0));
        let late = 2_000_000_000;
        assert_eq!(
            search_command(&mut pd, &mut s, &CENTRE, late),
            (0.0, 0.0, true)
        );
        assert_eq!(s.counters.no_cue, 2);
        let mut off = Search::new(SearchParams {
            enabled: false,
            ..SearchParams::default()
        });
        off.on_cue(&cue(0, 0.3, 0.0));
        assert!(off.aim(0).is_none());
    }

    #[test]
    fn the_aim_error_is_zero_when_the_point_sits_on_the_shot_s_screen_position() {
        let pdp = PdParams::default();
        let t = Target {
            sp_x: 0.3,
            sp_y: 0.6,
            ..CENTRE
        };
        let aim = (
            (0.3 - 0.5) * pdp.hfov_deg.to_radians(),
            -(0.6 - 0.5) * pdp.vfov_deg.to_radians(),
        );
        let (ex, ey) = aim_error(aim, &t, &pdp);
        assert!(ex.abs() < 1e-12 && ey.abs() < 1e-12, "{ex} {ey}");
    }

    #[test]
    fn bad_search_settings_name_their_key() {
        let p = SearchParams {
            max_radius_deg: 0.5,
            ..SearchParams::default()
        };
        assert_eq!(p.validate().unwrap_err().0, "max_radius_deg");
    }
}

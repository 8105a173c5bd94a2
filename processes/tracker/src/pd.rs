//! The gimbal's PD loop on the screen error.
//!
//! The error is normalised (box centre - desired position, in fractions of the image); times
//! the field of view it is an angle, so the gains are in 1/s (kp) and 1 (kd). Signs: the
//! command's yaw is positive to the right and pitch positive up, image y grows downwards, so a
//! target right of the desired point yaws right and a target below it pitches down.

use serde::Deserialize;

/// `[tracker.params.pd]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PdParams {
    /// [1/s] rate per radian of error.
    pub kp: f64,
    /// [1] rate per radian/second of error rate.
    pub kd: f64,
    /// [s] time constant of the first-order low pass on the derivative.
    pub derivative_tau_s: f64,
    /// [rad/s] output limit, each axis.
    pub max_rate_rad_s: f64,
    /// [0..1 of the image] errors smaller than this command nothing (noise of the box).
    pub dead_band: f64,
    /// [deg] the camera's horizontal and vertical fields of view.
    pub hfov_deg: f64,
    pub vfov_deg: f64,
}

impl Default for PdParams {
    fn default() -> Self {
        Self {
            kp: 2.0,
            kd: 0.15,
            derivative_tau_s: 0.1,
            max_rate_rad_s: 1.0,
            dead_band: 0.02,
            hfov_deg: 70.0,
            vfov_deg: 55.0,
        }
    }
}

impl PdParams {
    /// Checks ranges; the error is (key, why).
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let ok = |v: f64, lo: f64, hi: f64| v.is_finite() && v >= lo && v <= hi;
        if !ok(self.kp, 0.0, 100.0) {
            return Err(("kp", "must be within 0..100 1/s"));
        }
        if !ok(self.kd, 0.0, 10.0) {
            return Err(("kd", "must be within 0..10"));
        }
        if !ok(self.derivative_tau_s, 0.0, 10.0) {
            return Err(("derivative_tau_s", "must be within 0..10 s"));
        }
        if !ok(self.max_rate_rad_s, 0.01, 10.0) {
            return Err(("max_rate_rad_s", "must be within 0.01..10 rad/s"));
        }
        if !ok(self.dead_band, 0.0, 0.5) {
            return Err(("dead_band", "must be within 0..0.5"));
        }
        if !ok(self.hfov_deg, 1.0, 179.0) {
            return Err(("hfov_deg", "must be within 1..179 deg"));
        }
        if !ok(self.vfov_deg, 1.0, 179.0) {
            return Err(("vfov_deg", "must be within 1..179 deg"));
        }
        Ok(())
    }
}

/// Rates for the gimbal, [rad/s].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Rates {
    /// Positive to the right.
    pub yaw: f64,
    /// Positive up.
    pub pitch: f64,
}

/// Samples further apart than this restart the derivative (a gap in frames).
const MAX_DT_S: f64 = 0.25;

/// One axis: angle error in, rate out.
#[derive(Debug, Clone, Default)]
struct Axis {
    prev: Option<f64>,
    d_filtered: f64,
}

impl Axis {
    fn step(&mut self, p: &PdParams, err_rad: f64, dt: Option<f64>) -> f64 {
        let d = match (self.prev, dt) {
            (Some(prev), Some(dt)) => {
                let raw = (err_rad - prev) / dt;
                let alpha = dt / (p.derivative_tau_s + dt);
                self.d_filtered += alpha * (raw - self.d_filtered);
                self.d_filtered
            }
            _ => {
                self.d_filtered = 0.0;
                0.0
            }
        };
        self.prev = Some(err_rad);
        (p.kp * err_rad + p.kd * d).clamp(-p.max_rate_rad_s, p.max_rate_rad_s)
    }
}

/// The PD controller of both axes.
#[derive(Debug, Clone)]
pub struct GimbalPd {
    params: PdParams,
    yaw: Axis,
    pitch: Axis,
    last_t_ns: Option<u64>,
    ignored: u64,
}

impl GimbalPd {
    pub fn new(params: PdParams) -> Self {
        Self {
            params,
            yaw: Axis::default(),
            pitch: Axis::default(),
            last_t_ns: None,
            ignored: 0,
        }
    }

    /// Forgets the error history (after the target was lost or changed).
    pub fn reset(&mut self) {
        self.yaw = Axis::default();
        self.pitch = Axis::default();
        self.last_t_ns = None;
    }

    /// The settings it runs with (the fields of view turn angles into screen errors).
    pub fn params(&self) -> &PdParams {
        &self.params
    }

    /// The gimbal command for the screen error (`err_x`, `err_y`) at `t_ns`: the PD's rates,
    /// or hold (yaw, pitch, hold) when the error is not finite.
    pub fn command(&mut self, err_x: f64, err_y: f64, t_ns: u64) -> (f32, f32, bool) {
        match self.update(err_x, err_y, t_ns) {
            Some(r) => (r.yaw as f32, r.pitch as f32, false),
            None => (0.0, 0.0, true),
        }
    }

    /// Errors ignored so far because they were not finite.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }

    /// The rates for the normalised screen error (`err_x`, `err_y`) measured at `t_ns`. A
    /// non-finite error is ignored (counted, state kept) and `None` returned: the caller holds.
    pub fn update(&mut self, err_x: f64, err_y: f64, t_ns: u64) -> Option<Rates> {
        if !(err_x.is_finite() && err_y.is_finite()) {
            self.ignored += 1;
            return None;
        }
        let dt = self
            .last_t_ns
            .filter(|&t| t_ns > t)
            .map(|t| (t_ns - t) as f64 * 1e-9)
            .filter(|&dt| dt <= MAX_DT_S);
        if self.last_t_ns.is_some_and(|t| t_ns <= t) {
            // Not newer than the last sample: keep the state, command the same as before.
            return Some(self.output_without_update());
        }
        self.last_t_ns = Some(t_ns);
        let p = &self.params;
        let band = |e: f64| {
            if e.abs() <= p.dead_band {
                0.0
            } else {
                e - p.dead_band * e.signum()
            }
        };
        let ex = band(err_x) * p.hfov_deg.to_radians();
        // Image y is down: a target below the desired point (err_y > 0) needs pitch down.
        let ey = -band(err_y) * p.vfov_deg.to_radians();
        Some(Rates {
            yaw: self.yaw.step(p, ex, dt),
            pitch: self.pitch.step(p, ey, dt),
        })
    }

    fn output_without_update(&self) -> Rates {
        let p = &self.params;
        let out = |a: &Axis| {
            a.prev.map_or(0.0, |e| {
                (p.kp * e + p.kd * a.d_filtered).clamp(-p.max_rate_rad_s, p.max_rate_rad_s)
            })
        };
        Rates {
            yaw: out(&self.yaw),
            pitch: out(&self.pitch),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FRAME_NS: u64 = 33_333_333;

    /// A gimbal that integrates the commanded rates one frame late (the command of frame k acts
    /// during frame k+1), looking at a fixed target: the target's screen position moves by the
    /// gimbal's angle over the field of view.
    struct Plant {
        yaw_rad: f64,
        pitch_rad: f64,
        target_yaw_rad: f64,
        target_pitch_rad: f64,
        pending: Rates,
    }

    impl Plant {
        /// Normalised error of the target with the desired point at the centre.
        fn error(&self, p: &PdParams) -> (f64, f64) {
            (
                (self.target_yaw_rad - self.yaw_rad) / p.hfov_deg.to_radians(),
                // Target above the camera axis (pitch) appears higher: smaller y.
                -(self.target_pitch_rad - self.pitch_rad) / p.vfov_deg.to_radians(),
            )
        }
        fn advance(&mut self, cmd: Rates) {
            let dt = FRAME_NS as f64 * 1e-9;
            self.yaw_rad += self.pending.yaw * dt;
            self.pitch_rad += self.pending.pitch * dt;
            self.pending = cmd;
        }
    }

    #[test]
    fn step_in_screen_error_settles_within_2_5_s_without_exceeding_the_rate_limit() {
        let p = PdParams::default();
        let mut pd = GimbalPd::new(p.clone());
        // 0.45 of the image to the right and 0.3 below: both axes start saturated.
        let mut plant = Plant {
            yaw_rad: 0.0,
            pitch_rad: 0.0,
            target_yaw_rad: 0.45 * p.hfov_deg.to_radians(),
            target_pitch_rad: -0.3 * p.vfov_deg.to_radians(),
            pending: Rates::default(),
        };
        let (ex0, ey0) = plant.error(&p);
        assert!(
            ex0 > 0.4 && ey0 > 0.25,
            "target right of and below the centre"
        );
        let mut settled_at = None;
        let mut saturated = false;
        for k in 0..300u64 {
            let (ex, ey) = plant.error(&p);
            let cmd = pd.update(ex, ey, k * FRAME_NS).unwrap();
            assert!(cmd.yaw.abs() <= p.max_rate_rad_s + 1e-12, "yaw {}", cmd.yaw);
            assert!(cmd.pitch.abs() <= p.max_rate_rad_s + 1e-12);
            if k == 0 {
                assert!(cmd.yaw > 0.0, "target on the right: yaw right");
                assert!(cmd.pitch < 0.0, "target below: pitch down");
            }
            saturated |= cmd.yaw.abs() >= p.max_rate_rad_s - 1e-9;
            let within = ex.abs() <= p.dead_band + 0.01 && ey.abs() <= p.dead_band + 0.01;
            match (within, settled_at) {
                (true, None) => settled_at = Some(k),
                (false, Some(_)) => settled_at = None,
                _ => {}
            }
            plant.advance(cmd);
        }
        assert!(saturated, "the step should hit the rate limit");
        let t = settled_at.expect("never settled") as f64 * FRAME_NS as f64 * 1e-9;
        assert!(t <= 2.5, "settled after {t} s");
    }

    #[test]
    fn dead_band_holds_still_on_noise_smaller_than_it() {
        let p = PdParams::default();
        let mut pd = GimbalPd::new(p.clone());
        let mut seed = 12345u64;
        for k in 0..200u64 {
            // Deterministic noise within +-0.9 dead band.
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = ((seed >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0;
            let v = ((seed >> 11 & 0xfffff) as f64 / 0xfffff as f64) * 2.0 - 1.0;
            let cmd = pd
                .update(0.9 * p.dead_band * u, 0.9 * p.dead_band * v, k * FRAME_NS)
                .unwrap();
            assert_eq!((cmd.yaw, cmd.pitch), (0.0, 0.0), "frame {k}");
        }
        let cmd = pd.update(0.1, 0.0, 200 * FRAME_NS).unwrap();
        assert!(cmd.yaw > 0.0, "an error beyond the band moves the gimbal");
    }

    #[test]
    fn nan_errors_are_ignored_and_counted() {
        let mut pd = GimbalPd::new(PdParams::default());
        let before = pd.update(0.2, 0.0, 0).unwrap();
        assert!(pd.update(f64::NAN, 0.0, FRAME_NS).is_none());
        assert!(pd.update(0.0, f64::INFINITY, 2 * FRAME_NS).is_none());
        assert_eq!(pd.ignored(), 2);
        // The derivative did not see the NaN: the next sample continues from 0.2.
        let after = pd.update(0.2, 0.0, 3 * FRAME_NS).unwrap();
        assert!(
            (after.yaw - before.yaw).abs() < 1e-9,
            "{after:?} vs {before:?}"
        );
        assert!(after.yaw.is_finite() && after.pitch.is_finite());
    }
}

//! A two-axis (pitch, yaw) gimbal with rate and angle limits, driven as by
//! GIMBAL_MANAGER_SET_PITCHYAW.
//!
//! The gimbal keeps a target per axis: an angle setpoint moves the target there, a rate
//! setpoint moves the target at that rate (both: the angle, then the rate as feed-forward),
//! NaN leaves the axis alone. The motors chase the targets no faster than the rate limits.
//! Pitch is horizon-stabilised (roll is held level); yaw is either relative to the vehicle
//! ("follow") or locked in the earth frame, where the gimbal turns against the vehicle's yaw.
//! Angles are ENU-style: pitch positive up, yaw counter-clockwise positive (MAVLink's gimbal
//! yaw is clockwise positive; the link converts).

use nalgebra::UnitQuaternion;
use serde::Deserialize;

use world::angle::wrap_pi;

/// Gimbal limits (`[sim.gimbal]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GimbalConfig {
    pub max_pitch_rate_deg_s: f64,
    pub max_yaw_rate_deg_s: f64,
    pub pitch_min_deg: f64,
    pub pitch_max_deg: f64,
    /// Yaw limits relative to the vehicle; a span of 360° or more means continuous yaw.
    pub yaw_min_deg: f64,
    pub yaw_max_deg: f64,
    /// Gain of the motors toward their targets [1/s], below the rate limit.
    pub tracking_gain: f64,
}

impl Default for GimbalConfig {
    fn default() -> Self {
        Self {
            max_pitch_rate_deg_s: 90.0,
            max_yaw_rate_deg_s: 90.0,
            pitch_min_deg: -90.0,
            pitch_max_deg: 30.0,
            yaw_min_deg: -180.0,
            yaw_max_deg: 180.0,
            tracking_gain: 8.0,
        }
    }
}

/// Frame of the yaw setpoint (GIMBAL_MANAGER_FLAGS_YAW_LOCK).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YawFrame {
    /// Yaw relative to the vehicle's heading; the camera turns with the vehicle.
    Vehicle,
    /// Yaw in the earth frame (0 = east); the camera keeps its heading as the vehicle turns.
    Earth,
}

/// One gimbal command; NaN fields are unused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GimbalSetpoint {
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    pub pitch_rate_rad_s: f64,
    pub yaw_rate_rad_s: f64,
    pub yaw_frame: YawFrame,
}

impl GimbalSetpoint {
    /// Point at these angles.
    pub fn angles(pitch_rad: f64, yaw_rad: f64, yaw_frame: YawFrame) -> Self {
        Self {
            pitch_rad,
            yaw_rad,
            pitch_rate_rad_s: f64::NAN,
            yaw_rate_rad_s: f64::NAN,
            yaw_frame,
        }
    }

    /// Turn at these rates (what the tracker's PD loop sends).
    pub fn rates(pitch_rate_rad_s: f64, yaw_rate_rad_s: f64, yaw_frame: YawFrame) -> Self {
        Self {
            pitch_rad: f64::NAN,
            yaw_rad: f64::NAN,
            pitch_rate_rad_s,
            yaw_rate_rad_s,
            yaw_frame,
        }
    }
}

/// The simulated gimbal.
#[derive(Debug, Clone)]
pub struct Gimbal {
    config: GimbalConfig,
    pitch: f64,
    /// Motor angle: yaw relative to the vehicle.
    yaw_rel: f64,
    target_pitch: f64,
    /// In `frame`: relative to the vehicle, or earth yaw.
    target_yaw: f64,
    frame: YawFrame,
    pitch_rate: f64,
    yaw_rate: f64,
    /// Pitch target and relative-yaw aim of the previous step, to feed their motion forward.
    last_target_pitch: f64,
    last_aim_yaw: f64,
}

impl Gimbal {
    /// Level and facing forward, in follow mode.
    pub fn new(config: GimbalConfig) -> Self {
        Self {
            config,
            pitch: 0.0,
            yaw_rel: 0.0,
            target_pitch: 0.0,
            target_yaw: 0.0,
            frame: YawFrame::Vehicle,
            pitch_rate: 0.0,
            yaw_rate: 0.0,
            last_target_pitch: 0.0,
            last_aim_yaw: 0.0,
        }
    }

    /// Takes a command. Infinite values are ignored like NaN. A rate stays in force until the
    /// next command (the link times stale commands out).
    pub fn command(&mut self, sp: &GimbalSetpoint, vehicle_yaw: f64) {
        if sp.yaw_frame != self.frame {
            self.target_yaw = match sp.yaw_frame {
                YawFrame::Earth => wrap_pi(self.target_yaw + vehicle_yaw),
                YawFrame::Vehicle => wrap_pi(self.target_yaw - vehicle_yaw),
            };
            self.frame = sp.yaw_frame;
        }
        if sp.pitch_rad.is_finite() {
            self.target_pitch = sp.pitch_rad;
        }
        if sp.yaw_rad.is_finite() {
            self.target_yaw = wrap_pi(sp.yaw_rad);
        }
        self.pitch_rate = if sp.pitch_rate_rad_s.is_finite() {
            sp.pitch_rate_rad_s
        } else {
            0.0
        };
        self.yaw_rate = if sp.yaw_rate_rad_s.is_finite() {
            sp.yaw_rate_rad_s
        } else {
            0.0
        };
        self.clamp_targets();
        // A jump of the target is chased at the rate limit, not fed forward.
        self.last_target_pitch = self.target_pitch;
        self.last_aim_yaw = self.aim_yaw(vehicle_yaw);
    }

    /// Advances `dt` seconds with the vehicle at heading `vehicle_yaw`.
    pub fn step(&mut self, dt: f64, vehicle_yaw: f64) {
        self.target_pitch += self.pitch_rate * dt;
        self.target_yaw = wrap_pi(self.target_yaw + self.yaw_rate * dt);
        self.clamp_targets();

        // Each motor moves by the target's own motion (feed-forward: rate commands and the
        // earth lock's counter-rotation) plus a proportional share of the remaining error.
        let gain = (self.config.tracking_gain * dt).min(1.0);
        let max_pitch_step = self.config.max_pitch_rate_deg_s.to_radians() * dt;
        let pitch_err = self.target_pitch - self.pitch;
        let pitch_ff = self.target_pitch - self.last_target_pitch;
        let pitch_step = gain * pitch_err + (1.0 - gain) * pitch_ff;
        let (lo, hi) = (
            self.config.pitch_min_deg.to_radians(),
            self.config.pitch_max_deg.to_radians(),
        );
        self.pitch = (self.pitch + pitch_step.clamp(-max_pitch_step, max_pitch_step)).clamp(lo, hi);
        self.last_target_pitch = self.target_pitch;

        let aim = self.aim_yaw(vehicle_yaw);
        // A limited gimbal must not take the short way through its end stops.
        let (yaw_err, yaw_ff) = if self.yaw_continuous() {
            (
                wrap_pi(aim - self.yaw_rel),
                wrap_pi(aim - self.last_aim_yaw),
            )
        } else {
            (aim - self.yaw_rel, aim - self.last_aim_yaw)
        };
        let max_yaw_step = self.config.max_yaw_rate_deg_s.to_radians() * dt;
        let yaw_step = (gain * yaw_err + (1.0 - gain) * yaw_ff).clamp(-max_yaw_step, max_yaw_step);
        self.yaw_rel = self.clamp_yaw(wrap_pi(self.yaw_rel + yaw_step));
        self.last_aim_yaw = aim;
    }

    /// The relative yaw the motor should be at for the current target.
    fn aim_yaw(&self, vehicle_yaw: f64) -> f64 {
        match self.frame {
            YawFrame::Vehicle => self.target_yaw,
            YawFrame::Earth => self.clamp_yaw(wrap_pi(self.target_yaw - vehicle_yaw)),
        }
    }

    /// Pitch above the horizon [rad].
    pub fn pitch_rad(&self) -> f64 {
        self.pitch
    }

    /// Yaw relative to the vehicle [rad].
    pub fn yaw_relative_rad(&self) -> f64 {
        self.yaw_rel
    }

    /// Camera heading in the earth frame [rad].
    pub fn yaw_earth_rad(&self, vehicle_yaw: f64) -> f64 {
        wrap_pi(vehicle_yaw + self.yaw_rel)
    }

    /// Camera orientation (x along the optical axis, z up when level) in ENU.
    pub fn camera_attitude(&self, vehicle_yaw: f64) -> UnitQuaternion<f64> {
        // Positive pitch about the left (y) axis points the nose down, hence the sign.
        UnitQuaternion::from_euler_angles(0.0, -self.pitch, self.yaw_earth_rad(vehicle_yaw))
    }

    fn yaw_continuous(&self) -> bool {
        self.config.yaw_max_deg - self.config.yaw_min_deg >= 360.0
    }

    fn clamp_yaw(&self, yaw_rel: f64) -> f64 {
        if self.yaw_continuous() {
            yaw_rel
        } else {
            yaw_rel.clamp(
                self.config.yaw_min_deg.to_radians(),
                self.config.yaw_max_deg.to_radians(),
            )
        }
    }

    fn clamp_targets(&mut self) {
        let c = &self.config;
        self.target_pitch = self
            .target_pitch
            .clamp(c.pitch_min_deg.to_radians(), c.pitch_max_deg.to_radians());
        if self.frame == YawFrame::Vehicle {
            self.target_yaw = self.clamp_yaw(self.target_yaw);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    const DT: f64 = 0.01;

    fn run(g: &mut Gimbal, seconds: f64, vehicle_yaw: impl Fn(f64) -> f64) -> (f64, f64) {
        let (mut max_pitch_rate, mut max_yaw_rate) = (0.0f64, 0.0f64);
        for k in 0..(seconds / DT).round() as usize {
            let (p, y) = (g.pitch_rad(), g.yaw_relative_rad());
            g.step(DT, vehicle_yaw(k as f64 * DT));
            max_pitch_rate = max_pitch_rate.max((g.pitch_rad() - p).abs() / DT);
            max_yaw_rate = max_yaw_rate.max(wrap_pi(g.yaw_relative_rad() - y).abs() / DT);
        }
        (max_pitch_rate, max_yaw_rate)
    }

    #[test]
    fn angle_steps_are_rate_limited_and_reached() {
        let mut g = Gimbal::new(GimbalConfig::default());
        g.command(&GimbalSetpoint::angles(-1.2, 2.5, YawFrame::Vehicle), 0.0);
        let (pr, yr) = run(&mut g, 0.5, |_| 0.0);
        assert!(pr <= 90f64.to_radians() + 1e-9 && yr <= 90f64.to_radians() + 1e-9);
        assert!(
            pr > 89f64.to_radians(),
            "a large step runs at the rate limit"
        );
        run(&mut g, 3.0, |_| 0.0);
        assert!((g.pitch_rad() + 1.2).abs() < 1e-3 && (g.yaw_relative_rad() - 2.5).abs() < 1e-3);
    }

    #[test]
    fn pitch_is_held_within_its_limits() {
        let mut g = Gimbal::new(GimbalConfig::default());
        g.command(
            &GimbalSetpoint::angles(-2.5, f64::NAN, YawFrame::Vehicle),
            0.0,
        );
        run(&mut g, 3.0, |_| 0.0);
        assert!((g.pitch_rad() - (-90f64).to_radians()).abs() < 1e-6);
        assert!(g.pitch_rad() >= (-90f64).to_radians());
        g.command(
            &GimbalSetpoint::rates(1.0, f64::NAN, YawFrame::Vehicle),
            0.0,
        );
        run(&mut g, 5.0, |_| 0.0);
        assert!((g.pitch_rad() - 30f64.to_radians()).abs() < 1e-6);
        assert!(g.pitch_rad() <= 30f64.to_radians());
    }

    #[test]
    fn rate_setpoints_turn_at_the_commanded_rate_up_to_the_limit() {
        let mut g = Gimbal::new(GimbalConfig::default());
        g.command(
            &GimbalSetpoint::rates(f64::NAN, 0.5, YawFrame::Vehicle),
            0.0,
        );
        run(&mut g, 2.0, |_| 0.0);
        // 1 rad of target motion, followed without lag thanks to the feed-forward.
        assert!(
            (g.yaw_relative_rad() - 1.0).abs() < 1e-3,
            "{}",
            g.yaw_relative_rad()
        );
        g.command(
            &GimbalSetpoint::rates(f64::NAN, -10.0, YawFrame::Vehicle),
            0.0,
        );
        let (_, yr) = run(&mut g, 1.0, |_| 0.0);
        assert!(yr <= 90f64.to_radians() + 1e-9, "{yr}");
    }

    #[test]
    fn limited_yaw_stops_at_its_end_stops_and_never_wraps_through_them() {
        let config = GimbalConfig {
            yaw_min_deg: -120.0,
            yaw_max_deg: 120.0,
            ..GimbalConfig::default()
        };
        let mut g = Gimbal::new(config);
        g.command(
            &GimbalSetpoint::angles(f64::NAN, 2.0, YawFrame::Vehicle),
            0.0,
        );
        run(&mut g, 3.0, |_| 0.0);
        assert!((g.yaw_relative_rad() - 2.0).abs() < 1e-3);
        // -170° is nearer through 180°, but that is past the end stop: go the long way round,
        // never leaving ±120°.
        g.command(
            &GimbalSetpoint::angles(f64::NAN, (-170f64).to_radians(), YawFrame::Vehicle),
            0.0,
        );
        for _ in 0..500 {
            g.step(DT, 0.0);
            assert!(g.yaw_relative_rad().abs() <= 120f64.to_radians() + 1e-9);
        }
        assert!((g.yaw_relative_rad() - (-120f64).to_radians()).abs() < 1e-3);
    }

    #[test]
    fn earth_lock_holds_heading_while_the_vehicle_turns() {
        let mut g = Gimbal::new(GimbalConfig::default());
        g.command(&GimbalSetpoint::angles(-0.3, 1.0, YawFrame::Earth), 0.0);
        run(&mut g, 2.0, |_| 0.0);
        // The vehicle yaws at 30°/s for 2 s: the camera keeps pointing at earth yaw 1 rad.
        let rate = 30f64.to_radians();
        run(&mut g, 2.0, |t| rate * t);
        let vehicle_yaw = rate * 2.0;
        assert!(
            (g.yaw_earth_rad(vehicle_yaw) - 1.0).abs() < 0.01,
            "{}",
            g.yaw_earth_rad(vehicle_yaw)
        );
        let axis = g
            .camera_attitude(vehicle_yaw)
            .transform_vector(&Vector3::x());
        assert!(axis.z < 0.0, "pitched down: {axis:?}");
        assert!((axis.y.atan2(axis.x) - 1.0).abs() < 0.01);
    }

    #[test]
    fn follow_mode_turns_with_the_vehicle() {
        let mut g = Gimbal::new(GimbalConfig::default());
        g.command(&GimbalSetpoint::angles(0.0, 0.5, YawFrame::Vehicle), 0.0);
        run(&mut g, 2.0, |_| 0.0);
        assert!((g.yaw_earth_rad(1.0) - 1.5).abs() < 1e-3);
    }
}

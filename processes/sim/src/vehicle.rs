//! A multirotor as a point mass under a PX4-like cascaded position controller.
//!
//! Position error -> P (with a braking-distance limit) -> velocity setpoint, clamped to the
//! speed limits -> PID on velocity plus acceleration feed-forward -> acceleration setpoint,
//! clamped to the acceleration and tilt limits -> specific thrust. The achieved thrust follows
//! the commanded one through a first-order lag, which stands in for the attitude loop and the
//! motors; the attitude is the one that points the achieved thrust, with the yaw from the
//! setpoint (rate limited). Integration is semi-implicit Euler at the configured physics rate.
//!
//! Setpoint semantics follow SET_POSITION_TARGET_LOCAL_NED, in ENU: per axis, NaN means "not
//! commanded". A position with a velocity makes the velocity a feed-forward; a velocity alone
//! is tracked; an acceleration alone is applied open loop; an axis with nothing commanded
//! brakes to zero velocity.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};
use serde::Deserialize;

use world::angle::wrap_pi;

/// Standard gravity [m/s²].
pub const GRAVITY_M_S2: f64 = 9.806_65;

/// Vehicle limits and controller gains (`[sim.vehicle]`); defaults follow PX4's multicopter
/// position controller (MPC_*) where the brief does not say otherwise.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Horizontal speed limit [m/s] (MPC_XY_VEL_MAX).
    #[serde(alias = "max_speed_h_mps")]
    pub max_speed_h_m_s: f64,
    /// Climb rate limit [m/s] (MPC_Z_VEL_MAX_UP).
    #[serde(alias = "max_speed_up_mps")]
    pub max_speed_up_m_s: f64,
    /// Descent rate limit [m/s] (MPC_Z_VEL_MAX_DN).
    #[serde(alias = "max_speed_down_mps")]
    pub max_speed_down_m_s: f64,
    /// Horizontal acceleration limit [m/s²] (MPC_ACC_HOR_MAX).
    #[serde(alias = "max_accel_h_mps2")]
    pub max_accel_h_m_s2: f64,
    /// Upward acceleration limit [m/s²] (MPC_ACC_UP_MAX).
    #[serde(alias = "max_accel_up_mps2")]
    pub max_accel_up_m_s2: f64,
    /// Downward acceleration limit [m/s²] (MPC_ACC_DOWN_MAX).
    #[serde(alias = "max_accel_down_mps2")]
    pub max_accel_down_m_s2: f64,
    /// Tilt limit [deg] (MPC_TILTMAX_AIR).
    pub max_tilt_deg: f64,
    /// Position gain, horizontal [1/s] (MPC_XY_P).
    pub pos_gain_h: f64,
    /// Position gain, vertical [1/s] (MPC_Z_P).
    pub pos_gain_v: f64,
    /// Velocity P, I, D gains, horizontal (MPC_XY_VEL_{P,I,D}_ACC). The I gain defaults to 0:
    /// the point mass has no hover-thrust error or drag for an integrator to cancel, so PX4's
    /// 0.4 would only make the vehicle overshoot its speed limit. D acts on the achieved
    /// acceleration and offsets the thrust lag.
    pub vel_pid_h: [f64; 3],
    /// Velocity P, I, D gains, vertical (MPC_Z_VEL_{P,I,D}_ACC); I defaults to 0 as above.
    pub vel_pid_v: [f64; 3],
    /// Fraction of the acceleration limit the position loop plans to brake with, so a
    /// position step stops at the target instead of overshooting it.
    pub braking_fraction: f64,
    /// Time constant of the achieved acceleration [s].
    pub accel_time_constant_s: f64,
    /// Yaw gain [1/s] (MC_YAW_P).
    pub yaw_gain: f64,
    /// Yaw rate limit [deg/s] (MPC_YAWRAUTO_MAX).
    pub max_yaw_rate_deg_s: f64,
    /// Integration rate [Hz]; `step` subdivides longer steps.
    pub physics_rate_hz: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            max_speed_h_m_s: 8.0,
            max_speed_up_m_s: 3.0,
            max_speed_down_m_s: 1.5,
            max_accel_h_m_s2: 4.0,
            max_accel_up_m_s2: 4.0,
            max_accel_down_m_s2: 3.0,
            max_tilt_deg: 35.0,
            pos_gain_h: 0.95,
            pos_gain_v: 1.0,
            vel_pid_h: [1.8, 0.0, 0.3],
            vel_pid_v: [4.0, 0.0, 0.6],
            braking_fraction: 0.4,
            accel_time_constant_s: 0.15,
            yaw_gain: 2.8,
            max_yaw_rate_deg_s: 45.0,
            physics_rate_hz: 100.0,
        }
    }
}

/// What the vehicle is told to do, in local ENU; NaN components are "not commanded".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_m_s: Vector3<f64>,
    pub acc_enu_m_s2: Vector3<f64>,
    /// Heading [rad], ENU: 0 = east, counter-clockwise positive.
    pub yaw_rad: f64,
    /// Used only when `yaw_rad` is NaN [rad/s].
    pub yaw_rate_rad_s: f64,
}

impl Setpoint {
    /// Nothing commanded: the vehicle brakes to a stop and keeps its heading.
    pub fn none() -> Self {
        Self {
            pos_enu_m: Vector3::repeat(f64::NAN),
            vel_enu_m_s: Vector3::repeat(f64::NAN),
            acc_enu_m_s2: Vector3::repeat(f64::NAN),
            yaw_rad: f64::NAN,
            yaw_rate_rad_s: f64::NAN,
        }
    }

    /// Hold a position with a heading.
    pub fn position(pos_enu_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            pos_enu_m,
            yaw_rad,
            ..Self::none()
        }
    }

    /// Fly a velocity, keeping the heading.
    pub fn velocity(vel_enu_m_s: Vector3<f64>) -> Self {
        Self {
            vel_enu_m_s,
            ..Self::none()
        }
    }

    /// Usable: no infinities, and at least one position, velocity or acceleration component.
    pub fn is_valid(&self) -> bool {
        let fields = [&self.pos_enu_m, &self.vel_enu_m_s, &self.acc_enu_m_s2];
        let no_inf = fields.iter().all(|v| v.iter().all(|c| !c.is_infinite()))
            && !self.yaw_rad.is_infinite()
            && !self.yaw_rate_rad_s.is_infinite();
        no_inf && fields.iter().any(|v| v.iter().any(|c| c.is_finite()))
    }
}

/// The vehicle's true state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState {
    pub pos_enu_m: Vector3<f64>,
    pub vel_enu_m_s: Vector3<f64>,
    /// Achieved acceleration [m/s²].
    pub acc_enu_m_s2: Vector3<f64>,
    /// Body (x forward, y left, z up) to ENU.
    pub attitude: UnitQuaternion<f64>,
    /// Heading [rad], ENU: 0 = east, counter-clockwise positive.
    pub yaw_rad: f64,
    pub yaw_rate_rad_s: f64,
    /// Resting on the ground (in contact and not lifting off).
    pub landed: bool,
}

/// The simulated multirotor.
#[derive(Debug, Clone)]
pub struct Vehicle {
    config: VehicleConfig,
    state: VehicleState,
    /// Achieved specific thrust (thrust / mass) [m/s²], ENU.
    thrust: Vector3<f64>,
    vel_integral: Vector3<f64>,
}

/// Per-step controller output.
struct Command {
    thrust: Vector3<f64>,
    yaw_rate: f64,
}

impl Vehicle {
    /// A vehicle standing on the ground at `pos_enu_m` with heading `yaw_rad`, disarmed.
    pub fn new(config: VehicleConfig, pos_enu_m: Vector3<f64>, yaw_rad: f64) -> Self {
        let state = VehicleState {
            pos_enu_m,
            vel_enu_m_s: Vector3::zeros(),
            acc_enu_m_s2: Vector3::zeros(),
            attitude: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            yaw_rad,
            yaw_rate_rad_s: 0.0,
            landed: true,
        };
        Self {
            config,
            state,
            thrust: Vector3::zeros(),
            vel_integral: Vector3::zeros(),
        }
    }

    pub fn state(&self) -> &VehicleState {
        &self.state
    }

    pub fn config(&self) -> &VehicleConfig {
        &self.config
    }

    /// For parameters set in flight (PARAM_SET); the caller checks the values.
    pub fn config_mut(&mut self) -> &mut VehicleConfig {
        &mut self.config
    }

    /// Advances `dt` seconds tracking `sp`; with `armed` false the motors are off. `ground_z_m`
    /// is the terrain height under the vehicle.
    pub fn step(&mut self, dt: f64, sp: &Setpoint, armed: bool, ground_z_m: f64) {
        let substeps = (dt * self.config.physics_rate_hz).ceil().max(1.0);
        let h = dt / substeps;
        for _ in 0..substeps as usize {
            self.substep(h, sp, armed, ground_z_m);
        }
    }

    fn substep(&mut self, h: f64, sp: &Setpoint, armed: bool, ground_z: f64) {
        let cmd = if armed {
            self.control(h, sp)
        } else {
            self.vel_integral = Vector3::zeros();
            Command {
                thrust: Vector3::zeros(),
                yaw_rate: 0.0,
            }
        };
        // Motors off stop at once; otherwise the thrust follows with a first-order lag.
        let alpha = 1.0 - (-h / self.config.accel_time_constant_s).exp();
        self.thrust = if armed {
            self.thrust + (cmd.thrust - self.thrust) * alpha
        } else {
            cmd.thrust
        };
        let gravity = Vector3::new(0.0, 0.0, GRAVITY_M_S2);
        let mut acc = self.thrust - gravity;

        let s = &mut self.state;
        let on_ground = s.pos_enu_m.z <= ground_z + 1e-9;
        s.landed = on_ground && acc.z <= 0.0;
        if s.landed {
            // The ground carries the weight; friction stops sliding.
            acc = Vector3::zeros();
            s.vel_enu_m_s = Vector3::zeros();
            self.vel_integral = Vector3::zeros();
        } else {
            s.yaw_rad = wrap_pi(s.yaw_rad + cmd.yaw_rate * h);
        }
        s.yaw_rate_rad_s = if s.landed { 0.0 } else { cmd.yaw_rate };
        s.vel_enu_m_s += acc * h;
        s.pos_enu_m += s.vel_enu_m_s * h;
        if s.pos_enu_m.z < ground_z {
            s.pos_enu_m.z = ground_z;
            s.vel_enu_m_s.z = s.vel_enu_m_s.z.max(0.0);
        }
        s.acc_enu_m_s2 = acc;
        s.attitude = attitude_from_thrust(&self.thrust, s.yaw_rad);
    }

    /// The cascaded controller: the specific thrust and yaw rate it asks for.
    fn control(&mut self, h: f64, sp: &Setpoint) -> Command {
        let c = &self.config;
        let s = &self.state;
        let pos_err = sp.pos_enu_m - s.pos_enu_m;
        let mut p_term = Vector3::zeros();
        let mut vel_axis = [false; 3];
        let mut vel_sp = Vector3::zeros();
        for a in 0..3 {
            let has_pos = pos_err[a].is_finite();
            let has_vel = sp.vel_enu_m_s[a].is_finite();
            let acc_only = !has_pos && !has_vel && sp.acc_enu_m_s2[a].is_finite();
            vel_axis[a] = !acc_only;
            if has_pos {
                p_term[a] = if a < 2 { c.pos_gain_h } else { c.pos_gain_v } * pos_err[a];
            }
            if has_vel {
                vel_sp[a] = sp.vel_enu_m_s[a];
            }
        }
        // Braking-distance limit: never ask for more speed than can be shed before the target.
        let brake_h = c.braking_fraction * c.max_accel_h_m_s2;
        let e_h = Vector2::new(pos_err.x, pos_err.y).map(|e| if e.is_finite() { e } else { 0.0 });
        let p_h = Vector2::new(p_term.x, p_term.y);
        let limit_h = (2.0 * brake_h * e_h.norm()).sqrt();
        if p_h.norm() > limit_h {
            let scaled = p_h * (limit_h / p_h.norm());
            p_term.x = scaled.x;
            p_term.y = scaled.y;
        }
        if pos_err.z.is_finite() {
            let brake_v = c.braking_fraction
                * if pos_err.z > 0.0 {
                    c.max_accel_down_m_s2
                } else {
                    c.max_accel_up_m_s2
                };
            let limit_v = (2.0 * brake_v * pos_err.z.abs()).sqrt();
            p_term.z = p_term.z.clamp(-limit_v, limit_v);
        }
        vel_sp += p_term;
        let vh = Vector2::new(vel_sp.x, vel_sp.y);
        if vh.norm() > c.max_speed_h_m_s {
            let scaled = vh * (c.max_speed_h_m_s / vh.norm());
            vel_sp.x = scaled.x;
            vel_sp.y = scaled.y;
        }
        vel_sp.z = vel_sp.z.clamp(-c.max_speed_down_m_s, c.max_speed_up_m_s);

        let vel_err = vel_sp - s.vel_enu_m_s;
        let mut acc_sp = Vector3::zeros();
        for a in 0..3 {
            let [kp, ki, kd] = if a < 2 { c.vel_pid_h } else { c.vel_pid_v };
            if vel_axis[a] {
                acc_sp[a] = kp * vel_err[a] + ki * self.vel_integral[a] - kd * s.acc_enu_m_s2[a];
            }
            if sp.acc_enu_m_s2[a].is_finite() {
                acc_sp[a] += sp.acc_enu_m_s2[a];
            }
        }
        let unclamped = acc_sp;
        acc_sp.z = acc_sp.z.clamp(-c.max_accel_down_m_s2, c.max_accel_up_m_s2);
        let tilt_limit = (GRAVITY_M_S2 + acc_sp.z) * c.max_tilt_deg.to_radians().tan();
        let max_h = c.max_accel_h_m_s2.min(tilt_limit);
        let ah = Vector2::new(acc_sp.x, acc_sp.y);
        if ah.norm() > max_h {
            let scaled = ah * (max_h / ah.norm());
            acc_sp.x = scaled.x;
            acc_sp.y = scaled.y;
        }
        // Anti-windup: integrate only while the acceleration is not saturated.
        for a in 0..3 {
            if vel_axis[a] && (unclamped[a] - acc_sp[a]).abs() < 1e-9 {
                self.vel_integral[a] += vel_err[a] * h;
            }
        }

        let max_rate = c.max_yaw_rate_deg_s.to_radians();
        let yaw_rate = if sp.yaw_rad.is_finite() {
            (c.yaw_gain * wrap_pi(sp.yaw_rad - s.yaw_rad)).clamp(-max_rate, max_rate)
        } else if sp.yaw_rate_rad_s.is_finite() {
            sp.yaw_rate_rad_s.clamp(-max_rate, max_rate)
        } else {
            0.0
        };
        Command {
            thrust: acc_sp + Vector3::new(0.0, 0.0, GRAVITY_M_S2),
            yaw_rate,
        }
    }
}

/// The attitude whose body z axis points along `thrust` with heading `yaw` (PX4's
/// bodyzToAttitude); level when there is no thrust.
fn attitude_from_thrust(thrust: &Vector3<f64>, yaw: f64) -> UnitQuaternion<f64> {
    let z = if thrust.norm() > 1e-6 {
        thrust.normalize()
    } else {
        Vector3::z()
    };
    let heading = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
    let y = z.cross(&heading).normalize();
    let x = y.cross(&z);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    UnitQuaternion::from_rotation_matrix(&r)
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;

    fn hovering_at(pos: Vector3<f64>) -> Vehicle {
        let mut v = Vehicle::new(VehicleConfig::default(), Vector3::zeros(), 0.0);
        let sp = Setpoint::position(pos, 0.0);
        for _ in 0..3000 {
            v.step(DT, &sp, true, 0.0);
        }
        assert!((v.state().pos_enu_m - pos).norm() < 0.01, "{:?}", v.state());
        v
    }

    #[test]
    fn position_step_converges_without_exceeding_speed_limits() {
        let mut v = hovering_at(Vector3::new(0.0, 0.0, 10.0));
        let target = Vector3::new(60.0, 30.0, 25.0);
        let sp = Setpoint::position(target, 0.0);
        let (mut max_h, mut max_up, mut overshoot) = (0.0f64, 0.0f64, 0.0f64);
        let dir = (target - Vector3::new(0.0, 0.0, 10.0)).xy().normalize();
        for _ in 0..3000 {
            v.step(DT, &sp, true, 0.0);
            let s = v.state();
            max_h = max_h.max(s.vel_enu_m_s.xy().norm());
            max_up = max_up.max(s.vel_enu_m_s.z);
            overshoot = overshoot.max((s.pos_enu_m - target).xy().dot(&dir));
        }
        assert!(max_h <= 8.0 + 1e-6, "horizontal speed {max_h}");
        assert!(
            max_h > 7.9,
            "horizontal speed {max_h} never reached the limit"
        );
        assert!(max_up <= 3.0 + 1e-6, "climb rate {max_up}");
        // A raw 67 m position step (no trajectory, as an offboard setpoint can be) stops within
        // a metre of the target: the braking limit plans with 40 % of the deceleration.
        assert!(overshoot < 1.0, "overshoot {overshoot} m");
        assert!((v.state().pos_enu_m - target).norm() < 0.01);
    }

    #[test]
    fn velocity_setpoint_is_tracked_within_three_seconds() {
        let mut v = hovering_at(Vector3::new(0.0, 0.0, 10.0));
        let sp = Setpoint::velocity(Vector3::new(3.0, -4.0, 0.5));
        for _ in 0..300 {
            v.step(DT, &sp, true, 0.0);
        }
        // 5 m/s horizontally at 4 m/s² takes 1.25 s plus the loop's settling.
        let err = v.state().vel_enu_m_s - sp.vel_enu_m_s;
        assert!(err.norm() < 0.1, "velocity error {err:?} after 3 s");
    }

    #[test]
    fn moving_setpoint_with_feed_forward_is_tracked_closely() {
        // A circle of 20 m radius at 5 m/s (1.25 m/s² centripetal), streamed as position,
        // velocity and acceleration, as the planner's trajectory is: after one lap the
        // position error stays under 0.3 m (the 0.15 s thrust lag costs about 0.2 m).
        let (r, w) = (20.0, 0.25);
        let at = |t: f64| {
            let (s, c) = (w * t).sin_cos();
            Setpoint {
                pos_enu_m: Vector3::new(r * c, r * s, 10.0),
                vel_enu_m_s: Vector3::new(-r * w * s, r * w * c, 0.0),
                acc_enu_m_s2: Vector3::new(-r * w * w * c, -r * w * w * s, 0.0),
                ..Setpoint::none()
            }
        };
        let mut v = hovering_at(Vector3::new(r, 0.0, 10.0));
        let mut worst = 0.0f64;
        for k in 0..5000 {
            let t = k as f64 * DT;
            let sp = at(t);
            v.step(DT, &sp, true, 0.0);
            if t > 26.0 {
                worst = worst.max((v.state().pos_enu_m - at(t + DT).pos_enu_m).norm());
            }
        }
        assert!(worst < 0.3, "tracking error {worst} m");
    }

    #[test]
    fn speed_and_acceleration_limits_hold_for_excessive_setpoints() {
        let mut v = hovering_at(Vector3::new(0.0, 0.0, 50.0));
        let c = VehicleConfig::default();
        for sp_vel in [
            Vector3::new(30.0, 0.0, 20.0),
            Vector3::new(-20.0, 20.0, -20.0),
        ] {
            let sp = Setpoint::velocity(sp_vel);
            for _ in 0..1000 {
                v.step(DT, &sp, true, 0.0);
                let s = v.state();
                assert!(
                    s.vel_enu_m_s.xy().norm() <= c.max_speed_h_m_s + 1e-6,
                    "{s:?}"
                );
                assert!(s.vel_enu_m_s.z <= c.max_speed_up_m_s + 1e-6, "{s:?}");
                assert!(s.vel_enu_m_s.z >= -c.max_speed_down_m_s - 1e-6, "{s:?}");
                assert!(
                    s.acc_enu_m_s2.xy().norm() <= c.max_accel_h_m_s2 + 1e-6,
                    "{s:?}"
                );
                assert!(s.acc_enu_m_s2.z <= c.max_accel_up_m_s2 + 1e-6, "{s:?}");
                assert!(s.acc_enu_m_s2.z >= -c.max_accel_down_m_s2 - 1e-6, "{s:?}");
                let tilt = s
                    .attitude
                    .transform_vector(&Vector3::z())
                    .angle(&Vector3::z());
                assert!(tilt <= c.max_tilt_deg.to_radians() + 1e-6, "tilt {tilt}");
            }
        }
    }

    #[test]
    fn acceleration_lags_the_command_by_the_time_constant() {
        let mut v = hovering_at(Vector3::new(0.0, 0.0, 10.0));
        let sp = Setpoint {
            acc_enu_m_s2: Vector3::new(2.0, 0.0, f64::NAN),
            ..Setpoint::none()
        };
        for _ in 0..15 {
            v.step(DT, &sp, true, 0.0);
        }
        // After one time constant: 1 - 1/e of the step.
        let a = v.state().acc_enu_m_s2.x;
        assert!(
            (a - 2.0 * (1.0 - (-1.0f64).exp())).abs() < 0.05,
            "acceleration {a}"
        );
    }

    #[test]
    fn attitude_tilts_toward_the_acceleration() {
        let mut v = hovering_at(Vector3::new(0.0, 0.0, 10.0));
        let sp = Setpoint::velocity(Vector3::new(0.0, 5.0, 0.0));
        for _ in 0..30 {
            v.step(DT, &sp, true, 0.0);
        }
        let body_z = v.state().attitude.transform_vector(&Vector3::z());
        assert!(
            body_z.y > 0.1 && body_z.x.abs() < 1e-6,
            "thrust axis {body_z:?}"
        );
        // Heading east, accelerating north = to the left: rolled left-side down.
        let (roll, pitch, _) = v.state().attitude.euler_angles();
        assert!(
            roll < -0.1 && pitch.abs() < 1e-6,
            "roll {roll}, pitch {pitch}"
        );
        let forward = v.state().attitude.transform_vector(&Vector3::x());
        assert!(forward.x > 0.9, "still facing east: {forward:?}");
    }

    #[test]
    fn yaw_turns_at_the_rate_limit_toward_the_setpoint() {
        let mut v = hovering_at(Vector3::new(0.0, 0.0, 10.0));
        let sp = Setpoint::position(Vector3::new(0.0, 0.0, 10.0), std::f64::consts::PI * 0.9);
        let mut max_rate = 0.0f64;
        for _ in 0..1000 {
            v.step(DT, &sp, true, 0.0);
            max_rate = max_rate.max(v.state().yaw_rate_rad_s.abs());
        }
        assert!(max_rate <= 45f64.to_radians() + 1e-9);
        assert!((v.state().yaw_rad - std::f64::consts::PI * 0.9).abs() < 1e-3);
    }

    #[test]
    fn vehicle_rests_on_ground_when_disarmed_and_lands_softly() {
        let mut v = Vehicle::new(VehicleConfig::default(), Vector3::new(1.0, 2.0, 5.0), 0.0);
        v.step(0.5, &Setpoint::none(), true, 5.0);
        assert!(v.state().landed && v.state().pos_enu_m.z == 5.0);
        // Armed with a position below the ground: it pushes into the ground and stays landed.
        let below = Setpoint::position(Vector3::new(1.0, 2.0, 0.0), 0.0);
        v.step(2.0, &below, true, 5.0);
        assert!(v.state().landed && v.state().pos_enu_m.z == 5.0);

        let mut v = hovering_at(Vector3::new(0.0, 0.0, 3.0));
        let down = Setpoint::velocity(Vector3::new(0.0, 0.0, -1.0));
        for _ in 0..500 {
            v.step(DT, &down, true, 0.0);
        }
        let s = v.state();
        assert!(
            s.landed && s.pos_enu_m.z == 0.0 && s.vel_enu_m_s == Vector3::zeros(),
            "{s:?}"
        );
    }

    #[test]
    fn takes_off_from_the_ground_when_armed() {
        let mut v = Vehicle::new(VehicleConfig::default(), Vector3::zeros(), 0.0);
        let up = Setpoint::position(Vector3::new(0.0, 0.0, 2.5), 0.0);
        v.step(0.1, &up, false, 0.0);
        assert!(v.state().landed, "disarmed: no lift");
        for _ in 0..1000 {
            v.step(DT, &up, true, 0.0);
        }
        assert!(!v.state().landed && (v.state().pos_enu_m.z - 2.5).abs() < 0.01);
    }

    #[test]
    fn invalid_setpoints_are_recognised() {
        assert!(!Setpoint::none().is_valid());
        assert!(Setpoint::velocity(Vector3::new(1.0, f64::NAN, f64::NAN)).is_valid());
        let mut inf = Setpoint::position(Vector3::zeros(), 0.0);
        inf.vel_enu_m_s.x = f64::INFINITY;
        assert!(!inf.is_valid());
    }
}

//! What the vehicle is told to fly at each instant: the planner's trajectory sampled at `now`,
//! or, when there is no trustworthy trajectory, a hold at the vehicle's position.
//!
//! The rule that keeps the drone safe when the planner dies: a trajectory is flown only while
//! `now` lies within its own horizon (`t_start_ns ..= t_end_ns`) and its first point is younger
//! than `max_trajectory_age_s`. Otherwise — and before any trajectory has arrived — the link
//! holds: a braking profile from the position and velocity the vehicle had when the hold began
//! (constant deceleration along its velocity, position and velocity streamed), then the point
//! where it came to rest — so it stops within about a second instead of overshooting a point
//! it has already passed and flying back.
//! A setpoint from an expired trajectory is never produced, and none carries a velocity or
//! acceleration feed-forward beyond the vehicle's limits ([`FeedForwardLimits`]): a trajectory
//! that asks for more is clamped and counted as a defect of the planner.

use shared_types::{Invalid, Message, Trajectory};

use world::angle::wrap_pi;

/// Why the link holds instead of flying a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldReason {
    /// No valid trajectory has arrived yet.
    NoTrajectory,
    /// `now` is past the trajectory's last point.
    Expired,
    /// The trajectory has not been refreshed within the maximum age.
    Stale,
}

/// Where a setpoint came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetpointKind {
    Trajectory,
    Hold(HoldReason),
}

/// One setpoint in ENU, before conversion to SET_POSITION_TARGET_LOCAL_NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SetpointEnu {
    /// [m] ENU.
    pub pos_enu_m: [f64; 3],
    /// [m/s] ENU; zero in a hold.
    pub vel_enu_m_s: [f64; 3],
    /// [m/s^2] ENU; `None` (ignored by the flight controller) in a hold.
    pub acc_enu_m_s2: Option<[f64; 3]>,
    /// [rad] ENU yaw (facing the actor, as planned).
    pub yaw_enu_rad: f64,
    pub kind: SetpointKind,
}

impl SetpointEnu {
    pub fn is_hold(&self) -> bool {
        matches!(self.kind, SetpointKind::Hold(_))
    }
}

/// Linear interpolation of a trajectory at `t_ns`, clamped to its first and last points; yaw
/// along the shorter arc. The caller checks the horizon (see [`SetpointSource`]).
pub fn sample_trajectory(traj: &Trajectory, t_ns: u64) -> SetpointEnu {
    let n = traj.n.max(1) as usize;
    let s = (t_ns as f64 - traj.t_start_ns as f64) * 1e-9 / traj.dt_s;
    let s = s.clamp(0.0, (n - 1) as f64);
    let i = (s.floor() as usize).min(n.saturating_sub(2));
    let (j, f) = if n == 1 {
        (0, 0.0)
    } else {
        (i + 1, s - i as f64)
    };
    let lerp =
        |a: &[[f64; 3]]| -> [f64; 3] { std::array::from_fn(|k| a[i][k] + f * (a[j][k] - a[i][k])) };
    let y0 = traj.yaw_enu_rad[i];
    let yaw = wrap_pi(y0 + f * wrap_pi(traj.yaw_enu_rad[j] - y0));
    SetpointEnu {
        pos_enu_m: lerp(&traj.pos_enu_m),
        vel_enu_m_s: lerp(&traj.vel_enu_m_s),
        acc_enu_m_s2: Some(lerp(&traj.acc_enu_m_s2)),
        yaw_enu_rad: yaw,
        kind: SetpointKind::Trajectory,
    }
}

/// The speed and acceleration the vehicle can fly: the planner's `DynamicLimits` as the link's
/// params repeat them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeedForwardLimits {
    pub max_speed_m_s: f64,
    pub max_acceleration_m_s2: f64,
}

impl FeedForwardLimits {
    /// Scales the setpoint's velocity and acceleration down to the limits' norms; whether either
    /// was beyond them (a hold's absent acceleration is not).
    pub fn clamp(&self, sp: &mut SetpointEnu) -> bool {
        let limit = |v: &mut [f64; 3], max: f64| {
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let over = norm > max;
            if over {
                v.iter_mut().for_each(|x| *x *= max / norm);
            }
            over
        };
        let fast = limit(&mut sp.vel_enu_m_s, self.max_speed_m_s);
        let hard = sp
            .acc_enu_m_s2
            .as_mut()
            .is_some_and(|a| limit(a, self.max_acceleration_m_s2));
        fast || hard
    }
}

/// The vehicle's position, velocity and heading, for holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub pos_enu_m: [f64; 3],
    pub vel_enu_m_s: [f64; 3],
    pub yaw_enu_rad: f64,
}

/// [m/s²] the deceleration a hold brakes with: below a multirotor's limit (4 m/s² in the
/// simulator, more on most airframes), so the vehicle can follow the profile.
pub const HOLD_BRAKING_M_S2: f64 = 3.0;

/// [m/s] below this the vehicle counts as at rest (the hold point is fixed where it is).
pub const REST_SPEED_M_S: f64 = 0.3;

impl Pose {
    /// [m/s]
    pub fn speed(&self) -> f64 {
        let v = self.vel_enu_m_s;
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    }

    /// [s] how long braking from this pose takes.
    pub fn braking_time_s(&self) -> f64 {
        self.speed() / HOLD_BRAKING_M_S2
    }

    /// Position and velocity `t` seconds into braking at [`HOLD_BRAKING_M_S2`] from this pose;
    /// at rest at the stopping point once the braking time has passed.
    pub fn braking(&self, t: f64) -> ([f64; 3], [f64; 3]) {
        let v = self.vel_enu_m_s;
        let speed = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if speed < 1e-6 {
            return (self.pos_enu_m, [0.0; 3]);
        }
        let t = t.clamp(0.0, speed / HOLD_BRAKING_M_S2);
        // Speed falls linearly: s(t) = speed - a t; distance = speed t - a t² / 2.
        let now_speed = speed - HOLD_BRAKING_M_S2 * t;
        let distance = speed * t - 0.5 * HOLD_BRAKING_M_S2 * t * t;
        let pos = std::array::from_fn(|i| self.pos_enu_m[i] + v[i] / speed * distance);
        let vel = std::array::from_fn(|i| v[i] / speed * now_speed);
        (pos, vel)
    }
}

/// Keeps the latest valid trajectory and turns it into setpoints under the rule above.
pub struct SetpointSource {
    max_age_ns: u64,
    trajectory: Option<Box<Trajectory>>,
    /// Where and when the current hold began; cleared when a trajectory is flown again.
    hold_at: Option<(Pose, u64)>,
    limits: FeedForwardLimits,
    /// Setpoints whose feed-forward was clamped to `limits`.
    clamped: u64,
}

impl SetpointSource {
    pub fn new(max_trajectory_age_s: f64, limits: FeedForwardLimits) -> Self {
        Self {
            max_age_ns: (max_trajectory_age_s * 1e9) as u64,
            trajectory: None,
            hold_at: None,
            limits,
            clamped: 0,
        }
    }

    /// Setpoints so far whose velocity or acceleration feed-forward was beyond the limits
    /// (clamped before sending).
    pub fn clamped(&self) -> u64 {
        self.clamped
    }

    /// Offers the latest trajectory from the bus. Returns `Ok(true)` when it replaced the one
    /// being flown, `Ok(false)` for the same or an older plan, and the reason for an invalid one
    /// (which is dropped; the previous plan stays in force while it is valid).
    pub fn offer(&mut self, traj: &Trajectory) -> Result<bool, Invalid> {
        if let Some(cur) = &self.trajectory {
            let same = cur.stamp.seq == traj.stamp.seq && cur.t_start_ns == traj.t_start_ns;
            if same || traj.t_start_ns < cur.t_start_ns {
                return Ok(false);
            }
        }
        traj.validate()?;
        self.trajectory = Some(Box::new(*traj));
        Ok(true)
    }

    /// Whether the trajectory held now may be flown at `now_ns`; the hold reason if not.
    pub fn check(&self, now_ns: u64) -> Result<&Trajectory, HoldReason> {
        let t = self.trajectory.as_deref().ok_or(HoldReason::NoTrajectory)?;
        if now_ns > t.t_end_ns() {
            Err(HoldReason::Expired)
        } else if now_ns.saturating_sub(t.t_start_ns) > self.max_age_ns {
            Err(HoldReason::Stale)
        } else {
            Ok(t)
        }
    }

    /// The setpoint for `now_ns`. `vehicle` is the latest reported pose; without one a hold
    /// has no position, and `None` is returned (send nothing rather than a guess).
    pub fn sample(&mut self, now_ns: u64, vehicle: Option<Pose>) -> Option<SetpointEnu> {
        match self.check(now_ns) {
            Ok(t) => {
                let mut sp = sample_trajectory(t, now_ns);
                self.clamped += u64::from(self.limits.clamp(&mut sp));
                self.hold_at = None;
                Some(sp)
            }
            Err(reason) => {
                let (mut at, mut since_ns) = match self.hold_at {
                    Some(h) => h,
                    None => {
                        let h = (vehicle?, now_ns);
                        self.hold_at = Some(h);
                        h
                    }
                };
                // Once the braking profile has ended and the vehicle has come to rest, hold
                // where it is: a vehicle that braked less hard than planned stays where it
                // stopped instead of flying back to the profile's end. (A pose at rest brakes
                // to itself.)
                let braked = now_ns.saturating_sub(since_ns) as f64 * 1e-9 >= at.braking_time_s();
                if braked && at.speed() > 0.0 {
                    if let Some(v) = vehicle.filter(|v| v.speed() < REST_SPEED_M_S) {
                        at = Pose {
                            vel_enu_m_s: [0.0; 3],
                            yaw_enu_rad: at.yaw_enu_rad,
                            ..v
                        };
                        since_ns = now_ns;
                        self.hold_at = Some((at, since_ns));
                    }
                }
                let (pos, vel) = at.braking(now_ns.saturating_sub(since_ns) as f64 * 1e-9);
                Some(SetpointEnu {
                    pos_enu_m: pos,
                    vel_enu_m_s: vel,
                    acc_enu_m_s2: None,
                    yaw_enu_rad: at.yaw_enu_rad,
                    kind: SetpointKind::Hold(reason),
                })
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use shared_types::MAX_HORIZON_POINTS;

    const S: u64 = 1_000_000_000;

    /// The planner's default limits.
    const LIMITS: FeedForwardLimits = FeedForwardLimits {
        max_speed_m_s: 7.5,
        max_acceleration_m_s2: 5.0,
    };

    /// A straight trajectory east at 2 m/s from (10, 20, 5), `n` points 0.1 s apart, yaw north.
    pub(crate) fn eastward(t_start_ns: u64, n: u32, seq: u64) -> Trajectory {
        let mut t = Trajectory {
            stamp: shared_types::Stamp {
                seq,
                t_origin_ns: t_start_ns,
                t_publish_ns: t_start_ns,
            },
            t_start_ns,
            dt_s: 0.1,
            n,
            hold: 0,
            _pad: [0; 3],
            pos_enu_m: [[0.0; 3]; MAX_HORIZON_POINTS],
            vel_enu_m_s: [[0.0; 3]; MAX_HORIZON_POINTS],
            acc_enu_m_s2: [[0.0; 3]; MAX_HORIZON_POINTS],
            yaw_enu_rad: [std::f64::consts::FRAC_PI_2; MAX_HORIZON_POINTS],
        };
        for i in 0..n as usize {
            t.pos_enu_m[i] = [10.0 + 0.2 * i as f64, 20.0, 5.0];
            t.vel_enu_m_s[i] = [2.0, 0.0, 0.0];
            t.acc_enu_m_s2[i] = [0.0, 0.0, 0.1 * i as f64];
        }
        t
    }

    fn pose() -> Pose {
        Pose {
            pos_enu_m: [1.0, 2.0, 3.0],
            vel_enu_m_s: [0.0; 3],
            yaw_enu_rad: 0.5,
        }
    }

    #[test]
    fn trajectory_is_interpolated_linearly_between_points() {
        let t = eastward(10 * S, 101, 1);
        let sp = sample_trajectory(&t, 10 * S + 250_000_000);
        assert!((sp.pos_enu_m[0] - 10.5).abs() < 1e-9, "{sp:?}");
        assert_eq!(sp.vel_enu_m_s, [2.0, 0.0, 0.0]);
        assert!((sp.acc_enu_m_s2.unwrap()[2] - 0.25).abs() < 1e-9);
        assert_eq!(sp.kind, SetpointKind::Trajectory);
        // Clamped before the start and at the end.
        assert_eq!(sample_trajectory(&t, 9 * S).pos_enu_m, t.pos_enu_m[0]);
        assert_eq!(sample_trajectory(&t, 30 * S).pos_enu_m, t.pos_enu_m[100]);
    }

    #[test]
    fn yaw_interpolates_along_the_shorter_arc() {
        let mut t = eastward(0, 2, 1);
        t.yaw_enu_rad[0] = 3.0;
        t.yaw_enu_rad[1] = -3.0; // 0.28 rad further counter-clockwise, across +-pi
        let mid = sample_trajectory(&t, 50_000_000).yaw_enu_rad;
        assert!((mid.abs() - std::f64::consts::PI).abs() < 1e-9, "{mid}");
    }

    #[test]
    fn single_point_trajectory_samples_its_point() {
        let t = eastward(0, 1, 1);
        assert_eq!(sample_trajectory(&t, 0).pos_enu_m, [10.0, 20.0, 5.0]);
    }

    #[test]
    fn setpoints_hold_the_vehicle_position_before_any_trajectory() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        assert_eq!(src.sample(0, None), None, "no position: nothing to send");
        let sp = src.sample(0, Some(pose())).unwrap();
        assert_eq!(sp.kind, SetpointKind::Hold(HoldReason::NoTrajectory));
        assert_eq!(sp.pos_enu_m, [1.0, 2.0, 3.0]);
        assert_eq!(sp.vel_enu_m_s, [0.0; 3]);
        assert_eq!(sp.acc_enu_m_s2, None);
        assert_eq!(sp.yaw_enu_rad, 0.5);
    }

    #[test]
    fn setpoints_follow_a_fresh_trajectory() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        assert_eq!(src.offer(&eastward(10 * S, 101, 1)), Ok(true));
        let sp = src.sample(10 * S + S / 2, Some(pose())).unwrap();
        assert_eq!(sp.kind, SetpointKind::Trajectory);
        assert!((sp.pos_enu_m[0] - 11.0).abs() < 1e-9);
    }

    #[test]
    fn setpoints_become_hold_when_trajectory_expires() {
        // A 1 s trajectory with a generous max age: past its last point it is not flown.
        let mut src = SetpointSource::new(5.0, LIMITS);
        src.offer(&eastward(10 * S, 11, 1)).unwrap();
        assert_eq!(
            src.sample(11 * S, Some(pose())).unwrap().kind,
            SetpointKind::Trajectory,
            "the last point itself is still valid"
        );
        let sp = src.sample(11 * S + 1, Some(pose())).unwrap();
        assert_eq!(sp.kind, SetpointKind::Hold(HoldReason::Expired));
        assert_eq!(sp.pos_enu_m, pose().pos_enu_m, "hold where the vehicle is");
        assert_eq!(sp.vel_enu_m_s, [0.0; 3]);
    }

    #[test]
    fn setpoints_become_hold_when_trajectory_is_not_refreshed() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        src.offer(&eastward(10 * S, 101, 1)).unwrap();
        assert!(!src.sample(11 * S, Some(pose())).unwrap().is_hold());
        let sp = src.sample(11 * S + 1_000, Some(pose())).unwrap();
        assert_eq!(sp.kind, SetpointKind::Hold(HoldReason::Stale));
    }

    #[test]
    fn a_hold_begun_at_speed_stops_where_braking_ends_not_behind_the_vehicle() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        let moving = Pose {
            pos_enu_m: [0.0, 0.0, 5.0],
            vel_enu_m_s: [4.0, 0.0, 0.0],
            yaw_enu_rad: 0.0,
        };
        let first = src.sample(S, Some(moving)).unwrap();
        assert!(first.is_hold());
        assert_eq!(first.pos_enu_m, moving.pos_enu_m);
        assert_eq!(
            first.vel_enu_m_s,
            [4.0, 0.0, 0.0],
            "braking starts from its speed"
        );
        // Half a second in: 4 - 3 * 0.5 = 2.5 m/s, 4 * 0.5 - 1.5 * 0.25 = 1.625 m on.
        let half = src.sample(S + S / 2, Some(pose())).unwrap();
        assert!(
            (half.vel_enu_m_s[0] - 2.5).abs() < 1e-9,
            "{:?}",
            half.vel_enu_m_s
        );
        assert!(
            (half.pos_enu_m[0] - 1.625).abs() < 1e-9,
            "{:?}",
            half.pos_enu_m
        );
        // 4 m/s braking at 3 m/s² stops after 4/3 s and 16 / 6 m, and stays there while the
        // vehicle is still moving.
        let still_moving = Pose {
            vel_enu_m_s: [0.5, 0.0, 0.0],
            ..pose()
        };
        let stopped = src.sample(3 * S, Some(still_moving)).unwrap();
        assert!((stopped.pos_enu_m[0] - 16.0 / 6.0).abs() < 1e-9);
        assert_eq!(stopped.vel_enu_m_s, [0.0; 3]);
        // A vehicle that overshot the profile and has come to rest is held where it is.
        let overshot = Pose {
            pos_enu_m: [3.5, 0.0, 5.0],
            vel_enu_m_s: [0.1, 0.0, 0.0],
            yaw_enu_rad: 0.0,
        };
        let rest = src.sample(4 * S, Some(overshot)).unwrap();
        assert_eq!(rest.pos_enu_m, overshot.pos_enu_m);
        assert_eq!(rest.vel_enu_m_s, [0.0; 3]);
        let later = src.sample(9 * S, Some(pose())).unwrap();
        assert_eq!(
            later.pos_enu_m, overshot.pos_enu_m,
            "the hold point stays put"
        );
    }

    #[test]
    fn hold_keeps_the_position_where_it_began() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        src.sample(0, Some(pose()));
        let drifted = Pose {
            pos_enu_m: [5.0, 5.0, 5.0],
            vel_enu_m_s: [0.0; 3],
            yaw_enu_rad: 1.0,
        };
        assert_eq!(
            src.sample(S, Some(drifted)).unwrap().pos_enu_m,
            [1.0, 2.0, 3.0]
        );
        // A new plan ends the hold; the next hold starts from the new position.
        src.offer(&eastward(2 * S, 101, 1)).unwrap();
        assert!(!src.sample(2 * S, Some(drifted)).unwrap().is_hold());
        let sp = src.sample(20 * S, Some(drifted)).unwrap();
        assert_eq!(sp.pos_enu_m, [5.0, 5.0, 5.0]);
    }

    #[test]
    fn invalid_or_older_trajectories_do_not_replace_the_current_one() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        src.offer(&eastward(10 * S, 101, 2)).unwrap();
        let mut bad = eastward(11 * S, 101, 3);
        bad.pos_enu_m[7][1] = f64::NAN;
        assert!(src.offer(&bad).is_err());
        assert_eq!(src.offer(&eastward(9 * S, 101, 1)), Ok(false), "older");
        assert_eq!(src.offer(&eastward(10 * S, 101, 2)), Ok(false), "same");
        let sp = src.sample(10 * S, Some(pose())).unwrap();
        assert_eq!(sp.pos_enu_m, [10.0, 20.0, 5.0]);
    }

    #[test]
    fn an_over_limit_feed_forward_is_clamped_to_the_limits_and_counted() {
        let mut src = SetpointSource::new(1.0, LIMITS);
        let mut fast = eastward(10 * S, 101, 1);
        for i in 0..101 {
            fast.vel_enu_m_s[i] = [9.0, 12.0, 0.0]; // 15 m/s
            fast.acc_enu_m_s2[i] = [0.0, 0.0, -19.3];
        }
        src.offer(&fast).unwrap();
        let sp = src.sample(10 * S, Some(pose())).unwrap();
        assert_eq!(sp.kind, SetpointKind::Trajectory);
        let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm(sp.vel_enu_m_s) - 7.5).abs() < 1e-9, "{sp:?}");
        assert!(
            (sp.vel_enu_m_s[0] / sp.vel_enu_m_s[1] - 0.75).abs() < 1e-9,
            "direction kept"
        );
        assert!(
            (norm(sp.acc_enu_m_s2.unwrap()) - 5.0).abs() < 1e-9,
            "{sp:?}"
        );
        assert_eq!(src.clamped(), 1);
        // A trajectory within the limits is sent as it is and not counted.
        src.offer(&eastward(11 * S, 101, 2)).unwrap();
        let sp = src.sample(11 * S, Some(pose())).unwrap();
        assert_eq!(sp.vel_enu_m_s, [2.0, 0.0, 0.0]);
        assert_eq!(src.clamped(), 1);
    }
}

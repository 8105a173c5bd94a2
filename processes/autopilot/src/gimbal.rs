//! The gimbal through gimbal protocol v2: claim primary control of the autopilot's gimbal
//! manager, then stream the tracker's rates as GIMBAL_MANAGER_SET_PITCHYAW.
//!
//! The manager obeys only its primary controller, so nothing is sent before
//! MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE has been accepted. Until then it is repeated with a
//! doubling back-off (1, 2, 4, ... s, at most 60 s): a vehicle without a gimbal manager never
//! answers, and is asked ever more rarely and warned about once, not every second. Angles are NaN (unused) and rates set: the tracker closes the loop on the image. A
//! stale or holding `gimbal_cmd` becomes zero rates, so the gimbal stops where it points when
//! the tracker dies. Yaw follows the vehicle (YAW_IN_VEHICLE_FRAME): the drone's own yaw faces
//! the actor, and the gimbal corrects around it; pitch and roll are horizon-stabilised.

use mavlink::dialects::ardupilotmega::{GimbalManagerFlags, MavResult};
use shared_types::GimbalCmd;

/// [ns] the first retry of DO_GIMBAL_MANAGER_CONFIGURE; the delay doubles per attempt...
const CONFIGURE_RETRY_NS: u64 = 1_000_000_000;
/// [ns] ...up to this.
const MAX_CONFIGURE_RETRY_NS: u64 = 60_000_000_000;
/// Unanswered claims after which the vehicle is said not to answer (once).
const UNANSWERED_WARNING_AFTER: u32 = 3;

/// Rates for one GIMBAL_MANAGER_SET_PITCHYAW.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PitchYawRates {
    /// [rad/s] positive up.
    pub pitch_rate_rad_s: f32,
    /// [rad/s] positive to the right (clockwise from above), as MAVLink and `GimbalCmd`.
    pub yaw_rate_rad_s: f32,
}

/// Flags of every GIMBAL_MANAGER_SET_PITCHYAW the link sends.
pub fn pitchyaw_flags() -> GimbalManagerFlags {
    GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_ROLL_LOCK
        | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_PITCH_LOCK
        | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_IN_VEHICLE_FRAME
}

/// What the gimbal part wants sent this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GimbalOutput {
    /// Send MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE (claim primary control).
    pub configure: bool,
    pub rates: Option<PitchYawRates>,
    /// Set once per process, when this many claims went unanswered: warn that the vehicle
    /// does not answer and how to turn the gimbal manager off.
    pub unanswered: Option<u32>,
}

/// Gimbal-manager control, on an explicit clock (ns).
pub struct GimbalControl {
    max_age_ns: u64,
    configured: bool,
    next_configure_ns: u64,
    /// [ns] the delay before the next claim.
    retry_ns: u64,
    /// Claims sent since the last answer.
    unanswered: u32,
    warned: bool,
    latest: Option<GimbalCmd>,
}

impl GimbalControl {
    pub fn new(max_cmd_age_s: f64) -> Self {
        Self {
            max_age_ns: (max_cmd_age_s * 1e9) as u64,
            configured: false,
            next_configure_ns: 0,
            retry_ns: CONFIGURE_RETRY_NS,
            unanswered: 0,
            warned: false,
            latest: None,
        }
    }

    pub fn configured(&self) -> bool {
        self.configured
    }

    /// The latest `gimbal_cmd` from the bus; an invalid one is ignored by the caller.
    pub fn command(&mut self, cmd: &GimbalCmd) {
        self.latest = Some(*cmd);
    }

    /// COMMAND_ACK for DO_GIMBAL_MANAGER_CONFIGURE.
    pub fn configure_ack(&mut self, result: MavResult) {
        self.configured = result == MavResult::MAV_RESULT_ACCEPTED;
        self.unanswered = 0;
    }

    /// The flight controller was lost: claim control again, at once, when it is back.
    pub fn vehicle_lost(&mut self) {
        self.configured = false;
        self.next_configure_ns = 0;
        self.retry_ns = CONFIGURE_RETRY_NS;
        self.unanswered = 0;
    }

    /// Called at the setpoint rate.
    pub fn poll(&mut self, now_ns: u64) -> GimbalOutput {
        if !self.configured {
            let configure = now_ns >= self.next_configure_ns;
            let mut unanswered = None;
            if configure {
                self.next_configure_ns = now_ns + self.retry_ns;
                self.retry_ns = (2 * self.retry_ns).min(MAX_CONFIGURE_RETRY_NS);
                if self.unanswered >= UNANSWERED_WARNING_AFTER && !self.warned {
                    self.warned = true;
                    unanswered = Some(self.unanswered);
                }
                self.unanswered += 1;
            }
            return GimbalOutput {
                configure,
                rates: None,
                unanswered,
            };
        }
        let Some(cmd) = self.latest else {
            return GimbalOutput::default();
        };
        let t_cmd = cmd.stamp.t_publish_ns.max(cmd.stamp.t_origin_ns);
        let fresh = now_ns.saturating_sub(t_cmd) <= self.max_age_ns;
        let finite = |v: f32| if v.is_finite() { v } else { 0.0 };
        let rates = if fresh && cmd.hold == 0 {
            PitchYawRates {
                pitch_rate_rad_s: finite(cmd.pitch_rate_rad_s),
                yaw_rate_rad_s: finite(cmd.yaw_rate_rad_s),
            }
        } else {
            PitchYawRates {
                pitch_rate_rad_s: 0.0,
                yaw_rate_rad_s: 0.0,
            }
        };
        GimbalOutput {
            configure: false,
            rates: Some(rates),
            unanswered: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::Stamp;

    const MS: u64 = 1_000_000;

    fn cmd(t_ns: u64, yaw_rate: f32, pitch_rate: f32, hold: u8) -> GimbalCmd {
        GimbalCmd {
            stamp: Stamp {
                seq: 1,
                t_origin_ns: t_ns,
                t_publish_ns: t_ns,
            },
            yaw_rate_rad_s: yaw_rate,
            pitch_rate_rad_s: pitch_rate,
            hold,
            _pad: [0; 7],
        }
    }

    #[test]
    fn control_is_claimed_before_any_rate_is_sent_and_reclaimed_until_accepted() {
        let mut g = GimbalControl::new(0.3);
        g.command(&cmd(0, 0.1, 0.0, 0));
        assert_eq!(
            g.poll(0),
            GimbalOutput {
                configure: true,
                rates: None,
                unanswered: None,
            }
        );
        assert_eq!(
            g.poll(500 * MS),
            GimbalOutput::default(),
            "waiting for the ACK"
        );
        assert!(g.poll(1000 * MS).configure, "repeated after 1 s");
        g.configure_ack(MavResult::MAV_RESULT_DENIED);
        assert!(!g.poll(2000 * MS).configure, "then after 2 s more");
        assert!(g.poll(3000 * MS).configure);
        g.configure_ack(MavResult::MAV_RESULT_ACCEPTED);
        assert!(g.configured());
        g.vehicle_lost();
        assert!(
            g.poll(2100 * MS).configure,
            "claimed again after a lost vehicle"
        );
    }

    #[test]
    fn an_unanswered_claim_backs_off_to_a_minute_and_is_warned_about_once() {
        let mut g = GimbalControl::new(0.3);
        let mut sent = Vec::new();
        let mut warnings = Vec::new();
        for t_s in 0..400u64 {
            let o = g.poll(t_s * 1000 * MS);
            if o.configure {
                sent.push(t_s);
            }
            warnings.extend(o.unanswered.map(|n| (t_s, n)));
        }
        assert_eq!(sent, [0, 1, 3, 7, 15, 31, 63, 123, 183, 243, 303, 363]);
        assert_eq!(warnings, [(7, 3)], "once, at the fourth claim");
        // Back after a lost vehicle: claimed at once, and the schedule starts over.
        g.vehicle_lost();
        assert!(g.poll(400_000 * MS).configure);
        assert!(g.poll(401_000 * MS).configure);
        assert_eq!(g.poll(402_000 * MS).unanswered, None, "warned already");
    }

    #[test]
    fn fresh_command_rates_pass_through_with_yaw_positive_right() {
        let mut g = GimbalControl::new(0.3);
        g.configure_ack(MavResult::MAV_RESULT_ACCEPTED);
        g.command(&cmd(1000 * MS, 0.25, -0.1, 0));
        let r = g.poll(1100 * MS).rates.unwrap();
        assert_eq!((r.yaw_rate_rad_s, r.pitch_rate_rad_s), (0.25, -0.1));
    }

    #[test]
    fn gimbal_holds_when_the_command_is_stale_holding_or_nan() {
        let mut g = GimbalControl::new(0.3);
        g.configure_ack(MavResult::MAV_RESULT_ACCEPTED);
        assert_eq!(
            g.poll(0).rates,
            None,
            "nothing to say before the first command"
        );
        let zero = Some(PitchYawRates {
            pitch_rate_rad_s: 0.0,
            yaw_rate_rad_s: 0.0,
        });
        g.command(&cmd(1000 * MS, 0.25, 0.1, 0));
        assert_eq!(g.poll(1301 * MS).rates, zero, "stale");
        g.command(&cmd(2000 * MS, 0.25, 0.1, 1));
        assert_eq!(g.poll(2000 * MS).rates, zero, "hold");
        g.command(&cmd(3000 * MS, f32::NAN, 0.0, 0));
        assert_eq!(g.poll(3000 * MS).rates, zero, "NaN");
    }
}

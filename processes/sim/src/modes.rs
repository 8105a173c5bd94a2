//! PX4-like flight modes, arming and the offboard failsafe, as a pure state machine.
//!
//! Time is passed in explicitly (`now`, seconds, monotonic), so every rule is testable without a
//! clock. The rules, after PX4's commander:
//! - Arming needs the vehicle landed and no failsafe pending; in Offboard it also needs a live
//!   setpoint stream. A failsafe stays pending until a mode command is accepted (the operator
//!   has taken over).
//! - Disarming needs the vehicle landed unless forced. The vehicle disarms itself after
//!   `auto_disarm_landed_s` on the ground following a flight (COM_DISARM_LAND), or after
//!   `auto_disarm_preflight_s` if it was armed and never took off (COM_DISARM_PRFLT).
//! - Offboard is entered only while the setpoint stream is live: setpoints at least every
//!   `1 / offboard_min_rate_hz` for the last `offboard_warmup_s`. Once in Offboard, no setpoint
//!   for `offboard_loss_timeout_s` (COM_OF_LOSS_T) triggers the configured failsafe action.
//! - Takeoff needs the vehicle armed and landed; it climbs to the altitude and then holds.
//! - The simulator has no sticks: Manual and Position hold the position they were entered at,
//!   like PX4's Position mode with centred sticks.

use mav_conventions::modes::{
    Px4Mode, PX4_MAIN_AUTO, PX4_MAIN_MANUAL, PX4_MAIN_OFFBOARD, PX4_MAIN_POSCTL, PX4_SUB_AUTO_LAND,
    PX4_SUB_AUTO_LOITER, PX4_SUB_AUTO_TAKEOFF,
};
use nalgebra::Vector3;
use serde::Deserialize;

use crate::vehicle::{Setpoint, VehicleState};

/// Flight modes, each reported as a PX4 mode ([`FlightMode::px4_mode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlightMode {
    Manual,
    Position,
    /// AUTO.LOITER: hover where the mode was entered.
    Hold,
    Offboard,
    /// AUTO.TAKEOFF: climb to the takeoff altitude, then Hold.
    Takeoff,
    /// AUTO.LAND: descend at the landing speed, holding the horizontal position.
    Land,
}

impl FlightMode {
    /// The PX4 mode this one is reported as (HEARTBEAT) and asked for by (DO_SET_MODE).
    pub fn px4_mode(self) -> Px4Mode {
        match self {
            Self::Manual => Px4Mode::MANUAL,
            Self::Position => Px4Mode::POSCTL,
            Self::Hold => Px4Mode::AUTO_LOITER,
            Self::Offboard => Px4Mode::OFFBOARD,
            Self::Takeoff => Px4Mode::AUTO_TAKEOFF,
            Self::Land => Px4Mode::AUTO_LAND,
        }
    }

    /// PX4's `custom_mode` word for HEARTBEAT.
    pub fn px4_custom_mode(self) -> u32 {
        self.px4_mode().custom_mode()
    }

    /// The mode a PX4 mode names; `None` for modes this simulator lacks (answer those with
    /// [`CommandResult::Unsupported`]). Manual, Position and Offboard take any sub mode.
    pub fn from_px4_mode(mode: Px4Mode) -> Option<Self> {
        match (mode.main, mode.sub) {
            (PX4_MAIN_MANUAL, _) => Some(Self::Manual),
            (PX4_MAIN_POSCTL, _) => Some(Self::Position),
            (PX4_MAIN_OFFBOARD, _) => Some(Self::Offboard),
            (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER) => Some(Self::Hold),
            (PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF) => Some(Self::Takeoff),
            (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND) => Some(Self::Land),
            _ => None,
        }
    }
}

/// A command from the ground station or the autopilot link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    Arm,
    /// `force` disarms in the air too (MAV_CMD_COMPONENT_ARM_DISARM with param2 = 21196).
    Disarm {
        force: bool,
    },
    /// Takeoff and Land here behave as their own commands.
    SetMode(FlightMode),
    /// Climb to this altitude above the current ground [m]; NaN = the configured default.
    Takeoff {
        altitude_m: f64,
    },
    Land,
}

/// The answer to a command; [`Self::mav_result`] gives the MAV_RESULT value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandResult {
    Accepted,
    /// Valid, but not now (for example Offboard without a setpoint stream).
    TemporarilyRejected,
    /// Refused in the current state or with these parameters (for example disarming in air).
    Denied,
    /// Not implemented by this vehicle (for example an unknown custom mode).
    Unsupported,
    /// Accepted but failed while executing.
    Failed,
}

impl CommandResult {
    /// The MAV_RESULT enum value.
    pub fn mav_result(self) -> u8 {
        match self {
            Self::Accepted => 0,
            Self::TemporarilyRejected => 1,
            Self::Denied => 2,
            Self::Unsupported => 3,
            Self::Failed => 4,
        }
    }
}

/// What to do when offboard setpoints stop (COM_OBL_RC_ACT).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OffboardLossAction {
    /// Hover at the current position.
    #[default]
    Hold,
    Land,
}

/// Mode-machine configuration (`[sim.modes]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModesConfig {
    /// Default takeoff altitude above ground [m] (MIS_TAKEOFF_ALT).
    pub takeoff_altitude_m: f64,
    /// Takeoff is complete within this distance of the target altitude [m].
    pub takeoff_tolerance_m: f64,
    /// Deceleration assumed when choosing where a hold stops [m/s²]: entering Hold at speed
    /// holds the point the vehicle can brake to, not the point it was at (it would overshoot
    /// and come back).
    #[serde(alias = "hold_braking_mps2")]
    pub hold_braking_m_s2: f64,
    /// Landing descent speed [m/s] (MPC_LAND_SPEED).
    #[serde(alias = "land_speed_mps")]
    pub land_speed_m_s: f64,
    /// Offboard setpoints must arrive at least this often to count as a stream [Hz].
    pub offboard_min_rate_hz: f64,
    /// ... for at least this long before Offboard may be entered [s].
    pub offboard_warmup_s: f64,
    /// In Offboard, this long without a setpoint triggers the failsafe [s] (COM_OF_LOSS_T).
    pub offboard_loss_timeout_s: f64,
    pub offboard_loss_action: OffboardLossAction,
    /// Auto-disarm this long after landing [s]; <= 0 disables (COM_DISARM_LAND).
    pub auto_disarm_landed_s: f64,
    /// Auto-disarm this long after arming without taking off [s]; <= 0 disables
    /// (COM_DISARM_PRFLT).
    pub auto_disarm_preflight_s: f64,
}

impl Default for ModesConfig {
    fn default() -> Self {
        Self {
            takeoff_altitude_m: 2.5,
            takeoff_tolerance_m: 0.2,
            hold_braking_m_s2: 2.0,
            land_speed_m_s: 0.7,
            offboard_min_rate_hz: 2.0,
            offboard_warmup_s: 1.0,
            offboard_loss_timeout_s: 1.0,
            offboard_loss_action: OffboardLossAction::Hold,
            auto_disarm_landed_s: 2.0,
            auto_disarm_preflight_s: 10.0,
        }
    }
}

/// Something the state machine did by itself, worth a STATUSTEXT or a log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModeEvent {
    OffboardLost { action: OffboardLossAction },
    TakeoffComplete,
    AutoDisarmed,
}

/// Arming state, flight mode, failsafe and the setpoint the vehicle should fly.
#[derive(Debug, Clone)]
pub struct FlightModes {
    config: ModesConfig,
    mode: FlightMode,
    armed: bool,
    failsafe: bool,
    /// Position and heading held by Manual, Position, Hold and Land (horizontal only).
    hold: (Vector3<f64>, f64),
    takeoff_z: f64,
    offboard_sp: Option<Setpoint>,
    last_offboard_rx: Option<f64>,
    /// Start of the current unbroken run of offboard setpoints.
    stream_since: f64,
    /// When the vehicle last came to rest on the ground while armed.
    landed_since: Option<f64>,
    armed_at: f64,
    airborne_since_arming: bool,
}

impl FlightModes {
    /// Disarmed, in Manual, holding `vehicle`'s position.
    pub fn new(config: ModesConfig, vehicle: &VehicleState) -> Self {
        Self {
            config,
            mode: FlightMode::Manual,
            armed: false,
            failsafe: false,
            hold: (vehicle.pos_enu_m, vehicle.yaw_rad),
            takeoff_z: vehicle.pos_enu_m.z,
            offboard_sp: None,
            last_offboard_rx: None,
            stream_since: 0.0,
            landed_since: None,
            armed_at: 0.0,
            airborne_since_arming: false,
        }
    }

    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    pub fn armed(&self) -> bool {
        self.armed
    }

    /// A failsafe has acted and no operator command has acknowledged it yet.
    pub fn failsafe(&self) -> bool {
        self.failsafe
    }

    /// Setpoints arrive often enough, and have for long enough, to enter Offboard.
    pub fn offboard_stream_live(&self, now: f64) -> bool {
        let max_gap = 1.0 / self.config.offboard_min_rate_hz;
        self.last_offboard_rx.is_some_and(|rx| now - rx <= max_gap)
            && now - self.stream_since >= self.config.offboard_warmup_s
    }

    /// Records an offboard setpoint; invalid ones (see [`Setpoint::is_valid`]) are ignored and
    /// do not keep the stream alive. Returns whether it was taken.
    pub fn offboard_setpoint(&mut self, now: f64, sp: Setpoint) -> bool {
        if !sp.is_valid() {
            return false;
        }
        let max_gap = 1.0 / self.config.offboard_min_rate_hz;
        if self.last_offboard_rx.is_none_or(|rx| now - rx > max_gap) {
            self.stream_since = now;
        }
        self.last_offboard_rx = Some(now);
        self.offboard_sp = Some(sp);
        true
    }

    /// Handles one command against the current vehicle state.
    pub fn command(&mut self, now: f64, cmd: Command, vehicle: &VehicleState) -> CommandResult {
        match cmd {
            Command::Arm => self.arm(now, vehicle),
            Command::Disarm { force } => {
                if !self.armed {
                    CommandResult::Accepted
                } else if vehicle.landed || force {
                    self.disarm();
                    CommandResult::Accepted
                } else {
                    CommandResult::Denied
                }
            }
            Command::SetMode(FlightMode::Takeoff) => {
                self.takeoff(vehicle, self.config.takeoff_altitude_m)
            }
            Command::SetMode(FlightMode::Land) | Command::Land => {
                self.enter(FlightMode::Land, vehicle);
                self.failsafe = false;
                CommandResult::Accepted
            }
            Command::SetMode(FlightMode::Offboard) => {
                if !self.offboard_stream_live(now) {
                    return CommandResult::TemporarilyRejected;
                }
                self.enter(FlightMode::Offboard, vehicle);
                self.failsafe = false;
                CommandResult::Accepted
            }
            Command::SetMode(mode) => {
                self.enter(mode, vehicle);
                self.failsafe = false;
                CommandResult::Accepted
            }
            Command::Takeoff { altitude_m } => {
                let alt = if altitude_m.is_nan() {
                    self.config.takeoff_altitude_m
                } else {
                    altitude_m
                };
                if !(alt.is_finite() && alt > 0.0) {
                    return CommandResult::Denied;
                }
                self.takeoff(vehicle, alt)
            }
        }
    }

    /// Applies the time-driven rules: offboard loss, takeoff completion, auto-disarm.
    pub fn update(&mut self, now: f64, vehicle: &VehicleState) -> Option<ModeEvent> {
        if !self.armed {
            return None;
        }
        if !vehicle.landed {
            self.airborne_since_arming = true;
            self.landed_since = None;
        } else if self.landed_since.is_none() {
            self.landed_since = Some(now);
        }
        if self.mode == FlightMode::Offboard
            && self
                .last_offboard_rx
                .is_none_or(|rx| now - rx > self.config.offboard_loss_timeout_s)
        {
            let action = self.config.offboard_loss_action;
            let mode = match action {
                OffboardLossAction::Hold => FlightMode::Hold,
                OffboardLossAction::Land => FlightMode::Land,
            };
            self.enter(mode, vehicle);
            self.failsafe = true;
            return Some(ModeEvent::OffboardLost { action });
        }
        if self.mode == FlightMode::Takeoff
            && (vehicle.pos_enu_m.z - self.takeoff_z).abs() <= self.config.takeoff_tolerance_m
        {
            self.enter(FlightMode::Hold, vehicle);
            self.hold.0.z = self.takeoff_z;
            return Some(ModeEvent::TakeoffComplete);
        }
        let landed_for = self.landed_since.map_or(0.0, |t| now - t);
        let c = &self.config;
        let after_flight = self.airborne_since_arming
            && c.auto_disarm_landed_s > 0.0
            && landed_for >= c.auto_disarm_landed_s;
        let never_flew = !self.airborne_since_arming
            && c.auto_disarm_preflight_s > 0.0
            && now - self.armed_at >= c.auto_disarm_preflight_s;
        if vehicle.landed && self.mode != FlightMode::Takeoff && (after_flight || never_flew) {
            self.disarm();
            return Some(ModeEvent::AutoDisarmed);
        }
        None
    }

    /// The setpoint the vehicle's controller should track in the current mode.
    pub fn setpoint(&self) -> Setpoint {
        let (pos, yaw) = self.hold;
        match self.mode {
            FlightMode::Manual | FlightMode::Position | FlightMode::Hold => {
                Setpoint::position(pos, yaw)
            }
            FlightMode::Offboard => self.offboard_sp.unwrap_or(Setpoint::position(pos, yaw)),
            FlightMode::Takeoff => {
                Setpoint::position(Vector3::new(pos.x, pos.y, self.takeoff_z), yaw)
            }
            FlightMode::Land => Setpoint {
                pos_enu_m: Vector3::new(pos.x, pos.y, f64::NAN),
                vel_enu_m_s: Vector3::new(f64::NAN, f64::NAN, -self.config.land_speed_m_s),
                ..Setpoint::position(pos, yaw)
            },
        }
    }

    fn arm(&mut self, now: f64, vehicle: &VehicleState) -> CommandResult {
        if self.armed {
            return CommandResult::Accepted;
        }
        if !vehicle.landed || self.failsafe || self.mode == FlightMode::Land {
            return CommandResult::Denied;
        }
        if self.mode == FlightMode::Offboard && !self.offboard_stream_live(now) {
            return CommandResult::TemporarilyRejected;
        }
        self.armed = true;
        self.armed_at = now;
        self.airborne_since_arming = false;
        self.landed_since = Some(now);
        self.hold = (vehicle.pos_enu_m, vehicle.yaw_rad);
        CommandResult::Accepted
    }

    fn disarm(&mut self) {
        self.armed = false;
        self.landed_since = None;
    }

    fn takeoff(&mut self, vehicle: &VehicleState, altitude_m: f64) -> CommandResult {
        if !self.armed {
            return CommandResult::TemporarilyRejected;
        }
        if !vehicle.landed {
            return CommandResult::Denied;
        }
        self.enter(FlightMode::Takeoff, vehicle);
        self.takeoff_z = vehicle.pos_enu_m.z + altitude_m;
        self.failsafe = false;
        CommandResult::Accepted
    }

    fn enter(&mut self, mode: FlightMode, vehicle: &VehicleState) {
        self.mode = mode;
        let v = vehicle.vel_enu_m_s;
        let stopping = v * (v.norm() / (2.0 * self.config.hold_braking_m_s2));
        self.hold = (vehicle.pos_enu_m + stopping, vehicle.yaw_rad);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::{Vehicle, VehicleConfig};

    fn on_ground() -> VehicleState {
        *Vehicle::new(VehicleConfig::default(), Vector3::new(1.0, 2.0, 0.0), 0.3).state()
    }

    fn in_air() -> VehicleState {
        VehicleState {
            pos_enu_m: Vector3::new(1.0, 2.0, 10.0),
            landed: false,
            ..on_ground()
        }
    }

    fn modes() -> FlightModes {
        FlightModes::new(ModesConfig::default(), &on_ground())
    }

    /// Streams setpoints at 10 Hz over [from, to).
    fn stream(m: &mut FlightModes, from: f64, to: f64) {
        let n = ((to - from) / 0.1).round() as usize;
        for k in 0..n {
            let t = from + k as f64 * 0.1;
            assert!(m.offboard_setpoint(t, Setpoint::velocity(Vector3::new(1.0, 0.0, 0.0))));
        }
    }

    #[test]
    fn results_map_to_mav_result_values() {
        let all = [
            CommandResult::Accepted,
            CommandResult::TemporarilyRejected,
            CommandResult::Denied,
            CommandResult::Unsupported,
            CommandResult::Failed,
        ];
        assert_eq!(all.map(CommandResult::mav_result), [0, 1, 2, 3, 4]);
    }

    #[test]
    fn px4_custom_modes_round_trip() {
        use FlightMode::*;
        for m in [Manual, Position, Hold, Offboard, Takeoff, Land] {
            assert_eq!(
                FlightMode::from_px4_mode(Px4Mode::from_custom_mode(m.px4_custom_mode())),
                Some(m)
            );
        }
        assert_eq!(Offboard.px4_custom_mode(), 6 << 16);
        assert_eq!(Hold.px4_custom_mode(), (4 << 16) | (3 << 24));
        // AUTO.MISSION and ACRO are not simulated.
        assert_eq!(
            FlightMode::from_px4_mode(Px4Mode::from_custom_mode((4 << 16) | (4 << 24))),
            None
        );
        assert_eq!(
            FlightMode::from_px4_mode(Px4Mode::from_custom_mode(5 << 16)),
            None
        );
    }

    #[test]
    fn arming_requires_landed() {
        let mut m = modes();
        assert_eq!(
            m.command(0.0, Command::Arm, &in_air()),
            CommandResult::Denied
        );
        assert_eq!(
            m.command(0.0, Command::Arm, &on_ground()),
            CommandResult::Accepted
        );
        assert!(m.armed());
    }

    #[test]
    fn disarming_in_air_requires_force() {
        let mut m = modes();
        m.command(0.0, Command::Arm, &on_ground());
        let no = m.command(1.0, Command::Disarm { force: false }, &in_air());
        assert_eq!(no, CommandResult::Denied);
        let yes = m.command(1.0, Command::Disarm { force: true }, &in_air());
        assert_eq!(yes, CommandResult::Accepted);
        assert!(!m.armed());
    }

    #[test]
    fn offboard_is_refused_without_a_live_stream() {
        let mut m = modes();
        let g = on_ground();
        let off = Command::SetMode(FlightMode::Offboard);
        assert_eq!(m.command(0.0, off, &g), CommandResult::TemporarilyRejected);
        // Too young a stream: 0.5 s of setpoints.
        stream(&mut m, 0.0, 0.5);
        assert_eq!(m.command(0.5, off, &g), CommandResult::TemporarilyRejected);
        // Too slow a stream: 1 Hz for 3 s.
        let mut slow = modes();
        for t in [0.0, 1.0, 2.0, 3.0] {
            slow.offboard_setpoint(t, Setpoint::velocity(Vector3::zeros()));
        }
        assert_eq!(
            slow.command(3.0, off, &g),
            CommandResult::TemporarilyRejected
        );
        // 10 Hz for over a second: accepted.
        stream(&mut m, 0.5, 1.2);
        assert_eq!(m.command(1.2, off, &g), CommandResult::Accepted);
        assert_eq!(m.mode(), FlightMode::Offboard);
    }

    #[test]
    fn invalid_setpoints_do_not_keep_the_stream_alive() {
        let mut m = modes();
        for k in 0..20 {
            assert!(!m.offboard_setpoint(k as f64 * 0.1, Setpoint::none()));
        }
        assert!(!m.offboard_stream_live(2.0));
    }

    #[test]
    fn offboard_loss_switches_to_hold_after_the_timeout_and_blocks_rearming() {
        let mut m = modes();
        stream(&mut m, 0.0, 1.5);
        let g = on_ground();
        assert_eq!(m.command(1.5, Command::Arm, &g), CommandResult::Accepted);
        assert_eq!(
            m.command(1.5, Command::SetMode(FlightMode::Offboard), &g),
            CommandResult::Accepted
        );
        let air = in_air();
        stream(&mut m, 1.5, 5.0);
        assert_eq!(m.update(5.0, &air), None);
        let last_rx = 4.9;
        // Still within COM_OF_LOSS_T = 1 s of the last setpoint.
        assert_eq!(m.update(last_rx + 0.99, &air), None);
        assert_eq!(m.mode(), FlightMode::Offboard);
        let event = m.update(last_rx + 1.01, &air);
        assert_eq!(
            event,
            Some(ModeEvent::OffboardLost {
                action: OffboardLossAction::Hold
            })
        );
        assert_eq!(m.mode(), FlightMode::Hold);
        assert!(m.failsafe());
        // Hold hovers where the failsafe struck (the test vehicle is not moving).
        let sp = m.setpoint();
        assert_eq!((sp.pos_enu_m, sp.yaw_rad), (air.pos_enu_m, air.yaw_rad));
        assert!(sp.vel_enu_m_s.x.is_nan());

        // After landing and disarming, the pending failsafe blocks arming until the operator
        // selects a mode.
        m.command(7.0, Command::Land, &air);
        assert!(
            !m.failsafe(),
            "an operator command acknowledges the failsafe"
        );
        let mut m2 = modes();
        stream(&mut m2, 0.0, 1.5);
        m2.command(1.5, Command::Arm, &g);
        m2.command(1.5, Command::SetMode(FlightMode::Offboard), &g);
        m2.update(5.0, &g);
        assert!(m2.failsafe());
        m2.command(5.0, Command::Disarm { force: false }, &g);
        assert_eq!(m2.command(5.1, Command::Arm, &g), CommandResult::Denied);
        assert_eq!(
            m2.command(5.2, Command::SetMode(FlightMode::Position), &g),
            CommandResult::Accepted
        );
        assert_eq!(m2.command(5.3, Command::Arm, &g), CommandResult::Accepted);
    }

    #[test]
    fn offboard_loss_can_be_configured_to_land() {
        let config = ModesConfig {
            offboard_loss_action: OffboardLossAction::Land,
            ..ModesConfig::default()
        };
        let mut m = FlightModes::new(config, &on_ground());
        stream(&mut m, 0.0, 1.5);
        m.command(1.5, Command::Arm, &on_ground());
        m.command(1.5, Command::SetMode(FlightMode::Offboard), &on_ground());
        let event = m.update(3.0, &in_air());
        assert_eq!(
            event,
            Some(ModeEvent::OffboardLost {
                action: OffboardLossAction::Land
            })
        );
        assert_eq!(m.mode(), FlightMode::Land);
        assert_eq!(m.setpoint().vel_enu_m_s.z, -0.7);
    }

    #[test]
    fn takeoff_needs_arming_climbs_then_holds() {
        let mut m = modes();
        let g = on_ground();
        let cmd = Command::Takeoff {
            altitude_m: f64::NAN,
        };
        assert_eq!(m.command(0.0, cmd, &g), CommandResult::TemporarilyRejected);
        m.command(0.0, Command::Arm, &g);
        let bad = Command::Takeoff { altitude_m: -3.0 };
        assert_eq!(m.command(0.0, bad, &g), CommandResult::Denied);
        assert_eq!(m.command(0.0, cmd, &g), CommandResult::Accepted);
        assert_eq!(m.mode(), FlightMode::Takeoff);
        assert_eq!(m.setpoint().pos_enu_m, Vector3::new(1.0, 2.0, 2.5));
        let climbing = VehicleState {
            pos_enu_m: Vector3::new(1.0, 2.0, 1.0),
            landed: false,
            ..g
        };
        assert_eq!(m.update(1.0, &climbing), None);
        let there = VehicleState {
            pos_enu_m: Vector3::new(1.0, 2.0, 2.45),
            ..climbing
        };
        assert_eq!(m.update(2.0, &there), Some(ModeEvent::TakeoffComplete));
        assert_eq!(m.mode(), FlightMode::Hold);
        assert_eq!(
            m.command(3.0, cmd, &there),
            CommandResult::Denied,
            "already flying"
        );
    }

    #[test]
    fn vehicle_disarms_itself_after_landing() {
        let mut m = modes();
        let g = on_ground();
        m.command(0.0, Command::Arm, &g);
        m.command(0.0, Command::Takeoff { altitude_m: 3.0 }, &g);
        m.update(1.0, &in_air());
        m.command(5.0, Command::Land, &in_air());
        assert_eq!(m.update(20.0, &g), None, "just touched down");
        assert_eq!(m.update(21.9, &g), None);
        assert_eq!(m.update(22.0, &g), Some(ModeEvent::AutoDisarmed));
        assert!(!m.armed());
    }

    #[test]
    fn vehicle_disarms_itself_when_armed_but_never_flown() {
        let mut m = modes();
        let g = on_ground();
        m.command(0.0, Command::Arm, &g);
        assert_eq!(m.update(9.9, &g), None);
        assert_eq!(m.update(10.0, &g), Some(ModeEvent::AutoDisarmed));
    }

    #[test]
    fn land_descends_holding_the_horizontal_position() {
        let mut m = modes();
        m.command(0.0, Command::Arm, &on_ground());
        let air = in_air();
        assert_eq!(
            m.command(1.0, Command::SetMode(FlightMode::Land), &air),
            CommandResult::Accepted
        );
        let sp = m.setpoint();
        assert_eq!((sp.pos_enu_m.x, sp.pos_enu_m.y), (1.0, 2.0));
        assert!(sp.pos_enu_m.z.is_nan());
        assert_eq!(sp.vel_enu_m_s.z, -0.7);
        assert_eq!(
            m.command(1.0, Command::Arm, &on_ground()),
            CommandResult::Accepted,
            "already armed"
        );
    }
}

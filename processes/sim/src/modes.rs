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
//!   `1 / offboard_min_rate_hz` (PX4's 2 Hz proof of life), for the last `offboard_warmup_s` (0
//!   by default, as PX4: a stream that is arriving is enough, so MAVSDK's `offboard.start()`
//!   after half a second of setpoints is accepted). Once in Offboard, no setpoint
//!   for `offboard_loss_timeout_s` (COM_OF_LOSS_T) triggers the configured failsafe action.
//! - Takeoff needs the vehicle armed and landed; it climbs to the altitude and then holds.
//! - Home is where the vehicle armed. Return to launch climbs to `rtl_return_alt_m` above home
//!   if it is lower (RTL_RETURN_ALT), flies home at that height and lands there.
//! - A reposition (DO_REPOSITION) in the air holds at the position it gives (AUTO.LOITER).
//! - The simulator has no sticks: Manual and Position hold the position they were entered at,
//!   like PX4's Position mode with centred sticks.

use mavlink_conventions::modes::{
    Px4Mode, PX4_MAIN_AUTO, PX4_MAIN_MANUAL, PX4_MAIN_OFFBOARD, PX4_MAIN_POSCTL, PX4_SUB_AUTO_LAND,
    PX4_SUB_AUTO_LOITER, PX4_SUB_AUTO_RTL, PX4_SUB_AUTO_TAKEOFF,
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
    /// AUTO.RTL: climb to the return altitude, fly home, land.
    ReturnToLaunch,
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
            Self::ReturnToLaunch => Px4Mode::AUTO_RTL,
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
            (PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL) => Some(Self::ReturnToLaunch),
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
    /// Hold at this position (a NaN component keeps the current one) and heading (NaN: the
    /// current); in the air only.
    Reposition {
        pos_enu_m: Vector3<f64>,
        yaw_rad: f64,
    },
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
    /// ... for at least this long before Offboard may be entered [s] (PX4 asks for none).
    pub offboard_warmup_s: f64,
    /// In Offboard, this long without a setpoint triggers the failsafe [s] (COM_OF_LOSS_T).
    pub offboard_loss_timeout_s: f64,
    pub offboard_loss_action: OffboardLossAction,
    /// Auto-disarm this long after landing [s]; <= 0 disables (COM_DISARM_LAND).
    pub auto_disarm_landed_s: f64,
    /// Auto-disarm this long after arming without taking off [s]; <= 0 disables
    /// (COM_DISARM_PRFLT).
    pub auto_disarm_preflight_s: f64,
    /// Return to launch flies home at least this high above home [m] (RTL_RETURN_ALT).
    pub rtl_return_alt_m: f64,
}

impl Default for ModesConfig {
    fn default() -> Self {
        Self {
            takeoff_altitude_m: 2.5,
            takeoff_tolerance_m: 0.2,
            hold_braking_m_s2: 2.0,
            land_speed_m_s: 0.7,
            offboard_min_rate_hz: 2.0,
            offboard_warmup_s: 0.0,
            offboard_loss_timeout_s: 1.0,
            offboard_loss_action: OffboardLossAction::Hold,
            auto_disarm_landed_s: 2.0,
            auto_disarm_preflight_s: 10.0,
            rtl_return_alt_m: 30.0,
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
    /// Where the vehicle armed: the return-to-launch target.
    home_enu_m: Vector3<f64>,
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
            home_enu_m: vehicle.pos_enu_m,
        }
    }

    pub fn config(&self) -> &ModesConfig {
        &self.config
    }

    /// For parameters set in flight (PARAM_SET); the caller checks the values.
    pub fn config_mut(&mut self) -> &mut ModesConfig {
        &mut self.config
    }

    /// Where the vehicle armed.
    pub fn home_enu_m(&self) -> Vector3<f64> {
        self.home_enu_m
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
            Command::SetMode(FlightMode::ReturnToLaunch) => {
                if !self.armed || vehicle.landed {
                    return CommandResult::Denied;
                }
                self.enter(FlightMode::ReturnToLaunch, vehicle);
                self.failsafe = false;
                // First leg: straight up (or hold the height) to the return altitude.
                let z = self.rtl_z(vehicle);
                self.hold.0.z = z;
                CommandResult::Accepted
            }
            Command::Reposition { pos_enu_m, yaw_rad } => {
                if !self.armed || vehicle.landed {
                    return CommandResult::Denied;
                }
                let here = vehicle.pos_enu_m;
                let target = Vector3::from_fn(|i, _| {
                    if pos_enu_m[i].is_nan() {
                        here[i]
                    } else {
                        pos_enu_m[i]
                    }
                });
                if !target.iter().all(|v| v.is_finite())
                    || !(yaw_rad.is_nan() || yaw_rad.is_finite())
                {
                    return CommandResult::Denied;
                }
                self.enter(FlightMode::Hold, vehicle);
                self.failsafe = false;
                self.hold = (
                    target,
                    if yaw_rad.is_nan() {
                        vehicle.yaw_rad
                    } else {
                        yaw_rad
                    },
                );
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
        if self.mode == FlightMode::ReturnToLaunch {
            let (home, p) = (self.home_enu_m, vehicle.pos_enu_m);
            let z = self.rtl_z(vehicle).max(self.hold.0.z);
            if (p.xy() - home.xy()).norm() <= 1.0 {
                self.enter(FlightMode::Land, vehicle);
                self.hold.0.x = home.x;
                self.hold.0.y = home.y;
            } else if p.z >= z - self.config.takeoff_tolerance_m {
                // High enough: the leg home.
                self.hold.0 = Vector3::new(home.x, home.y, z);
            }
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
            FlightMode::Manual
            | FlightMode::Position
            | FlightMode::Hold
            | FlightMode::ReturnToLaunch => Setpoint::position(pos, yaw),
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
        self.home_enu_m = vehicle.pos_enu_m;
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

    /// The height return to launch flies home at: the current one, or the return altitude
    /// above home when that is higher.
    fn rtl_z(&self, vehicle: &VehicleState) -> f64 {
        vehicle
            .pos_enu_m
            .z
            .max(self.home_enu_m.z + self.config.rtl_return_alt_m)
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
        // A stream that stopped: its last setpoint older than the 2 Hz proof of life.
        stream(&mut m, 0.0, 0.5);
        assert_eq!(m.command(1.1, off, &g), CommandResult::TemporarilyRejected);
        // Too slow a stream: 1 Hz, asked between two setpoints.
        let mut slow = modes();
        for t in [0.0, 1.0, 2.0, 3.0] {
            slow.offboard_setpoint(t, Setpoint::velocity(Vector3::zeros()));
        }
        assert_eq!(
            slow.command(3.6, off, &g),
            CommandResult::TemporarilyRejected
        );
        // Half a second of 10 Hz setpoints, as MAVSDK's examples send before offboard.start():
        // accepted, as PX4 accepts it.
        let mut m = modes();
        stream(&mut m, 0.0, 0.5);
        assert_eq!(m.command(0.5, off, &g), CommandResult::Accepted);
        assert_eq!(m.mode(), FlightMode::Offboard);
    }

    #[test]
    fn a_configured_warm_up_holds_offboard_back_until_the_stream_is_that_old() {
        let mut m = FlightModes::new(
            ModesConfig {
                offboard_warmup_s: 1.0,
                ..ModesConfig::default()
            },
            &on_ground(),
        );
        let (g, off) = (on_ground(), Command::SetMode(FlightMode::Offboard));
        stream(&mut m, 0.0, 0.5);
        assert_eq!(m.command(0.5, off, &g), CommandResult::TemporarilyRejected);
        stream(&mut m, 0.5, 1.2);
        assert_eq!(m.command(1.2, off, &g), CommandResult::Accepted);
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
    fn return_to_launch_climbs_to_the_return_altitude_flies_home_and_lands() {
        let mut m = modes();
        let g = on_ground();
        assert_eq!(m.command(0.0, Command::Arm, &g), CommandResult::Accepted);
        let rtl = Command::SetMode(FlightMode::ReturnToLaunch);
        assert_eq!(
            m.command(0.1, rtl, &g),
            CommandResult::Denied,
            "not on the ground"
        );
        let mut v = VehicleState {
            pos_enu_m: Vector3::new(21.0, 2.0, 5.0),
            ..in_air()
        };
        assert_eq!(m.command(1.0, rtl, &v), CommandResult::Accepted);
        // First straight up, to 30 m above home.
        let sp = m.setpoint().pos_enu_m;
        assert_eq!((sp.x.round(), sp.z), (21.0, 30.0));
        v.pos_enu_m.z = 30.0;
        m.update(2.0, &v);
        let sp = m.setpoint().pos_enu_m;
        assert_eq!(
            (sp.x, sp.y, sp.z),
            (1.0, 2.0, 30.0),
            "then home at that height"
        );
        v.pos_enu_m = Vector3::new(1.2, 2.1, 30.0);
        m.update(3.0, &v);
        assert_eq!(m.mode(), FlightMode::Land);
        assert_eq!(
            m.setpoint().pos_enu_m.xy(),
            Vector3::new(1.0, 2.0, 0.0).xy()
        );
    }

    #[test]
    fn a_reposition_holds_at_its_target_in_the_air_only() {
        let mut m = modes();
        let g = on_ground();
        m.command(0.0, Command::Arm, &g);
        let to = Command::Reposition {
            pos_enu_m: Vector3::new(5.0, f64::NAN, 8.0),
            yaw_rad: f64::NAN,
        };
        assert_eq!(m.command(0.1, to, &g), CommandResult::Denied);
        assert_eq!(m.command(1.0, to, &in_air()), CommandResult::Accepted);
        assert_eq!(m.mode(), FlightMode::Hold);
        // NaN keeps the current coordinate (y = 2 in the air).
        assert_eq!(m.setpoint().pos_enu_m, Vector3::new(5.0, 2.0, 8.0));
        let bad = Command::Reposition {
            pos_enu_m: Vector3::new(f64::INFINITY, 0.0, 8.0),
            yaw_rad: 0.0,
        };
        assert_eq!(m.command(2.0, bad, &in_air()), CommandResult::Denied);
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

//! The simulated world stepped as one: vehicle (with its flight modes), gimbal, actor and the
//! actor's GPS, on one clock.
//!
//! Order within a step: the flight modes apply their time rules and choose the setpoint, the
//! vehicle flies it, the gimbal follows the vehicle's new heading, the actor moves, and the GPS
//! samples the actor. Commands and setpoints arriving between steps take effect at the next.

use nalgebra::Vector3;
use serde::Deserialize;
use world::geodetic::{Geodetic, GeodeticError, LocalFrame};

use crate::actor::{Actor, ActorScript, ScriptError, Terrain};
use crate::gimbal::{Gimbal, GimbalConfig, GimbalSetpoint};
use crate::gps::{Gps, GpsConfig, GpsFix};
use crate::modes::{Command, CommandResult, FlightModes, ModeEvent, ModesConfig};
use crate::vehicle::{Setpoint, Vehicle, VehicleConfig};

/// The whole simulator configuration (`[sim]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Geodetic origin of the local ENU frame (default: PX4 SITL's Zurich home).
    pub origin: Geodetic,
    /// Where the vehicle starts, on the ground below this point [m].
    pub vehicle_start_enu_m: [f64; 2],
    /// Its heading at start [deg], 0 = east, counter-clockwise positive.
    pub vehicle_start_yaw_deg: f64,
    pub vehicle: VehicleConfig,
    pub modes: ModesConfig,
    pub gimbal: GimbalConfig,
    pub gps: GpsConfig,
    pub actor: ActorScript,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            origin: Geodetic {
                lat_deg: 47.397_742,
                lon_deg: 8.545_594,
                alt_m: 488.0,
            },
            vehicle_start_enu_m: [0.0, 0.0],
            vehicle_start_yaw_deg: 0.0,
            vehicle: VehicleConfig::default(),
            modes: ModesConfig::default(),
            gimbal: GimbalConfig::default(),
            gps: GpsConfig::default(),
            actor: ActorScript::default(),
        }
    }
}

/// Why the world could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("sim config: `origin`: {0}")]
    Origin(#[from] GeodeticError),
    #[error("sim config: `actor`: {0}")]
    Actor(#[from] ScriptError),
}

/// What happened during one step that the wiring must forward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepEvents {
    /// A fix of the actor's GPS became due: send it.
    pub gps_fix: Option<GpsFix>,
    /// The flight modes acted on their own (failsafe, takeoff done, auto-disarm).
    pub mode_event: Option<ModeEvent>,
}

/// The simulated world.
pub struct SimState {
    t_s: f64,
    frame: LocalFrame,
    terrain: Box<Terrain>,
    vehicle: Vehicle,
    modes: FlightModes,
    gimbal: Gimbal,
    actor: Actor,
    gps: Gps,
}

impl SimState {
    /// The world at time 0 over `terrain` (ground height at an east, north position).
    pub fn new(config: &SimConfig, terrain: Box<Terrain>) -> Result<Self, SimError> {
        let frame = LocalFrame::new(config.origin)?;
        let [x, y] = config.vehicle_start_enu_m;
        let start = Vector3::new(x, y, terrain(x, y));
        let vehicle = Vehicle::new(
            config.vehicle.clone(),
            start,
            config.vehicle_start_yaw_deg.to_radians(),
        );
        let modes = FlightModes::new(config.modes.clone(), vehicle.state());
        let actor = Actor::new(config.actor.clone(), &*terrain)?;
        Ok(Self {
            t_s: 0.0,
            frame,
            vehicle,
            modes,
            gimbal: Gimbal::new(config.gimbal.clone()),
            actor,
            gps: Gps::new(config.gps.clone(), frame, 0.0),
            terrain,
        })
    }

    /// Advances everything by `dt` seconds (use the physics period, 0.01 s).
    pub fn step(&mut self, dt: f64) -> StepEvents {
        self.t_s += dt;
        let t = self.t_s;
        let mode_event = self.modes.update(t, self.vehicle.state());
        let p = self.vehicle.state().pos_enu_m;
        let ground = (self.terrain)(p.x, p.y);
        self.vehicle
            .step(dt, &self.modes.setpoint(), self.modes.armed(), ground);
        self.gimbal.step(dt, self.vehicle.state().yaw_rad);
        self.actor.step(dt, &*self.terrain);
        let a = self.actor.state();
        let gps_fix = self.gps.poll(t, &a.pos_enu_m, &a.vel_enu_m_s);
        StepEvents {
            gps_fix,
            mode_event,
        }
    }

    /// A command from the link, answered at once.
    pub fn command(&mut self, cmd: Command) -> CommandResult {
        self.modes.command(self.t_s, cmd, self.vehicle.state())
    }

    /// An offboard setpoint from the link; false if it was invalid and ignored.
    pub fn offboard_setpoint(&mut self, sp: Setpoint) -> bool {
        self.modes.offboard_setpoint(self.t_s, sp)
    }

    pub fn gimbal_command(&mut self, sp: &GimbalSetpoint) {
        self.gimbal.command(sp, self.vehicle.state().yaw_rad);
    }

    pub fn t_s(&self) -> f64 {
        self.t_s
    }

    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }

    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    pub fn modes(&self) -> &FlightModes {
        &self.modes
    }

    /// For parameters set in flight (PARAM_SET).
    pub fn modes_mut(&mut self) -> &mut FlightModes {
        &mut self.modes
    }

    /// For parameters set in flight (PARAM_SET).
    pub fn vehicle_mut(&mut self) -> &mut Vehicle {
        &mut self.vehicle
    }

    pub fn gimbal(&self) -> &Gimbal {
        &self.gimbal
    }

    pub fn actor(&self) -> &Actor {
        &self.actor
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modes::FlightMode;

    const DT: f64 = 0.01;

    fn world() -> SimState {
        SimState::new(&SimConfig::default(), Box::new(|_, _| 0.0)).unwrap()
    }

    fn run(w: &mut SimState, seconds: f64, mut each: impl FnMut(&mut SimState, StepEvents)) {
        for _ in 0..(seconds / DT).round() as usize {
            let ev = w.step(DT);
            each(w, ev);
        }
    }

    #[test]
    fn arm_takeoff_offboard_and_failsafe_in_one_flight() {
        let mut w = world();
        assert_eq!(w.command(Command::Arm), CommandResult::Accepted);
        assert_eq!(
            w.command(Command::Takeoff { altitude_m: 5.0 }),
            CommandResult::Accepted
        );
        let mut events = Vec::new();
        run(&mut w, 8.0, |_, ev| events.extend(ev.mode_event));
        assert_eq!(events, [ModeEvent::TakeoffComplete]);
        assert_eq!(w.modes().mode(), FlightMode::Hold);
        assert!((w.vehicle().state().pos_enu_m.z - 5.0).abs() < 0.05);

        // Stream velocity setpoints at 20 Hz, enter Offboard, fly north.
        let north = Setpoint::velocity(Vector3::new(0.0, 2.0, 0.0));
        run(&mut w, 1.5, |w, _| {
            if ((w.t_s() / DT).round() as u64).is_multiple_of(5) {
                w.offboard_setpoint(north);
            }
        });
        assert_eq!(
            w.command(Command::SetMode(FlightMode::Offboard)),
            CommandResult::Accepted
        );
        run(&mut w, 5.0, |w, _| {
            if ((w.t_s() / DT).round() as u64).is_multiple_of(5) {
                w.offboard_setpoint(north);
            }
        });
        assert!((w.vehicle().state().vel_enu_m_s.y - 2.0).abs() < 0.05);

        // The stream stops: 1 s later (COM_OF_LOSS_T) the vehicle brakes and holds near the
        // point of loss.
        let last_sp = w.t_s() - 0.05;
        let mut lost = None;
        run(&mut w, 5.0, |w, ev| {
            if let Some(ModeEvent::OffboardLost { .. }) = ev.mode_event {
                lost = Some((w.t_s(), w.vehicle().state().pos_enu_m));
            }
        });
        let (lost_t, lost_pos) = lost.unwrap();
        assert!(
            (lost_t - last_sp - 1.0).abs() < 0.06,
            "lost after {} s",
            lost_t - last_sp
        );
        assert_eq!(w.modes().mode(), FlightMode::Hold);
        assert!(w.modes().failsafe());
        let s = w.vehicle().state();
        assert!(s.vel_enu_m_s.norm() < 0.1, "{s:?}");
        assert!(
            (s.pos_enu_m - lost_pos).norm() < 1.5,
            "held {:?} vs lost at {lost_pos:?}",
            s.pos_enu_m
        );
    }

    #[test]
    fn actor_gps_fixes_arrive_at_the_configured_rate() {
        let mut w = world();
        let mut fixes = Vec::new();
        run(&mut w, 10.0, |_, ev| fixes.extend(ev.gps_fix));
        assert!((49..=51).contains(&fixes.len()), "{}", fixes.len());
        let truth = w.actor().state().pos_enu_m;
        let last = fixes.last().unwrap();
        assert!((w.frame().to_enu(&last.geodetic) - truth).norm() < 20.0);
        assert!(truth.x > 10.0, "the default actor walks east: {truth:?}");
    }

    #[test]
    fn gimbal_follows_the_vehicle_heading_in_follow_mode() {
        let mut w = world();
        w.gimbal_command(&GimbalSetpoint::angles(
            -0.5,
            0.25,
            crate::gimbal::YawFrame::Vehicle,
        ));
        run(&mut w, 2.0, |_, _| {});
        assert!((w.gimbal().pitch_rad() + 0.5).abs() < 1e-3);
        assert!((w.gimbal().yaw_earth_rad(w.vehicle().state().yaw_rad) - 0.25).abs() < 1e-3);
    }

    #[test]
    fn config_parses_from_toml_with_defaults_and_refuses_unknown_keys() {
        let c: SimConfig = toml::from_str(
            "origin = { lat_deg = 40.0, lon_deg = -3.7, alt_m = 650.0 }\n\
             [vehicle]\nmax_speed_h_m_s = 10.0\n\
             [actor]\nkind = \"bicycle\"\npattern = { type = \"u_turn\", after_s = 20.0 }\n",
        )
        .unwrap();
        assert_eq!(c.vehicle.max_speed_h_m_s, 10.0);
        assert_eq!(c.gps, GpsConfig::default());
        assert!(toml::from_str::<SimConfig>("[gps]\nrate = 5\n").is_err());
        let bad_origin = SimConfig {
            origin: Geodetic {
                lat_deg: 100.0,
                lon_deg: 0.0,
                alt_m: 0.0,
            },
            ..SimConfig::default()
        };
        assert!(matches!(
            SimState::new(&bad_origin, Box::new(|_, _| 0.0)),
            Err(SimError::Origin(_))
        ));
    }

    #[test]
    fn config_written_with_the_old_mps_spelling_loads_as_the_new_one() {
        let new = "[vehicle]\n\
                   max_speed_h_m_s = 9.0\nmax_speed_up_m_s = 2.0\nmax_speed_down_m_s = 1.0\n\
                   max_accel_h_m_s2 = 5.0\nmax_accel_up_m_s2 = 3.0\nmax_accel_down_m_s2 = 2.0\n\
                   [modes]\nhold_braking_m_s2 = 1.5\nland_speed_m_s = 0.5\n\
                   [gps]\nvel_std_m_s = 0.3\n\
                   [actor]\nspeed_m_s = 1.2\npattern = { type = \"straight\" }\n";
        let old = new.replace("_m_s", "_mps");
        let new: SimConfig = toml::from_str(new).unwrap();
        assert_eq!(toml::from_str::<SimConfig>(&old).unwrap(), new);
        assert_eq!(new.vehicle.max_accel_down_m_s2, 2.0);
        assert_eq!(new.actor.speed_m_s, Some(1.2));
    }
}

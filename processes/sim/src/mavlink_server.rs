//! The simulated vehicle's MAVLink interface over UDP, as PX4 presents itself to an offboard
//! computer or a ground station: a PX4 autopilot (system 1, component 1) that is also the
//! gimbal manager, its gimbal device (component 154), and the actor's GPS module as a separate
//! system (42 by default) sending GLOBAL_POSITION_INT at the GPS rate.
//!
//! Frames: the simulator is ENU/FLU with counter-clockwise yaw; the wire is NED/FRD with
//! clockwise yaw. Both changes are 180° rotations, converted here and nowhere else in the sim.
//!
//! Addressing: the server binds one UDP port and answers every peer that has sent to it
//! (PX4's udpin behaviour), and can also send to a fixed `udpout` address from the start,
//! which is what MAVSDK's listening mode (`udpin://0.0.0.0:14540`) expects.
//!
//! Time: [`MavlinkServer::step`] takes the caller's clock in seconds and runs 100 Hz physics up
//! to it; [`MavlinkServer::run`] is that loop against the wall clock.

use std::collections::HashMap;
use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, PI};
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use mavlink::dialects::common::*;
use mavlink::{MavHeader, MavlinkVersion, MessageData};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use tracing::{debug, info};

use crate::actor::Terrain;
use crate::gimbal::{GimbalSetpoint, YawFrame};
use crate::modes::{Command, CommandResult, FlightMode};
use crate::vehicle::Setpoint;
use crate::world::{SimConfig, SimError, SimState};

/// Physics period [s].
const DT: f64 = 0.01;
/// MAV_COMP_ID_GIMBAL.
const GIMBAL_COMPONENT: u8 = 154;
/// MAV_COMP_ID_GPS.
const GPS_COMPONENT: u8 = 220;
/// PX4 1.15.0 release, as AUTOPILOT_VERSION encodes it (major.minor.patch.type).
const PX4_VERSION: u32 = (1 << 24) | (15 << 16) | 255;
/// MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in the air.
const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// Where the server listens and whom it speaks as.
#[derive(Debug, Clone, PartialEq)]
pub struct ServerConfig {
    /// Local UDP address to bind (port 0: any free port, see [`MavlinkServer::local_addr`]).
    pub bind: SocketAddr,
    /// A peer to send to before it has sent anything (MAVSDK listening on its port).
    pub udpout: Option<SocketAddr>,
    pub system_id: u8,
    /// System id of the actor's GPS module.
    pub actor_gps_system_id: u8,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:14580".parse().expect("literal address"),
            udpout: None,
            system_id: 1,
            actor_gps_system_id: 42,
        }
    }
}

/// Counters of what the server received and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerCounters {
    pub rx_messages: u64,
    /// Datagrams with bytes that were not a valid frame of the common dialect.
    pub rx_malformed: u64,
    pub commands: u64,
    pub setpoints_accepted: u64,
    /// Unsupported frame or type mask, or nothing usable commanded.
    pub setpoints_rejected: u64,
    pub gimbal_commands: u64,
    pub tx_messages: u64,
    pub tx_errors: u64,
}

/// A periodic message of the autopilot; SET_MESSAGE_INTERVAL changes its period.
#[derive(Debug, Clone, Copy)]
struct Stream {
    period_s: f64,
    next_s: f64,
}

/// The streams PX4 sends an onboard link, with their default rates [Hz].
const STREAMS: &[(u32, f64)] = &[
    (HEARTBEAT_DATA::ID, 1.0),
    (SYS_STATUS_DATA::ID, 1.0),
    (ATTITUDE_DATA::ID, 30.0),
    (ATTITUDE_QUATERNION_DATA::ID, 30.0),
    (LOCAL_POSITION_NED_DATA::ID, 30.0),
    (GLOBAL_POSITION_INT_DATA::ID, 10.0),
    (HOME_POSITION_DATA::ID, 0.5),
    (EXTENDED_SYS_STATE_DATA::ID, 5.0),
    (GPS_RAW_INT_DATA::ID, 5.0),
    (BATTERY_STATUS_DATA::ID, 1.0),
    (GIMBAL_MANAGER_STATUS_DATA::ID, 1.0),
    (GIMBAL_DEVICE_ATTITUDE_STATUS_DATA::ID, 10.0),
];

/// The simulator's MAVLink server.
pub struct MavlinkServer {
    config: ServerConfig,
    socket: UdpSocket,
    peers: Vec<SocketAddr>,
    sim: SimState,
    takeoff_altitude_m: f64,
    home_enu_m: Vector3<f64>,
    gimbal_limits_rad: [f32; 4],
    /// Caller's clock at the first step: sim time 0.
    t0_s: Option<f64>,
    streams: HashMap<u32, Stream>,
    next_peer_heartbeat_s: f64,
    /// Primary control of the gimbal manager (sysid, compid); (0, 0) = nobody.
    gimbal_primary: (u8, u8),
    sequence: HashMap<(u8, u8), u8>,
    counters: ServerCounters,
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("sim MAVLink server: cannot bind UDP {addr}: {source}")]
    Bind { addr: SocketAddr, source: io::Error },
}

impl MavlinkServer {
    /// Builds the world and binds the socket.
    pub fn new(
        config: ServerConfig,
        sim_config: &SimConfig,
        terrain: Box<Terrain>,
    ) -> Result<Self, ServerError> {
        let sim = SimState::new(sim_config, terrain)?;
        let bind_err = |source| ServerError::Bind {
            addr: config.bind,
            source,
        };
        let socket = UdpSocket::bind(config.bind).map_err(bind_err)?;
        socket.set_nonblocking(true).map_err(bind_err)?;
        let g = &sim_config.gimbal;
        let streams = STREAMS
            .iter()
            .map(|&(id, hz)| {
                (
                    id,
                    Stream {
                        period_s: 1.0 / hz,
                        next_s: 0.0,
                    },
                )
            })
            .collect();
        info!(addr = ?socket.local_addr().ok(), "sim MAVLink server listening");
        Ok(Self {
            home_enu_m: sim.vehicle().state().pos_enu_m,
            takeoff_altitude_m: sim_config.modes.takeoff_altitude_m,
            gimbal_limits_rad: [
                g.pitch_min_deg.to_radians() as f32,
                g.pitch_max_deg.to_radians() as f32,
                g.yaw_min_deg.to_radians() as f32,
                g.yaw_max_deg.to_radians() as f32,
            ],
            config,
            socket,
            peers: Vec::new(),
            sim,
            t0_s: None,
            streams,
            next_peer_heartbeat_s: 0.0,
            gimbal_primary: (0, 0),
            sequence: HashMap::new(),
            counters: ServerCounters::default(),
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    pub fn sim(&self) -> &SimState {
        &self.sim
    }

    pub fn counters(&self) -> ServerCounters {
        self.counters
    }

    /// Handles what arrived, runs physics up to `now_s` (the caller's clock, seconds), and
    /// sends what is due.
    pub fn step(&mut self, now_s: f64) {
        let t0 = *self.t0_s.get_or_insert(now_s);
        self.receive();
        while self.sim.t_s() + DT <= now_s - t0 + 1e-9 {
            let ev = self.sim.step(DT);
            if let Some(fix) = ev.gps_fix {
                self.send_actor_fix(&fix);
            }
            if let Some(e) = ev.mode_event {
                info!(?e, t_s = self.sim.t_s(), "sim mode event");
            }
        }
        self.send_streams();
    }

    /// Steps against the wall clock at the physics rate until `stop` is set.
    pub fn run(&mut self, stop: &AtomicBool) {
        let start = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            self.step(start.elapsed().as_secs_f64());
            let next = Duration::from_secs_f64(self.sim.t_s() + DT);
            if let Some(wait) = next.checked_sub(start.elapsed()) {
                std::thread::sleep(wait.min(Duration::from_millis(5)));
            }
        }
    }

    fn receive(&mut self) {
        let mut buf = [0u8; 2048];
        loop {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(r) => r,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(_) => continue, // ICMP errors from a departed peer
            };
            if !self.peers.contains(&from) && Some(from) != self.config.udpout {
                info!(%from, "new MAVLink peer");
                self.peers.push(from);
            }
            let mut reader = mavlink::MavlinkReader::new(&buf[..n]);
            loop {
                match reader.read_any_message::<MavMessage>() {
                    Ok((header, msg)) => {
                        self.counters.rx_messages += 1;
                        self.handle(&header, &msg);
                    }
                    Err(mavlink::error::MessageReadError::Io(_)) => break,
                    Err(mavlink::error::MessageReadError::Parse(e)) => {
                        self.counters.rx_malformed += 1;
                        debug!(%e, "malformed MAVLink");
                    }
                }
            }
        }
    }

    fn for_us(&self, target_system: u8) -> bool {
        target_system == 0 || target_system == self.config.system_id
    }

    fn handle(&mut self, header: &MavHeader, msg: &MavMessage) {
        match msg {
            MavMessage::COMMAND_LONG(c) if self.for_us(c.target_system) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.param5, c.param6, c.param7,
                ];
                self.command(header, c.command, p);
            }
            MavMessage::COMMAND_INT(c) if self.for_us(c.target_system) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                self.command(header, c.command, p);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) if self.for_us(sp.target_system) => {
                let ok = setpoint_from_local_ned(sp).is_some_and(|s| self.sim.offboard_setpoint(s));
                if ok {
                    self.counters.setpoints_accepted += 1;
                } else {
                    self.counters.setpoints_rejected += 1;
                }
            }
            MavMessage::GIMBAL_MANAGER_SET_PITCHYAW(g) if self.for_us(g.target_system) => {
                let primary = self.gimbal_primary;
                let from = (header.system_id as u8, header.component_id);
                if primary == (0, 0) || primary == from {
                    self.counters.gimbal_commands += 1;
                    self.sim.gimbal_command(&gimbal_setpoint(g));
                }
            }
            MavMessage::PARAM_REQUEST_LIST(_) => {
                for i in 0..self.params().len() {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_REQUEST_READ(r) => {
                let id = r
                    .param_id
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                let index = if r.param_index >= 0 {
                    Some(r.param_index as usize)
                } else {
                    self.params().iter().position(|(name, _)| *name == id)
                };
                if let Some(i) = index.filter(|&i| i < self.params().len()) {
                    self.send_param(i);
                }
            }
            MavMessage::PARAM_SET(s) => {
                // Read-only: answer with the value in force, as PX4 does for a refused set.
                let id = s
                    .param_id
                    .to_str()
                    .unwrap_or("")
                    .trim_end_matches('\0')
                    .to_string();
                if let Some(i) = self.params().iter().position(|(name, _)| *name == id) {
                    self.send_param(i);
                }
            }
            _ => {}
        }
    }

    /// The parameters a client may read: a small, read-only set.
    fn params(&self) -> Vec<(&'static str, f32)> {
        vec![
            ("MIS_TAKEOFF_ALT", self.takeoff_altitude_m as f32),
            ("COM_OF_LOSS_T", 1.0),
            (
                "MPC_XY_VEL_MAX",
                self.sim.vehicle().config().max_speed_h_mps as f32,
            ),
        ]
    }

    fn send_param(&mut self, index: usize) {
        let params = self.params();
        let (name, value) = params[index];
        let msg = MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value: value,
            param_count: params.len() as u16,
            param_index: index as u16,
            param_id: name.into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        });
        self.send_from(self.config.system_id, 1, &msg);
    }

    fn command(&mut self, header: &MavHeader, command: MavCmd, p: [f32; 7]) {
        self.counters.commands += 1;
        let result = match command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let cmd = if p[0] >= 0.5 {
                    Command::Arm
                } else {
                    Command::Disarm {
                        force: p[1] == FORCE_DISARM_MAGIC,
                    }
                };
                self.sim.command(cmd).mav_result()
            }
            MavCmd::MAV_CMD_NAV_TAKEOFF => {
                // param7 is AMSL for PX4; NaN or an implausible value takes MIS_TAKEOFF_ALT.
                let home_amsl = self.sim.frame().origin().alt_m + self.home_enu_m.z;
                let above = p[6] as f64 - home_amsl;
                let altitude_m = if (0.5..500.0).contains(&above) {
                    above
                } else {
                    f64::NAN
                };
                self.sim
                    .command(Command::Takeoff { altitude_m })
                    .mav_result()
            }
            MavCmd::MAV_CMD_NAV_LAND => self.sim.command(Command::Land).mav_result(),
            MavCmd::MAV_CMD_DO_SET_MODE => self.set_mode(p),
            MavCmd::MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE => {
                let claim = |v: f32, own: u8| match v {
                    -2.0 => own, // "myself"
                    v if v >= 0.0 => v as u8,
                    _ => 255, // -1: leave unchanged
                };
                let sys = claim(p[0], header.system_id as u8);
                let comp = claim(p[1], header.component_id);
                if sys != 255 && comp != 255 {
                    self.gimbal_primary = (sys, comp);
                    info!(sys, comp, "gimbal primary control");
                }
                CommandResult::Accepted.mav_result()
            }
            MavCmd::MAV_CMD_REQUEST_MESSAGE => self.request_message(p[0] as u32),
            // Superseded by REQUEST_MESSAGE, still sent by older ground stations.
            #[allow(deprecated)]
            MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => {
                self.request_message(AUTOPILOT_VERSION_DATA::ID)
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_interval(p[0] as u32, p[1]),
            _ => CommandResult::Unsupported.mav_result(),
        };
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result: mav_result(result),
            target_system: header.system_id as u8,
            target_component: header.component_id,
            ..Default::default()
        });
        self.send_from(self.config.system_id, 1, &ack);
    }

    fn set_mode(&mut self, p: [f32; 7]) -> u8 {
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as u32;
        if (p[0] as u32) & custom == 0 {
            return CommandResult::Unsupported.mav_result();
        }
        let custom_mode = ((p[1] as u32 & 0xff) << 16) | ((p[2] as u32 & 0xff) << 24);
        match FlightMode::from_px4_custom_mode(custom_mode) {
            Some(FlightMode::Takeoff) => self
                .sim
                .command(Command::Takeoff {
                    altitude_m: f64::NAN,
                })
                .mav_result(),
            Some(FlightMode::Land) => self.sim.command(Command::Land).mav_result(),
            Some(mode) => self.sim.command(Command::SetMode(mode)).mav_result(),
            None => CommandResult::Unsupported.mav_result(),
        }
    }

    fn request_message(&mut self, id: u32) -> u8 {
        let msg = match id {
            AUTOPILOT_VERSION_DATA::ID => autopilot_version(self.config.system_id),
            GIMBAL_MANAGER_INFORMATION_DATA::ID => self.gimbal_manager_information(),
            id if self.streams.contains_key(&id) => {
                if let Some(s) = self.streams.get_mut(&id) {
                    s.next_s = 0.0; // due now
                }
                return CommandResult::Accepted.mav_result();
            }
            _ => return CommandResult::Unsupported.mav_result(),
        };
        self.send_from(self.config.system_id, 1, &msg);
        CommandResult::Accepted.mav_result()
    }

    fn set_interval(&mut self, id: u32, interval_us: f32) -> u8 {
        let Some(s) = self.streams.get_mut(&id) else {
            return CommandResult::Unsupported.mav_result();
        };
        let default_hz = STREAMS
            .iter()
            .find(|(i, _)| *i == id)
            .map_or(1.0, |(_, hz)| *hz);
        s.period_s = match interval_us {
            v if v < 0.0 => f64::INFINITY, // -1: stop
            0.0 => 1.0 / default_hz,
            v => (v as f64 * 1e-6).max(DT),
        };
        s.next_s = self.sim.t_s();
        CommandResult::Accepted.mav_result()
    }

    fn send_streams(&mut self) {
        let t = self.sim.t_s();
        let mut due = Vec::new();
        for (&id, s) in self.streams.iter_mut() {
            if t >= s.next_s && s.period_s.is_finite() {
                s.next_s = if t - s.next_s > s.period_s {
                    t + s.period_s
                } else {
                    s.next_s + s.period_s
                };
                due.push(id);
            }
        }
        due.sort_unstable(); // HEARTBEAT (id 0) first
        for id in due {
            self.send_stream(id);
        }
        if t >= self.next_peer_heartbeat_s {
            self.next_peer_heartbeat_s = t + 1.0;
            let gimbal = heartbeat(
                MavType::MAV_TYPE_GIMBAL,
                MavAutopilot::MAV_AUTOPILOT_INVALID,
                MavModeFlag::empty(),
                0,
            );
            self.send_from(self.config.system_id, GIMBAL_COMPONENT, &gimbal);
            let gps = heartbeat(
                MavType::MAV_TYPE_GENERIC,
                MavAutopilot::MAV_AUTOPILOT_INVALID,
                MavModeFlag::empty(),
                0,
            );
            self.send_from(self.config.actor_gps_system_id, GPS_COMPONENT, &gps);
        }
    }

    fn send_stream(&mut self, id: u32) {
        let s = *self.sim.vehicle().state();
        let t_ms = (self.sim.t_s() * 1000.0) as u32;
        let sys = self.config.system_id;
        let modes = self.sim.modes();
        let armed = modes.armed();
        let mode = modes.mode();
        let pos_ned = enu_to_ned(&s.pos_enu_m);
        let vel_ned = enu_to_ned(&s.vel_enu_mps);
        let geo = self.sim.frame().to_geodetic(&s.pos_enu_m);
        let (from_comp, msg) = match id {
            HEARTBEAT_DATA::ID => {
                let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
                    | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
                if armed {
                    base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
                }
                let mut hb = heartbeat(
                    MavType::MAV_TYPE_QUADROTOR,
                    MavAutopilot::MAV_AUTOPILOT_PX4,
                    base,
                    mode.px4_custom_mode(),
                );
                if let MavMessage::HEARTBEAT(h) = &mut hb {
                    h.system_status = if armed {
                        MavState::MAV_STATE_ACTIVE
                    } else {
                        MavState::MAV_STATE_STANDBY
                    };
                }
                (1, hb)
            }
            SYS_STATUS_DATA::ID => {
                use MavSysStatusSensor as S;
                let sensors = S::MAV_SYS_STATUS_SENSOR_3D_GYRO
                    | S::MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | S::MAV_SYS_STATUS_SENSOR_3D_MAG
                    | S::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                    | S::MAV_SYS_STATUS_SENSOR_GPS
                    | S::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                    | S::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
                    | S::MAV_SYS_STATUS_SENSOR_YAW_POSITION
                    | S::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
                    | S::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
                    | S::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                    | S::MAV_SYS_STATUS_AHRS
                    | S::MAV_SYS_STATUS_SENSOR_BATTERY
                    | S::MAV_SYS_STATUS_PREARM_CHECK;
                (
                    1,
                    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                        onboard_control_sensors_present: sensors,
                        onboard_control_sensors_enabled: sensors,
                        onboard_control_sensors_health: sensors,
                        load: 300,
                        voltage_battery: 16_000,
                        current_battery: -1,
                        battery_remaining: 80,
                        ..Default::default()
                    }),
                )
            }
            ATTITUDE_DATA::ID => {
                let (roll, pitch, yaw) = q_ned_frd(&s.attitude).euler_angles();
                (
                    1,
                    MavMessage::ATTITUDE(ATTITUDE_DATA {
                        time_boot_ms: t_ms,
                        roll: roll as f32,
                        pitch: pitch as f32,
                        yaw: yaw as f32,
                        yawspeed: -s.yaw_rate_radps as f32,
                        ..Default::default()
                    }),
                )
            }
            ATTITUDE_QUATERNION_DATA::ID => {
                let q = q_ned_frd(&s.attitude);
                (
                    1,
                    MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
                        time_boot_ms: t_ms,
                        q1: q.w as f32,
                        q2: q.i as f32,
                        q3: q.j as f32,
                        q4: q.k as f32,
                        yawspeed: -s.yaw_rate_radps as f32,
                        ..Default::default()
                    }),
                )
            }
            LOCAL_POSITION_NED_DATA::ID => (
                1,
                MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: t_ms,
                    x: pos_ned[0],
                    y: pos_ned[1],
                    z: pos_ned[2],
                    vx: vel_ned[0],
                    vy: vel_ned[1],
                    vz: vel_ned[2],
                }),
            ),
            GLOBAL_POSITION_INT_DATA::ID => {
                let yaw_ned = wrap_2pi(FRAC_PI_2 - s.yaw_rad);
                (
                    1,
                    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                        time_boot_ms: t_ms,
                        lat: (geo.lat_deg * 1e7).round() as i32,
                        lon: (geo.lon_deg * 1e7).round() as i32,
                        alt: (geo.alt_m * 1e3).round() as i32,
                        relative_alt: ((s.pos_enu_m.z - self.home_enu_m.z) * 1e3).round() as i32,
                        vx: (vel_ned[0] * 100.0).round() as i16,
                        vy: (vel_ned[1] * 100.0).round() as i16,
                        vz: (vel_ned[2] * 100.0).round() as i16,
                        hdg: (yaw_ned.to_degrees() * 100.0).round() as u16 % 36000,
                    }),
                )
            }
            HOME_POSITION_DATA::ID => {
                let home = self.sim.frame().to_geodetic(&self.home_enu_m);
                let h = enu_to_ned(&self.home_enu_m);
                (
                    1,
                    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
                        latitude: (home.lat_deg * 1e7).round() as i32,
                        longitude: (home.lon_deg * 1e7).round() as i32,
                        altitude: (home.alt_m * 1e3).round() as i32,
                        x: h[0],
                        y: h[1],
                        z: h[2],
                        q: [1.0, 0.0, 0.0, 0.0],
                        ..Default::default()
                    }),
                )
            }
            EXTENDED_SYS_STATE_DATA::ID => {
                let landed_state = match (s.landed, mode) {
                    (true, _) => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
                    (false, FlightMode::Takeoff) => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
                    (false, FlightMode::Land) => MavLandedState::MAV_LANDED_STATE_LANDING,
                    (false, _) => MavLandedState::MAV_LANDED_STATE_IN_AIR,
                };
                (
                    1,
                    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                        landed_state,
                    }),
                )
            }
            GPS_RAW_INT_DATA::ID => {
                let speed = s.vel_enu_mps.xy().norm();
                let cog = wrap_2pi(s.vel_enu_mps.x.atan2(s.vel_enu_mps.y));
                (
                    1,
                    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
                        time_usec: (self.sim.t_s() * 1e6) as u64,
                        lat: (geo.lat_deg * 1e7).round() as i32,
                        lon: (geo.lon_deg * 1e7).round() as i32,
                        alt: (geo.alt_m * 1e3).round() as i32,
                        eph: 80,
                        epv: 120,
                        vel: (speed * 100.0).round() as u16,
                        cog: (cog.to_degrees() * 100.0).round() as u16 % 36000,
                        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                        satellites_visible: 14,
                        ..Default::default()
                    }),
                )
            }
            BATTERY_STATUS_DATA::ID => {
                let mut voltages = [u16::MAX; 10];
                voltages[..4].fill(4_000);
                (
                    1,
                    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
                        current_consumed: -1,
                        energy_consumed: -1,
                        temperature: i16::MAX,
                        voltages,
                        current_battery: -1,
                        id: 0,
                        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
                        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
                        battery_remaining: 80,
                        ..Default::default()
                    }),
                )
            }
            GIMBAL_MANAGER_STATUS_DATA::ID => (
                1,
                MavMessage::GIMBAL_MANAGER_STATUS(GIMBAL_MANAGER_STATUS_DATA {
                    time_boot_ms: t_ms,
                    flags: GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_ROLL_LOCK
                        | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_PITCH_LOCK,
                    gimbal_device_id: GIMBAL_COMPONENT,
                    primary_control_sysid: self.gimbal_primary.0,
                    primary_control_compid: self.gimbal_primary.1,
                    ..Default::default()
                }),
            ),
            GIMBAL_DEVICE_ATTITUDE_STATUS_DATA::ID => {
                let q = q_ned_frd(&self.sim.gimbal().camera_attitude(s.yaw_rad));
                (
                    GIMBAL_COMPONENT,
                    MavMessage::GIMBAL_DEVICE_ATTITUDE_STATUS(GIMBAL_DEVICE_ATTITUDE_STATUS_DATA {
                        time_boot_ms: t_ms,
                        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
                        angular_velocity_x: f32::NAN,
                        angular_velocity_y: f32::NAN,
                        angular_velocity_z: f32::NAN,
                        flags: GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_ROLL_LOCK
                            | GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_PITCH_LOCK
                            | GimbalDeviceFlags::GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME,
                        delta_yaw: -self.sim.gimbal().yaw_relative_rad() as f32,
                        delta_yaw_velocity: f32::NAN,
                        ..Default::default()
                    }),
                )
            }
            _ => return,
        };
        self.send_from(sys, from_comp, &msg);
    }

    fn gimbal_manager_information(&self) -> MavMessage {
        use GimbalManagerCapFlags as C;
        let [pitch_min, pitch_max, yaw_min, yaw_max] = self.gimbal_limits_rad;
        MavMessage::GIMBAL_MANAGER_INFORMATION(GIMBAL_MANAGER_INFORMATION_DATA {
            time_boot_ms: (self.sim.t_s() * 1000.0) as u32,
            cap_flags: C::GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_AXIS
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_PITCH_LOCK
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_AXIS
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_FOLLOW
                | C::GIMBAL_MANAGER_CAP_FLAGS_HAS_YAW_LOCK,
            roll_min: 0.0,
            roll_max: 0.0,
            pitch_min,
            pitch_max,
            yaw_min,
            yaw_max,
            gimbal_device_id: GIMBAL_COMPONENT,
        })
    }

    fn send_actor_fix(&mut self, fix: &crate::gps::GpsFix) {
        let v = enu_to_ned(&fix.vel_enu_mps);
        let msg = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: (fix.t_s * 1000.0) as u32,
            lat: (fix.geodetic.lat_deg * 1e7).round() as i32,
            lon: (fix.geodetic.lon_deg * 1e7).round() as i32,
            alt: (fix.geodetic.alt_m * 1e3).round() as i32,
            relative_alt: 0,
            vx: (v[0] * 100.0).round() as i16,
            vy: (v[1] * 100.0).round() as i16,
            vz: (v[2] * 100.0).round() as i16,
            hdg: u16::MAX,
        });
        self.send_from(self.config.actor_gps_system_id, GPS_COMPONENT, &msg);
    }

    fn send_from(&mut self, system_id: u8, component_id: u8, msg: &MavMessage) {
        let seq = self.sequence.entry((system_id, component_id)).or_insert(0);
        let header = MavHeader {
            system_id: system_id as u32,
            component_id,
            sequence: *seq,
        };
        *seq = seq.wrapping_add(1);
        let mut buf = Vec::with_capacity(280);
        if mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, msg).is_err() {
            self.counters.tx_errors += 1;
            return;
        }
        for peer in self.peers.iter().chain(self.config.udpout.iter()) {
            match self.socket.send_to(&buf, peer) {
                Ok(_) => self.counters.tx_messages += 1,
                Err(_) => self.counters.tx_errors += 1,
            }
        }
    }
}

fn heartbeat(
    mavtype: MavType,
    autopilot: MavAutopilot,
    base_mode: MavModeFlag,
    custom_mode: u32,
) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype,
        autopilot,
        base_mode,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn autopilot_version(system_id: u8) -> MavMessage {
    use MavProtocolCapability as C;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: C::MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | C::MAV_PROTOCOL_CAPABILITY_COMPONENT_IMPLEMENTS_GIMBAL_MANAGER,
        uid: 0xC1AE_0000_0000_0000 | system_id as u64,
        flight_sw_version: PX4_VERSION,
        ..Default::default()
    })
}

/// `CommandResult::mav_result()`'s number as the enum.
fn mav_result(code: u8) -> MavResult {
    match code {
        0 => MavResult::MAV_RESULT_ACCEPTED,
        1 => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        2 => MavResult::MAV_RESULT_DENIED,
        3 => MavResult::MAV_RESULT_UNSUPPORTED,
        _ => MavResult::MAV_RESULT_FAILED,
    }
}

fn wrap_2pi(a: f64) -> f64 {
    a.rem_euclid(2.0 * PI)
}

fn enu_to_ned(v: &Vector3<f64>) -> [f32; 3] {
    [v.y as f32, v.x as f32, -v.z as f32]
}

/// Body FLU -> ENU attitude as MAVLink's body FRD -> NED.
fn q_ned_frd(q_enu_flu: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let ned_enu =
        UnitQuaternion::new_unchecked(Quaternion::new(0.0, FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0));
    let flu_frd = UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0));
    ned_enu * q_enu_flu * flu_frd
}

/// SET_POSITION_TARGET_LOCAL_NED in the local NED frame -> an ENU setpoint, NaN where the type
/// mask says "ignore". Other frames, force setpoints and nothing usable: `None`.
fn setpoint_from_local_ned(sp: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Option<Setpoint> {
    use PositionTargetTypemask as M;
    if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED
        || sp.type_mask.contains(M::POSITION_TARGET_TYPEMASK_FORCE_SET)
    {
        return None;
    }
    let m = sp.type_mask;
    let pick = |v: f32, ignore: M| {
        if m.contains(ignore) {
            f64::NAN
        } else {
            v as f64
        }
    };
    // NED (north, east, down) -> ENU (east, north, up), axis by axis with its own bit.
    let ned = |n: (f32, M), e: (f32, M), d: (f32, M)| {
        Vector3::new(pick(e.0, e.1), pick(n.0, n.1), -pick(d.0, d.1))
    };
    let setpoint = Setpoint {
        pos_enu_m: ned(
            (sp.x, M::POSITION_TARGET_TYPEMASK_X_IGNORE),
            (sp.y, M::POSITION_TARGET_TYPEMASK_Y_IGNORE),
            (sp.z, M::POSITION_TARGET_TYPEMASK_Z_IGNORE),
        ),
        vel_enu_mps: ned(
            (sp.vx, M::POSITION_TARGET_TYPEMASK_VX_IGNORE),
            (sp.vy, M::POSITION_TARGET_TYPEMASK_VY_IGNORE),
            (sp.vz, M::POSITION_TARGET_TYPEMASK_VZ_IGNORE),
        ),
        acc_enu_mps2: ned(
            (sp.afx, M::POSITION_TARGET_TYPEMASK_AX_IGNORE),
            (sp.afy, M::POSITION_TARGET_TYPEMASK_AY_IGNORE),
            (sp.afz, M::POSITION_TARGET_TYPEMASK_AZ_IGNORE),
        ),
        yaw_rad: FRAC_PI_2 - pick(sp.yaw, M::POSITION_TARGET_TYPEMASK_YAW_IGNORE),
        yaw_rate_radps: -pick(sp.yaw_rate, M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE),
    };
    setpoint.is_valid().then_some(setpoint)
}

/// GIMBAL_MANAGER_SET_PITCHYAW -> the sim gimbal's setpoint. MAVLink yaw is clockwise
/// positive, relative to the vehicle or (YAW_LOCK / YAW_IN_EARTH_FRAME) to north; the sim's is
/// counter-clockwise, relative to the vehicle or to east.
fn gimbal_setpoint(g: &GIMBAL_MANAGER_SET_PITCHYAW_DATA) -> GimbalSetpoint {
    let earth = g.flags.intersects(
        GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_LOCK
            | GimbalManagerFlags::GIMBAL_MANAGER_FLAGS_YAW_IN_EARTH_FRAME,
    );
    let yaw = g.yaw as f64;
    GimbalSetpoint {
        pitch_rad: g.pitch as f64,
        yaw_rad: if earth { FRAC_PI_2 - yaw } else { -yaw },
        pitch_rate_radps: g.pitch_rate as f64,
        yaw_rate_radps: -(g.yaw_rate as f64),
        yaw_frame: if earth {
            YawFrame::Earth
        } else {
            YawFrame::Vehicle
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_ned_setpoints_become_enu_honouring_the_type_mask() {
        use PositionTargetTypemask as M;
        let sp = SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: 1.0,
            y: 2.0,
            z: -3.0,
            vx: 0.5,
            vy: f32::NAN,
            yaw: 0.0,
            type_mask: M::POSITION_TARGET_TYPEMASK_VY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_VZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AX_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AY_IGNORE
                | M::POSITION_TARGET_TYPEMASK_AZ_IGNORE
                | M::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        let s = setpoint_from_local_ned(&sp).unwrap();
        assert_eq!(s.pos_enu_m, Vector3::new(2.0, 1.0, 3.0));
        assert_eq!(s.vel_enu_mps.y, 0.5, "NED vx is ENU north");
        assert!(s.vel_enu_mps.x.is_nan() && s.vel_enu_mps.z.is_nan());
        assert!(s.acc_enu_mps2.iter().all(|a| a.is_nan()));
        assert!((s.yaw_rad - FRAC_PI_2).abs() < 1e-12, "NED yaw 0 = north");
        assert!(s.yaw_rate_radps.is_nan());
        let body = SET_POSITION_TARGET_LOCAL_NED_DATA {
            coordinate_frame: MavFrame::MAV_FRAME_BODY_FRD,
            ..sp
        };
        assert!(
            setpoint_from_local_ned(&body).is_none(),
            "other frames are refused"
        );
    }

    #[test]
    fn attitude_goes_out_as_frd_to_ned() {
        // Facing north in ENU (yaw +90°) is NED yaw 0; level stays level.
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let (r, p, y) = q_ned_frd(&q).euler_angles();
        assert!(
            r.abs() < 1e-9 && p.abs() < 1e-9 && y.abs() < 1e-9,
            "{r} {p} {y}"
        );
        // Nose up in FLU (negative rotation about y-left) is positive NED pitch.
        let up = UnitQuaternion::from_euler_angles(0.0, -0.2, 0.0);
        assert!((q_ned_frd(&up).euler_angles().1 - 0.2).abs() < 1e-9);
    }

    #[test]
    fn gimbal_yaw_turns_from_clockwise_to_counter_clockwise() {
        let g = GIMBAL_MANAGER_SET_PITCHYAW_DATA {
            pitch: f32::NAN,
            yaw: f32::NAN,
            pitch_rate: 0.1,
            yaw_rate: 0.3,
            ..Default::default()
        };
        let s = gimbal_setpoint(&g);
        assert_eq!(s.yaw_frame, YawFrame::Vehicle);
        assert!(
            (s.yaw_rate_radps + 0.3).abs() < 1e-6,
            "right = clockwise = negative ENU"
        );
        assert!((s.pitch_rate_radps - 0.1).abs() < 1e-6);
        assert!(s.pitch_rad.is_nan() && s.yaw_rad.is_nan());
    }
}

//! The simulated vehicle's MAVLink interface over UDP, as PX4 presents itself to an offboard
//! computer or a ground station: a PX4 autopilot (system 1, component 1) that is also the
//! gimbal manager, its gimbal device (component 154), and the actor's GPS module as a separate
//! system (42 by default) sending GLOBAL_POSITION_INT at the GPS rate.
//!
//! The parts, each in its own module:
//! - `peers`: the UDP socket and the peers it answers (udpin, plus an optional udpout).
//! - `streams`: the stream table, (message, rate, builder) rows, and its schedule;
//!   `telemetry` builds those messages from the sim state.
//! - `commands` and `param_protocol`: COMMAND_LONG/INT with their ACKs (modes, arming, gimbal
//!   control, message rates), the read-only parameters.
//! - `setpoints`: SET_POSITION_TARGET_LOCAL_NED and GIMBAL_MANAGER_SET_PITCHYAW decoded.
//!
//! Frames: the simulator is ENU/FLU with counter-clockwise yaw; the wire is NED/FRD with
//! clockwise yaw; the conversions are the ones the autopilot link uses (`mavlink_conventions`).
//!
//! Time: [`MavlinkServer::step`] takes the caller's clock in seconds and runs 100 Hz physics up
//! to it; [`MavlinkServer::run`] is that loop against the wall clock.

mod commands;
mod param_protocol;
mod peers;
mod setpoints;
mod streams;
mod telemetry;

use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use mavlink::dialects::common::*;
use mavlink::{MavHeader, Message};
use mavlink_conventions::ids::{COMP_GIMBAL, COMP_GPS};
use mavlink_conventions::signing::{self, timestamp_now, SecretKey, Signer, Verdict, Verifier};
use nalgebra::Vector3;
use tracing::{debug, info};

use crate::actor::Terrain;
use crate::world::{SimConfig, SimError, SimState};
use peers::UdpPeers;
use setpoints::{gimbal_setpoint, setpoint_from_local_ned};
use streams::StreamSchedule;
use telemetry::{actor_fix, peer_heartbeat, StreamSource};

/// Physics period [s].
const DT: f64 = 0.01;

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
    pub signing: ServerSigning,
}

/// The server's signing keys.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ServerSigning {
    /// The flight controller's key: signs the vehicle's and the gimbal's messages, checks the
    /// link's.
    pub vehicle: Option<SecretKey>,
    /// The actor's GPS module's key: signs its fixes.
    pub actor: Option<SecretKey>,
    /// Refuse unsigned frames from the link.
    pub require: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:14580".parse().expect("literal address"),
            udpout: None,
            system_id: 1,
            actor_gps_system_id: 42,
            signing: ServerSigning::default(),
        }
    }
}

/// Counters of what the server received and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerCounters {
    pub rx_messages: u64,
    /// Datagrams with bytes that were not a valid frame of the common dialect.
    pub rx_malformed: u64,
    /// Frames refused for their signature: unsigned (where required), bad, replayed, stale.
    pub rx_signing_refused: u64,
    pub commands: u64,
    pub setpoints_accepted: u64,
    /// Unsupported frame or type mask, or nothing usable commanded.
    pub setpoints_rejected: u64,
    pub gimbal_commands: u64,
    pub tx_messages: u64,
    pub tx_errors: u64,
}

/// The simulator's MAVLink server.
pub struct MavlinkServer {
    config: ServerConfig,
    peers: UdpPeers,
    sim: SimState,
    home_enu_m: Vector3<f64>,
    gimbal_limits_rad: [f32; 4],
    /// Caller's clock at the first step: sim time 0.
    t0_s: Option<f64>,
    streams: StreamSchedule,
    /// Primary control of the gimbal manager (sysid, compid); (0, 0) = nobody.
    gimbal_primary: (u8, u8),
    /// Receive-side and command counters; the send side's are the peers'.
    counters: ServerCounters,
    /// Checks the link's signatures (the flight controller's key).
    verifier: Option<Verifier>,
    /// What the last frame refused for its signature was.
    last_refusal: Option<Verdict>,
    /// The last setpoint accepted, as received (for checks of what the vehicle was told).
    last_setpoint: shared_types::SetpointSeen,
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
        let mut peers =
            UdpPeers::bind(config.bind, config.udpout).map_err(|source| ServerError::Bind {
                addr: config.bind,
                source,
            })?;
        let floor = timestamp_now();
        if let Some(k) = &config.signing.vehicle {
            peers.sign_as(config.system_id, Signer::new(k.clone(), 0, floor));
        }
        if let Some(k) = &config.signing.actor {
            peers.sign_as(config.actor_gps_system_id, Signer::new(k.clone(), 0, floor));
        }
        let verifier = config.signing.vehicle.clone().map(Verifier::new);
        let g = &sim_config.gimbal;
        info!(addr = ?peers.local_addr().ok(), "sim MAVLink server listening");
        Ok(Self {
            home_enu_m: sim.vehicle().state().pos_enu_m,
            gimbal_limits_rad: [
                g.pitch_min_deg.to_radians() as f32,
                g.pitch_max_deg.to_radians() as f32,
                g.yaw_min_deg.to_radians() as f32,
                g.yaw_max_deg.to_radians() as f32,
            ],
            config,
            peers,
            sim,
            t0_s: None,
            streams: StreamSchedule::default(),
            gimbal_primary: (0, 0),
            counters: ServerCounters::default(),
            verifier,
            last_refusal: None,
            last_setpoint: shared_types::SetpointSeen::default(),
        })
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.peers.local_addr()
    }

    pub fn sim(&self) -> &SimState {
        &self.sim
    }

    /// The last position setpoint accepted, with its arrival time and the sender's clock.
    pub fn last_setpoint(&self) -> shared_types::SetpointSeen {
        self.last_setpoint
    }

    /// What the last frame refused for its signature was (unsigned, or why its signature was
    /// refused); `None` before the first refusal.
    pub fn last_refusal(&self) -> Option<Verdict> {
        self.last_refusal
    }

    pub fn counters(&self) -> ServerCounters {
        ServerCounters {
            tx_messages: self.peers.tx_messages,
            tx_errors: self.peers.tx_errors,
            ..self.counters
        }
    }

    /// Handles what arrived, runs physics up to `now_s` (the caller's clock, seconds), and
    /// sends what is due.
    pub fn step(&mut self, now_s: f64) {
        let t0 = *self.t0_s.get_or_insert(now_s);
        self.receive();
        while self.sim.t_s() + DT <= now_s - t0 + 1e-9 {
            let ev = self.sim.step(DT);
            if let Some(fix) = ev.gps_fix {
                let msg = actor_fix(&fix);
                self.peers
                    .send(self.config.actor_gps_system_id, COMP_GPS, &msg);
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

    /// Every datagram waiting, message by message, in the order they came.
    fn receive(&mut self) {
        let mut buf = [0u8; 2048];
        while let Some(n) = self.peers.recv(&mut buf) {
            let now_ts = timestamp_now();
            let mut frames = 0;
            for raw in signing::frames::<MavMessage>(&buf[..n]) {
                frames += 1;
                let verdict = self
                    .verifier
                    .as_mut()
                    .map_or(Verdict::Unsigned, |v| v.check(&raw, now_ts));
                let refused = match verdict {
                    Verdict::Signed => false,
                    Verdict::Unsigned => self.config.signing.require,
                    Verdict::Refused(_) => true,
                };
                if refused {
                    // Counted; the process logs the refusals, rate-limited.
                    self.counters.rx_signing_refused += 1;
                    self.last_refusal = Some(verdict);
                    continue;
                }
                match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
                    Ok(msg) => {
                        self.counters.rx_messages += 1;
                        let header = MavHeader {
                            system_id: raw.system_id(),
                            component_id: raw.component_id(),
                            sequence: raw.sequence(),
                        };
                        self.handle(&header, &msg);
                    }
                    Err(e) => {
                        self.counters.rx_malformed += 1;
                        debug!(%e, "malformed MAVLink");
                    }
                }
            }
            if frames == 0 {
                self.counters.rx_malformed += 1;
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
            MavMessage::COMMAND_INT(c)
                if self.for_us(c.target_system) && c.command == MavCmd::MAV_CMD_DO_REPOSITION =>
            {
                // Latitude and longitude as integers (1e-7 degrees): exact, unlike a float.
                self.counters.commands += 1;
                let deg = |v: i32| {
                    if v == i32::MAX {
                        f64::NAN
                    } else {
                        v as f64 * 1e-7
                    }
                };
                #[allow(deprecated)] // the _INT frame is still sent by older clients
                let relative = matches!(
                    c.frame,
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
                        | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
                );
                let home_amsl = self.sim.frame().origin().alt_m + self.home_enu_m.z;
                let alt = c.z as f64 + if relative { home_amsl } else { 0.0 };
                let result = self.reposition(c.param1, c.param4, deg(c.x), deg(c.y), alt);
                self.ack(header, c.command, result);
            }
            MavMessage::COMMAND_INT(c) if self.for_us(c.target_system) => {
                let p = [
                    c.param1, c.param2, c.param3, c.param4, c.x as f32, c.y as f32, c.z,
                ];
                self.command(header, c.command, p);
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) if self.for_us(sp.target_system) => {
                let decoded = setpoint_from_local_ned(sp);
                let ok = decoded.is_some_and(|s| self.sim.offboard_setpoint(s));
                if let (true, Some(s)) = (ok, decoded) {
                    self.counters.setpoints_accepted += 1;
                    self.last_setpoint = shared_types::SetpointSeen {
                        count: self.counters.setpoints_accepted,
                        rx_ns: shared_types::monotonic_ns(),
                        time_boot_ms: sp.time_boot_ms,
                        _pad: 0,
                        pos_enu_m: s.pos_enu_m.into(),
                        vel_enu_m_s: s.vel_enu_m_s.into(),
                    };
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
            other => self.param_protocol(header, other),
        }
    }

    /// The streams due now (HEARTBEAT first), then the other components' heartbeats.
    fn send_streams(&mut self) {
        let t = self.sim.t_s();
        let source = StreamSource {
            sim: &self.sim,
            home_enu_m: self.home_enu_m,
            gimbal_primary: self.gimbal_primary,
        };
        let due: Vec<_> = self
            .streams
            .due(t)
            .into_iter()
            .map(|row| (row.build)(&source))
            .collect();
        for (component, msg) in due {
            self.peers.send(self.config.system_id, component, &msg);
        }
        if self.streams.peer_heartbeats_due(t) {
            let gimbal = peer_heartbeat(MavType::MAV_TYPE_GIMBAL);
            self.peers.send(self.config.system_id, COMP_GIMBAL, &gimbal);
            let gps = peer_heartbeat(MavType::MAV_TYPE_GENERIC);
            self.peers
                .send(self.config.actor_gps_system_id, COMP_GPS, &gps);
        }
    }
}

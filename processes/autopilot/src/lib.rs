//! The autopilot link: CinePilot's trajectories and gimbal commands to a PX4 (OFFBOARD) or
//! ArduPilot (GUIDED) flight controller over MAVLink, and the vehicle's state and the actor's
//! GPS fixes back to the bus.
//!
//! [`AutopilotLink::open`] + [`AutopilotLink::tick`] is all `main.rs` needs; the protocol
//! itself is [`session::Session`], testable on an explicit clock. The MAVLink conventions
//! (frames, mode numbers, type masks) are shared with the simulator in `mavlink_conventions`. See
//! the README for the rules (hold when the trajectory runs out, stream before asking for
//! offboard).

pub mod actor_gate;
pub mod gate;
pub mod gcs;
pub mod gimbal;
pub mod link;
pub mod offboard;
pub mod params;
pub mod peer_clock;
pub mod session;
pub mod setpoint;
pub mod telemetry;
pub mod transport;
pub mod waits;

pub use link::{AutopilotLink, LinkError, TransportCounters};
pub use params::{AutopilotKind, AutopilotParams, ParamsError, SigningParams};
pub use session::{LinkCounters, LinkOutput, Session};

/// The process's params check, through the one trait every process uses.
impl rt_config::Params for AutopilotParams {
    fn validate(&self) -> Result<(), rt_config::ParamError> {
        AutopilotParams::validate(self).map_err(|e| rt_config::ParamError::new(e.key, e.reason))
    }
}

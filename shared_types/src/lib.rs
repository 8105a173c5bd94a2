//! The messages that cross CinePilot's process boundaries.
//!
//! Read this crate like a datasheet: one module per topic family, one flat `#[repr(C)]` struct per
//! topic, units and frames in field names (`pos_enu_m`, `t_origin_ns`). Every message starts with a
//! [`Stamp`]: a sequence number and the monotonic time of the *measurement it derives from*, so that
//! each receiver can record end-to-end latency, not only its own compute time. A type's
//! iceoryx2 type name carries a version (`cinepilot.VehicleState.v2`): changing a layout means a
//! new version, and a process built against the old one refuses to connect instead of
//! misreading memory.
//!
//! Receivers call [`Message::validate`] on everything they take off the bus; a message with NaN
//! or absurd values is dropped and counted by the harness, never acted on.
//!
//! Where to look:
//! - [`topics`]: the one topic table ([`for_each_topic!`]): every topic's name, message type,
//!   service, queue and history. Which process publishes or reads a topic is not here but in
//!   the system configuration's declared graph (`rt_config::graph`, `cinepilot graph`).
//! - [`flight`]: actor fixes and forecasts, vehicle state, shots, trajectories, sim truth.
//! - [`vision`]: detections, the track, the gimbal command, the forecast actor in view.
//! - [`mapping`]: range-sensor scans and the mapper's distance-field blocks.
//! - [`frame`]: the camera frame's header (the pixels travel as a slice behind it).
//! - [`stats`]: every stage's latency summary.
//! - [`time`] and [`validate`]: the [`Stamp`], the monotonic clock, and the checks receivers run.

pub mod fields;
pub mod flight;
pub mod frame;
pub mod mapping;
mod message;
pub mod stats;
pub mod time;
pub mod topics;
pub mod validate;
pub mod vision;

pub use flight::*;
pub use frame::*;
pub use mapping::*;
pub use stats::*;
pub use time::{monotonic_ns, Stamp};
pub use topics::{TopicSpec, ALL_TOPICS};
pub use validate::{Invalid, Message, Topic};
pub use vision::*;

/// For [`message!`]'s expansion (its `ZeroCopySend` impl), so that users need no iceoryx2 import.
#[doc(hidden)]
pub use iceoryx2::prelude::ZeroCopySend as __ZeroCopySend;

/// Longest trajectory or forecast a message can carry (the default horizon uses 101 points).
pub const MAX_HORIZON_POINTS: usize = 128;

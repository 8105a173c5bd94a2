//! CinePilot's record of the bus, and the bus shown live in Foxglove.
//!
//! - [`json`]: every message as one JSON object with only its valid slots, and back (errors
//!   name the field), walking the field tables `shared_types::message!` generates; shared by
//!   `cinepilot echo --json`, the MCAP raw channels, replay and the bridge.
//! - [`channels`] and [`views`]: the Foxglove channels of a recording: a raw JSON channel per
//!   topic, the camera as JPEG, boxes as image annotations, plans and states as 3-D scene
//!   entities; log time = the message's capture time.
//! - [`tap`]: the bus side (subscribers and publishers of any topic, the wait loop).
//! - [`relay`]: the bus relayed to an MCAP file (`cinepilot record`, `cinepilot sim`) and/or
//!   the live bridge ([`bridge`]: `cinepilot view`, `cinepilot sim --view`).
//! - [`replay`]: an MCAP file's raw channels published again with their recorded timing.
//!
//! Everything read from a file or a client is untrusted: it is decoded, validated and counted
//! when refused, never published invalid, never a panic.

pub mod bridge;
pub mod channels;
pub mod json;
pub mod relay;
pub mod replay;
pub mod tap;
pub mod views;

pub use channels::ViewOptions;
pub use relay::{parse_topics, Relay, Summary};
pub use shared_types::fields::FieldError;

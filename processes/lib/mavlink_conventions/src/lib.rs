//! The MAVLink conventions of CinePilot's link, written once for both of its ends: the autopilot
//! link (`cinepilot-autopilot`, the onboard computer) and the simulated flight controller
//! (`cinepilot-sim`'s MAVLink server). Each end used to keep its own copy; with one copy the two
//! cannot drift apart, and each rule has one place where it is tested.
//!
//! Inside CinePilot: ENU (x east, y north, z up), body FLU, yaw 0 = east, counter-clockwise
//! positive, CLOCK_MONOTONIC nanoseconds. On the wire: NED (x north, y east, z down), body FRD,
//! yaw 0 = north, clockwise positive, scaled integers (1e-7 deg, mm, cm/s, cdeg) and
//! `time_boot_ms`. Everything here is a pure function or a constant (no I/O, no clock) but
//! `keyfile`, which reads and writes signing keys and timestamps, and
//! `signing::timestamp_now`, the signing clock.
//!
//! - [`frames`]: vectors, attitudes, yaw angles and rates, headings.
//! - [`modes`]: PX4 `custom_mode` main/sub modes, ArduPilot Copter mode numbers.
//! - [`masks`]: SET_POSITION_TARGET_LOCAL_NED type masks.
//! - [`ids`]: component ids and magic command parameters.
//! - [`fields`]: scaled-integer and time fields.
//! - [`signing`]: MAVLink 2 signing and verification, refusals by reason; frames in a datagram.
//! - [`keyfile`]: signing keys (checked: private, 32 bytes) and persisted timestamps.

pub mod fields;
pub mod frames;
pub mod ids;
pub mod keyfile;
pub mod masks;
pub mod modes;
pub mod signing;

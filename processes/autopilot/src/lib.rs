//! The autopilot link (MAVLink).

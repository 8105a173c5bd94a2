//! The tracker + gimbal PD (under construction).

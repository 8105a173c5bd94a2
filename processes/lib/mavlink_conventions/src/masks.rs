//! SET_POSITION_TARGET_LOCAL_NED type masks the link sends (a set bit = "ignore this field").
//!
//! As plain bits: the autopilot link speaks the ardupilotmega dialect and the simulator the
//! common one, and each dialect has its own `PositionTargetTypemask` type with the same bits
//! (`from_bits_retain` gives either).

use mavlink::dialects::common::PositionTargetTypemask as Mask;

/// Trajectory setpoints: position, velocity, acceleration and yaw used, yaw rate ignored
/// (0x0800 = 2048).
///
/// PX4 offboard tracks all three with its position controller (velocity and acceleration as
/// feed-forward). ArduPilot Copter GUIDED (4.1 and later) accepts the same combination and is
/// given it too.
pub const TRAJECTORY: u16 = Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE.bits();

/// Hold setpoints: position with a zero velocity and yaw; acceleration and yaw rate ignored
/// (0x09C0 = 2496, accepted by PX4 and ArduPilot GUIDED alike).
pub const HOLD: u16 = Mask::POSITION_TARGET_TYPEMASK_AX_IGNORE
    .union(Mask::POSITION_TARGET_TYPEMASK_AY_IGNORE)
    .union(Mask::POSITION_TARGET_TYPEMASK_AZ_IGNORE)
    .union(Mask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)
    .bits();

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_use_position_velocity_acceleration_and_yaw() {
        assert_eq!(TRAJECTORY, 0x0800);
        assert_eq!(HOLD, 2496);
        let hold = Mask::from_bits_retain(HOLD);
        assert!(!hold.contains(Mask::POSITION_TARGET_TYPEMASK_VX_IGNORE));
        assert!(!hold.contains(Mask::POSITION_TARGET_TYPEMASK_YAW_IGNORE));
        assert!(hold.contains(Mask::POSITION_TARGET_TYPEMASK_AX_IGNORE));
    }
}

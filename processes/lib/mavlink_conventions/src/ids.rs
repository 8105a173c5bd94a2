//! Component ids and magic command parameters both ends of the link rely on.

use mavlink::dialects::common::MavComponent;

/// MAV_COMP_ID_AUTOPILOT1: the flight controller, and on PX4 and ArduPilot also the gimbal
/// manager.
pub const COMP_AUTOPILOT: u8 = MavComponent::MAV_COMP_ID_AUTOPILOT1 as u8;
/// MAV_COMP_ID_ONBOARD_COMPUTER: the autopilot link.
pub const COMP_ONBOARD_COMPUTER: u8 = MavComponent::MAV_COMP_ID_ONBOARD_COMPUTER as u8;
/// MAV_COMP_ID_GIMBAL: the gimbal device.
pub const COMP_GIMBAL: u8 = MavComponent::MAV_COMP_ID_GIMBAL as u8;
/// MAV_COMP_ID_GPS: the actor's GPS module.
pub const COMP_GPS: u8 = MavComponent::MAV_COMP_ID_GPS as u8;

/// MAV_CMD_COMPONENT_ARM_DISARM param2 that forces a disarm in the air.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn component_ids_are_the_standard_numbers() {
        assert_eq!(
            [COMP_AUTOPILOT, COMP_ONBOARD_COMPUTER, COMP_GIMBAL, COMP_GPS],
            [1, 191, 154, 220]
        );
    }
}

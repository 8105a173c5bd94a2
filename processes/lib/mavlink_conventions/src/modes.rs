//! Flight-mode numbers: PX4's `custom_mode` word (main mode in bits 16..24, sub mode in bits
//! 24..32, as `px4_custom_mode.h` packs it) and ArduPilot Copter's mode numbers, as HEARTBEAT
//! reports them and MAV_CMD_DO_SET_MODE asks for them.

use mavlink::dialects::common::MavModeFlag;

/// PX4 main mode MANUAL.
pub const PX4_MAIN_MANUAL: u8 = 1;
/// PX4 main mode POSCTL (position control).
pub const PX4_MAIN_POSCTL: u8 = 3;
/// PX4 main mode AUTO; its sub modes below.
pub const PX4_MAIN_AUTO: u8 = 4;
/// PX4 main mode OFFBOARD: the companion computer's setpoints are flown.
pub const PX4_MAIN_OFFBOARD: u8 = 6;
/// PX4 AUTO sub mode TAKEOFF.
pub const PX4_SUB_AUTO_TAKEOFF: u8 = 2;
/// PX4 AUTO sub mode LOITER (PX4's Hold).
pub const PX4_SUB_AUTO_LOITER: u8 = 3;
/// PX4 AUTO sub mode RTL (return to launch).
pub const PX4_SUB_AUTO_RTL: u8 = 5;
/// PX4 AUTO sub mode LAND.
pub const PX4_SUB_AUTO_LAND: u8 = 6;

/// ArduPilot Copter mode GUIDED: the companion computer's setpoints are flown.
pub const ARDUPILOT_COPTER_GUIDED: u32 = 4;

/// MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, as DO_SET_MODE's param1 carries it: the other params
/// are the autopilot's own mode numbers.
pub const CUSTOM_MODE_ENABLED: f32 = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;

/// A PX4 mode as its (main, sub) pair; sub is 0 outside AUTO.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Px4Mode {
    pub main: u8,
    pub sub: u8,
}

impl Px4Mode {
    pub const MANUAL: Self = Self::main(PX4_MAIN_MANUAL);
    pub const POSCTL: Self = Self::main(PX4_MAIN_POSCTL);
    pub const OFFBOARD: Self = Self::main(PX4_MAIN_OFFBOARD);
    pub const AUTO_TAKEOFF: Self = Self::auto(PX4_SUB_AUTO_TAKEOFF);
    pub const AUTO_LOITER: Self = Self::auto(PX4_SUB_AUTO_LOITER);
    pub const AUTO_LAND: Self = Self::auto(PX4_SUB_AUTO_LAND);
    pub const AUTO_RTL: Self = Self::auto(PX4_SUB_AUTO_RTL);

    const fn main(main: u8) -> Self {
        Self { main, sub: 0 }
    }

    const fn auto(sub: u8) -> Self {
        Self {
            main: PX4_MAIN_AUTO,
            sub,
        }
    }

    /// The HEARTBEAT `custom_mode` word.
    pub const fn custom_mode(self) -> u32 {
        ((self.main as u32) << 16) | ((self.sub as u32) << 24)
    }

    /// The (main, sub) pair of a HEARTBEAT `custom_mode` word.
    pub const fn from_custom_mode(custom_mode: u32) -> Self {
        Self {
            main: ((custom_mode >> 16) & 0xff) as u8,
            sub: (custom_mode >> 24) as u8,
        }
    }

    /// MAV_CMD_DO_SET_MODE's (param1, param2, param3) asking for this mode.
    pub fn set_mode_params(self) -> [f32; 3] {
        [CUSTOM_MODE_ENABLED, self.main as f32, self.sub as f32]
    }

    /// The mode a MAV_CMD_DO_SET_MODE's (param1, param2, param3) asks for; `None` without the
    /// custom-mode flag in param1 (a MAV_MODE request, which PX4 does not take this way).
    pub fn from_set_mode_params(p: [f32; 3]) -> Option<Self> {
        if (p[0] as u32) & (CUSTOM_MODE_ENABLED as u32) == 0 {
            return None;
        }
        Some(Self {
            main: (p[1] as u32 & 0xff) as u8,
            sub: (p[2] as u32 & 0xff) as u8,
        })
    }
}

/// MAV_CMD_DO_SET_MODE's (param1, param2, param3) asking ArduPilot for `mode`.
pub fn ardupilot_set_mode_params(mode: u32) -> [f32; 3] {
    [CUSTOM_MODE_ENABLED, mode as f32, 0.0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn px4_offboard_and_hold_have_their_known_numbers() {
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 6 << 16);
        assert_eq!(Px4Mode::AUTO_LOITER.custom_mode(), (4 << 16) | (3 << 24));
        assert_eq!(Px4Mode::AUTO_TAKEOFF.custom_mode(), 0x0204_0000);
        assert_eq!(
            Px4Mode::from_custom_mode((4 << 16) | (3 << 24)),
            Px4Mode::AUTO_LOITER
        );
    }

    #[test]
    fn px4_modes_round_trip_through_heartbeat_and_set_mode() {
        let all = [
            Px4Mode::MANUAL,
            Px4Mode::POSCTL,
            Px4Mode::OFFBOARD,
            Px4Mode::AUTO_TAKEOFF,
            Px4Mode::AUTO_LOITER,
            Px4Mode::AUTO_LAND,
        ];
        for m in all {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), m);
            assert_eq!(Px4Mode::from_set_mode_params(m.set_mode_params()), Some(m));
        }
        assert_eq!(Px4Mode::OFFBOARD.set_mode_params(), [1.0, 6.0, 0.0]);
    }

    #[test]
    fn set_mode_without_the_custom_flag_names_no_px4_mode() {
        assert_eq!(Px4Mode::from_set_mode_params([0.0, 6.0, 0.0]), None);
        // The flag may come with others (MAV_MODE_FLAG_SAFETY_ARMED | CUSTOM = 129).
        assert_eq!(
            Px4Mode::from_set_mode_params([129.0, 6.0, 0.0]),
            Some(Px4Mode::OFFBOARD)
        );
    }

    #[test]
    fn ardupilot_guided_is_custom_mode_four() {
        assert_eq!(ARDUPILOT_COPTER_GUIDED, 4);
        assert_eq!(
            ardupilot_set_mode_params(ARDUPILOT_COPTER_GUIDED),
            [1.0, 4.0, 0.0]
        );
    }
}

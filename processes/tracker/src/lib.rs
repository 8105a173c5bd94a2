//! The tracker and the gimbal's PD loop.
//!
//! [`track::TargetTracker`] follows one actor with KCF on every frame, confirmed, corrected and
//! re-acquired from the detector's boxes; [`pd::GimbalPd`] turns the screen error of its box
//! (box centre - the shot's desired position) into gimbal rates; [`search::Search`] steers it
//! around the forecast while the track is lost. Free of IPC: `main.rs` wires
//! them to `frames`, `detections` and `shot`, and publishes `track` and `gimbal_cmd`.

pub mod params;
pub mod pd;
pub mod search;
pub mod track;

pub use params::TrackerParams;
pub use pd::{GimbalPd, PdParams, Rates};
pub use search::{Search, SearchParams};
pub use track::{Cue, Target, TargetTracker, TrackState};

use shared_types::track_status;

/// The gimbal command for a track state: PD rates while the box is measured, hold otherwise
/// (lost, or a KCF failure holding the last box). Returns (yaw, pitch, hold).
pub fn gimbal_command(pd: &mut GimbalPd, state: &TrackState, t_ns: u64) -> (f32, f32, bool) {
    if state.status == track_status::LOST || !state.measured {
        if state.status == track_status::LOST {
            pd.reset();
        }
        return (0.0, 0.0, true);
    }
    pd.command(state.err_x, state.err_y, t_ns)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::BoxPx;

    fn state(status: u8, measured: bool) -> TrackState {
        TrackState {
            status,
            bbox: BoxPx {
                x: 400.0,
                y: 300.0,
                w: 40.0,
                h: 80.0,
            },
            err_x: 0.2,
            err_y: 0.2,
            measured,
        }
    }

    #[test]
    fn gimbal_holds_when_the_track_is_lost_or_its_box_is_not_measured() {
        let mut pd = GimbalPd::new(PdParams::default());
        assert_eq!(
            gimbal_command(&mut pd, &state(track_status::LOST, false), 0),
            (0.0, 0.0, true)
        );
        assert_eq!(
            gimbal_command(&mut pd, &state(track_status::COASTING, false), 1),
            (0.0, 0.0, true)
        );
        let (yaw, pitch, hold) = gimbal_command(&mut pd, &state(track_status::TRACKING, true), 2);
        assert!(
            !hold && yaw > 0.0 && pitch < 0.0,
            "right and below: yaw right, pitch down"
        );
        let nan = TrackState {
            err_x: f64::NAN,
            ..state(track_status::TRACKING, true)
        };
        assert_eq!(gimbal_command(&mut pd, &nan, 3), (0.0, 0.0, true));
    }
}

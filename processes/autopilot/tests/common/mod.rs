//! Shared by the link's tests against real peers (pymavlink's fake PX4, the simulator's MAVLink
//! server): the trajectory message the planner would publish, built around one point.

use shared_types::{Stamp, Trajectory, MAX_HORIZON_POINTS};

/// A 10 s trajectory (101 points 0.1 s apart) from `t_start_ns` holding ENU `pos_enu_m` at rest,
/// yawed `yaw_enu_rad`; a test reshapes the points it needs from it.
pub fn hold_trajectory(
    pos_enu_m: [f64; 3],
    yaw_enu_rad: f64,
    t_start_ns: u64,
    seq: u64,
) -> Trajectory {
    Trajectory {
        stamp: Stamp {
            seq,
            t_origin_ns: t_start_ns,
            t_publish_ns: t_start_ns,
        },
        t_start_ns,
        dt_s: 0.1,
        n: 101,
        hold: 0,
        _pad: [0; 3],
        pos_enu_m: [pos_enu_m; MAX_HORIZON_POINTS],
        vel_enu_m_s: [[0.0; 3]; MAX_HORIZON_POINTS],
        acc_enu_m_s2: [[0.0; 3]; MAX_HORIZON_POINTS],
        yaw_enu_rad: [yaw_enu_rad; MAX_HORIZON_POINTS],
    }
}

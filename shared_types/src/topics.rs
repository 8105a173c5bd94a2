//! Every topic of the bus, in one table: its short name, its message type, its iceoryx2 service
//! name and the queue settings every port of the service must agree on.
//!
//! iceoryx2 refuses to open a service whose settings differ from the ones it was created with, so
//! the settings live here, next to the name, and both sides of a topic read them from one place.
//! [`for_each_topic!`] hands the table to a macro, so the constants below, [`ALL_TOPICS`], each
//! message type's [`crate::Topic`] impl and the harness's run-time subscriber (`cinepilot echo`,
//! the probe) are all generated from the same rows: adding a topic is adding one row.

/// A topic: its iceoryx2 service name and its queueing contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    /// The short name used in configs and on the command line (`vehicle_state`).
    pub name: &'static str,
    /// The iceoryx2 service name (`cinepilot/vehicle_state`).
    pub service: &'static str,
    /// The largest receive queue a subscriber may ask for; latest-value inputs use 1.
    pub max_queue: usize,
    /// Samples a late subscriber receives on connecting (1 for state-like topics: a planner that
    /// restarts gets the current shot at once).
    pub history: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    /// Published by every process's loop (latency summaries), so it is never declared as an
    /// output in the system configuration.
    pub implicit: bool,
}

/// The topic table. `for_each_topic!(m)` expands to `m! { rows }`, one row per topic:
///
/// `CONST: name, Type, max_queue, history, max_publishers, max_subscribers, implicit; "doc"`
///
/// The first two rows carry slices with a user header (pixels behind a [`crate::FrameHeader`],
/// depth behind a [`crate::DepthFrameHeader`]), so they name the header type; every other row
/// names a [`crate::Message`] type. Macros that handle slices apart match these two rows first.
#[macro_export]
macro_rules! for_each_topic {
    ($m:ident) => {
        $m! {
            FRAMES: frames, FrameHeader, 2, 0, 2, 8, false;
                "Camera images (slices of pixels with a `FrameHeader`), 30 Hz.";
            DEPTH_FRAMES: depth_frames, DepthFrameHeader, 2, 0, 2, 8, false;
                "Depth images of a depth camera on the drone (slices of 16-bit depth with a `DepthFrameHeader`: intrinsics, depth unit, mount), for the mapper.";
            DETECTIONS: detections, Detections, 4, 0, 2, 8, false;
                "Detector boxes for one frame.";
            TRACK: track, Track, 4, 0, 2, 8, false;
                "The tracker's current box.";
            GIMBAL_CMD: gimbal_cmd, GimbalCmd, 4, 0, 2, 8, false;
                "Gimbal rate command from the tracker's PD loop.";
            ACTOR_FIX: actor_fix, ActorFix, 8, 0, 2, 8, false;
                "A GPS fix of the actor, as received from its module.";
            ACTOR_FORECAST: actor_forecast, ActorForecast, 2, 1, 2, 8, false;
                "The forecaster's prediction of the actor over the horizon.";
            VEHICLE_STATE: vehicle_state, VehicleState, 8, 1, 2, 8, false;
                "The drone's state from the flight controller, ENU.";
            SHOT: shot, Shot, 2, 1, 2, 8, false;
                "The shot to film (changes rarely; history so that a restarted planner gets it at once).";
            SHOT_REQUEST: shot_request, ShotRequest, 4, 0, 4, 8, false;
                "An operator's shot request (`cinepilot shot`, the Foxglove bridge), for the director to check and put on `shot`.";
            TRAJECTORY: trajectory, Trajectory, 2, 1, 2, 8, false;
                "The planner's trajectory for the drone.";
            GIMBAL_STATE: gimbal_state, GimbalState, 16, 1, 2, 8, false;
                "The camera's attitude from the gimbal, earth frame (for vision localisation).";
            ACTOR_SIGHTING: actor_sighting, ActorSighting, 8, 0, 2, 8, false;
                "The actor located from the camera alone (tracker box, gimbal, drone pose), with a covariance.";
            ACTOR_IN_VIEW: actor_in_view, ActorInView, 4, 0, 2, 8, false;
                "Where the forecast puts the actor in each frame (the tracker searches there when it loses the track).";
            POINT_SCAN: point_scan, PointScan, 4, 0, 2, 8, false;
                "One sweep of the drone's range sensor (returns and see-through beams), world frame, for the mapper.";
            MAP_UPDATE: map_update, MapUpdate, 16, 0, 2, 8, false;
                "Blocks of the mapper's collision and sight distance fields, for the planner to write into its map.";
            SIM_TRUTH: sim_truth, SimTruth, 4, 1, 2, 8, false;
                "The simulator's ground truth (drone pose, gimbal, actor) for the simulated camera and scoring.";
            STATS: stats, StageStats, 64, 0, 32, 8, true;
                "Once-a-second latency summaries from every process.";
        }
    };
}

macro_rules! define_topics {
    ($($c:ident: $name:ident, $ty:ident, $q:expr, $h:expr, $p:expr, $s:expr, $imp:expr; $doc:literal;)*) => {
        $(
            #[doc = $doc]
            pub const $c: TopicSpec = TopicSpec {
                name: stringify!($name),
                service: concat!("cinepilot/", stringify!($name)),
                max_queue: $q,
                history: $h,
                max_publishers: $p,
                max_subscribers: $s,
                implicit: $imp,
            };
            impl $crate::Topic for $crate::$ty {
                const TOPIC: TopicSpec = $c;
            }
        )*
        /// Every topic, in the table's order, for `cinepilot echo`, `cinepilot graph` and config
        /// validation.
        pub const ALL_TOPICS: &[TopicSpec] = &[$($c),*];
    };
}

for_each_topic!(define_topics);

/// The topic with this short name.
pub fn by_name(name: &str) -> Option<TopicSpec> {
    ALL_TOPICS.iter().copied().find(|t| t.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Message, Topic};

    #[test]
    fn every_topic_has_a_unique_name_and_a_service_under_cinepilot() {
        for (i, t) in ALL_TOPICS.iter().enumerate() {
            assert_eq!(t.service, format!("cinepilot/{}", t.name));
            assert!(
                ALL_TOPICS[i + 1..].iter().all(|u| u.name != t.name),
                "{}",
                t.name
            );
            assert_eq!(by_name(t.name), Some(*t));
        }
    }

    #[test]
    fn message_types_know_their_topic_from_the_table() {
        assert_eq!(<crate::Shot as Topic>::TOPIC.name, "shot");
        assert_eq!(<crate::Trajectory as Message>::zeroed().stamp().seq, 0);
        assert_eq!(<crate::FrameHeader as Topic>::TOPIC, FRAMES);
        assert_eq!(<crate::DepthFrameHeader as Topic>::TOPIC, DEPTH_FRAMES);
        let implicit: Vec<&str> = ALL_TOPICS
            .iter()
            .filter(|t| t.implicit)
            .map(|t| t.name)
            .collect();
        assert_eq!(implicit, ["stats"]);
    }
}

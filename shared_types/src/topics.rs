//! Service names and the queue settings every port of a service must agree on.
//!
//! iceoryx2 refuses to open a service whose settings differ from the ones it was created with, so
//! the settings live here, next to the name, and both sides of a topic read them from one place.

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
}

const fn topic(
    name: &'static str,
    service: &'static str,
    max_queue: usize,
    history: usize,
) -> TopicSpec {
    TopicSpec {
        name,
        service,
        max_queue,
        history,
        max_publishers: 2,
        max_subscribers: 8,
    }
}

/// Camera images (slices of pixels with a [`crate::FrameHeader`]), 30 Hz.
pub const FRAMES: TopicSpec = topic("frames", "cinepilot/frames", 2, 0);
/// Detector boxes for one frame.
pub const DETECTIONS: TopicSpec = topic("detections", "cinepilot/detections", 4, 0);
/// The tracker's current box.
pub const TRACK: TopicSpec = topic("track", "cinepilot/track", 4, 0);
/// Gimbal rate command from the tracker's PD loop.
pub const GIMBAL_CMD: TopicSpec = topic("gimbal_cmd", "cinepilot/gimbal_cmd", 4, 0);
/// A GPS fix of the actor, as received from its module.
pub const ACTOR_FIX: TopicSpec = topic("actor_fix", "cinepilot/actor_fix", 8, 0);
/// The forecaster's prediction of the actor over the horizon.
pub const ACTOR_FORECAST: TopicSpec = topic("actor_forecast", "cinepilot/actor_forecast", 2, 1);
/// The drone's state from the flight controller, ENU.
pub const VEHICLE_STATE: TopicSpec = topic("vehicle_state", "cinepilot/vehicle_state", 8, 1);
/// The shot to film (changes rarely; history so that a restarted planner gets it at once).
pub const SHOT: TopicSpec = topic("shot", "cinepilot/shot", 2, 1);
/// The planner's trajectory for the drone.
pub const TRAJECTORY: TopicSpec = topic("trajectory", "cinepilot/trajectory", 2, 1);
/// The simulator's ground truth (drone pose, gimbal, actor) for the simulated camera and scoring.
pub const SIM_TRUTH: TopicSpec = topic("sim_truth", "cinepilot/sim_truth", 4, 1);
/// Once-a-second latency summaries from every process.
pub const STATS: TopicSpec = TopicSpec {
    name: "stats",
    service: "cinepilot/stats",
    max_queue: 64,
    history: 0,
    max_publishers: 32,
    max_subscribers: 8,
};

/// Every topic, for `cinepilot echo` and config validation.
pub const ALL_TOPICS: &[TopicSpec] = &[
    FRAMES,
    DETECTIONS,
    TRACK,
    GIMBAL_CMD,
    ACTOR_FIX,
    ACTOR_FORECAST,
    VEHICLE_STATE,
    SHOT,
    TRAJECTORY,
    SIM_TRUTH,
    STATS,
];

/// The topic with this short name.
pub fn by_name(name: &str) -> Option<TopicSpec> {
    ALL_TOPICS.iter().copied().find(|t| t.name == name)
}

//! CinePilot's one system configuration (TOML) and the real-time set-up it asks for.
//!
//! One file describes the whole process set: every process, whether it runs, its rate, its input
//! deadlines, its priority and CPUs, and the iceoryx2 domain, so a person can read the system in a
//! minute. It is typed and validated at start-up; an unknown key or a bad value is an error that
//! names the file and the key, and processes exit with [`EXIT_CONFIG`].

pub mod graph;
pub mod load;
pub mod params;
pub mod rt;
pub mod schema;

pub use load::{load, load_str, ConfigError};
pub use params::{ParamError, Params};
pub use rt::{apply_rt, RtOutcome};
pub use schema::*;

/// Exit code of every CinePilot program for a configuration error.
pub const EXIT_CONFIG: i32 = 2;

/// The `sim` profile, embedded so that the main job runs with no file beside the binary.
pub const SIM_PROFILE: &str = include_str!("../profiles/sim.toml");
/// The `drone` profile: SCHED_FIFO priorities and pinned CPUs for the on-board computer.
pub const DRONE_PROFILE: &str = include_str!("../profiles/drone.toml");

/// A profile by name (`sim`, `drone`), for `--profile`.
pub fn profile(name: &str) -> Option<&'static str> {
    match name {
        "sim" => Some(SIM_PROFILE),
        "drone" => Some(DRONE_PROFILE),
        _ => None,
    }
}

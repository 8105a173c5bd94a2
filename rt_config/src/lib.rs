//! CinePilot's one system configuration (TOML) and the real-time set-up it asks for.
//!
//! One file describes the whole process set: every process, whether it runs, its rate, its input
//! deadlines, its priority and CPUs, and the iceoryx2 domain, so a person can read the system in a
//! minute. It is typed and validated at start-up; an unknown key or a bad value is an error that
//! names the file and the key, and processes exit with [`EXIT_CONFIG`].
//!
//! A configuration may be layered ([`layer`]): `include`s, overlays and named variants
//! (`profiles/variants/`), every value keeping the file and line it came from, so that an error
//! names the layer that set the key. The file format and the rules: `rt_config/README.md`.

pub mod graph;
pub mod layer;
pub mod load;
pub mod params;
pub mod rt;
pub mod schema;
pub mod vehicle;

pub use layer::{Layered, Origin, Origins, Overlay};
pub use load::{load, load_str, ConfigError};
pub use params::{ParamError, Params};
pub use rt::{apply_rt, RtOutcome};
pub use schema::*;
pub use vehicle::{Vehicle, VehicleKeys};

/// Exit code of every CinePilot program for a configuration error.
pub const EXIT_CONFIG: i32 = 2;

/// The embedded profiles' directory, as the repository names it (errors name embedded files by
/// their path in the repository).
pub const PROFILES_DIR: &str = "rt_config/profiles";

/// The `sim` profile, embedded so that the main job runs with no file beside the binary.
pub const SIM_PROFILE: &str = include_str!("../profiles/sim.toml");
/// The `drone` profile: SCHED_FIFO priorities and pinned CPUs for the on-board computer.
pub const DRONE_PROFILE: &str = include_str!("../profiles/drone.toml");
/// The process graph both profiles include.
pub const WIRING: &str = include_str!("../profiles/wiring.toml");

/// The profiles `--profile` knows.
pub const PROFILE_NAMES: &[&str] = &["sim", "drone"];

/// The variant files of `profiles/variants/`, by file name (embedded by `build.rs`).
const VARIANT_FILES: &[(&str, &str)] = include!(concat!(env!("OUT_DIR"), "/variants.rs"));

/// Every embedded file, by its path in the repository: the profiles and the variants.
pub(crate) static EMBEDDED: std::sync::LazyLock<Vec<(String, &'static str)>> =
    std::sync::LazyLock::new(|| {
        let mut files = vec![
            (format!("{PROFILES_DIR}/sim.toml"), SIM_PROFILE),
            (format!("{PROFILES_DIR}/drone.toml"), DRONE_PROFILE),
            (format!("{PROFILES_DIR}/wiring.toml"), WIRING),
        ];
        for (name, text) in VARIANT_FILES {
            files.push((format!("{PROFILES_DIR}/variants/{name}"), *text));
        }
        files
    });

/// A profile's text by name (`sim`, `drone`), for `--profile`; [`Layered::profile`] also
/// resolves its includes.
pub fn profile(name: &str) -> Option<&'static str> {
    match name {
        "sim" => Some(SIM_PROFILE),
        "drone" => Some(DRONE_PROFILE),
        _ => None,
    }
}

/// The names of the declared variants (`online-map`, `vision-only`, ...), for `--variant`.
pub fn variant_names() -> Vec<&'static str> {
    VARIANT_FILES
        .iter()
        .filter_map(|(n, _)| n.strip_suffix(".toml"))
        .collect()
}

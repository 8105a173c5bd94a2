//! `cinepilot sim`: flies a scenario in simulation with the whole process set, each process its
//! own OS process under the launcher in a domain of its own, records the ground truth and the
//! plans from the bus, and at the end prints and writes the flight report (scores from truth in
//! exact geometry, every stage's latency and deadline misses, fault-injection outcomes) as JSON
//! and PNG views.
//!
//! [`args`]: the command line; [`run`]: start the process set, fly, inject the faults;
//! [`record`]: what is taken off the bus; [`segments`]: the flight scored shot by shot;
//! [`losses`]: each loss of the track and how soon it was re-acquired; [`online_map`]: the
//! configuration of a flight whose map is learnt (`--unknown-map`);
//! [`report`]: scores -> `FlightReport`, printed and
//! written with the figures. Scores and figures come from `eval`, the same layer the
//! Table-1 evaluation uses.

pub mod args;
pub mod losses;
pub mod map_score;
pub mod online_map;
pub mod record;
pub mod report;
mod report_text;
pub mod run;
pub mod segments;
pub mod vision_score;

pub use args::SimArgs;
pub use run::run;

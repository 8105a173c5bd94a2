//! CinePilot's supervisor: what keeps the process set running.
//!
//! On a development machine [`Launcher`] starts every enabled process of a configuration as
//! its own OS process, restarts any that dies (with backoff), kills a hung one (the notify
//! protocol systemd uses, [`watchdog`]), injects faults for `chaos` and keeps each process's
//! latency summaries across restarts ([`runs`]). On the drone systemd does the same from the
//! units that [`systemd`] writes, with the same `[launcher]` settings. The CLI's `up`, `sim`,
//! `chaos` and `loadtest` commands drive it.

mod launcher;
pub mod runs;
pub mod systemd;
pub mod watchdog;

pub use launcher::{
    bin_dir, child_args, stop_flag, Clock, Event, EventKind, Launcher, Outcome, Printer,
};

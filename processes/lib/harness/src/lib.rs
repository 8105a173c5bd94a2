//! The one place where CinePilot's processes get their IPC, timing, deadlines and latency
//! accounting, so that each process is "an algorithm library + a short main.rs".
//!
//! - [`bus`]: typed iceoryx2 publishers and subscribers, each paired with an event service so a
//!   process sleeps until data arrives; image frames as zero-copy slices.
//! - [`latency`]: HdrHistograms of cycle time and end-to-end latency, summaries, dumps.
//! - [`counters`]: a stage's named counters (published with the summary, logged every 10 s
//!   when they changed) and [`Throttle`], rate-limited logging.
//! - [`run`]: the event loop: inputs with deadlines, interval ticks, stats publishing, shutdown on
//!   SIGTERM/SIGINT.
//! - [`process`]: the common start-up of every process (arguments, config, logging, real time).
//! - [`stage`]: the [`Stage`] life cycle (new, start, process, stop) and [`run`], which does all
//!   of the above for a process so that its `main.rs` is one call.

pub mod any;
pub mod bus;
pub mod clean;
pub mod counters;
pub mod latency;
mod notify;
pub mod process;
pub mod run;
pub mod stage;
pub mod terminate;

pub use bus::{
    Bus, BusError, FrameLoan, FramePublisher, FrameSample, FrameSubscriber, Publisher, SliceLoan,
    SlicePublisher, SliceSample, SliceSubscriber, Subscriber, Waitable,
};
pub use counters::{Counter, Throttle};
pub use latency::{InputStats, Recorder};
pub use process::ProcessArgs;
pub use run::{Control, Exit};
pub use stage::{run, Cycle, Event, Input, Port, Schedule, Setup, Stage, StartError};

/// The README's examples, compiled as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;

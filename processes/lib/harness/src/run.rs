//! The event loop every process runs: it sleeps in an iceoryx2 WaitSet until an input has data,
//! an input's deadline passes, or an interval ticks; it times each cycle, counts deadline misses,
//! publishes a latency summary with the stage's counters about once a second, logs the counters
//! when they changed (at most every 10 s, and once at the end), and returns on SIGTERM/SIGINT
//! after writing the full histograms. Other signals (a SIGSTOP/SIGCONT pair) only interrupt a wait.

use crate::bus::{Bus, BusError, Publisher, Svc, Waitable};
use crate::latency::{InputStats, Recorder};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use shared_types::{monotonic_ns, StageStats};
use std::path::PathBuf;
use std::time::Duration;

/// Why the loop woke the process.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Input `i` has new data (take it from the subscriber).
    Data(usize),
    /// Input `i` got nothing within its deadline. Reported once per deadline period while the
    /// silence lasts; it is information for the process, not an error.
    Missed(usize),
    /// The loop's interval elapsed.
    Tick,
}

/// What the process wants after handling a wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Control {
    Continue,
    Stop,
}

/// Why [`Loop::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// SIGTERM or SIGINT.
    Signal,
    /// The process returned [`Control::Stop`].
    Stopped,
}

/// One input of the loop, with its deadline (`None`: no deadline, only data wakes the loop).
pub struct LoopInput<'a> {
    pub source: &'a dyn Waitable,
    pub deadline: Option<Duration>,
}

/// The loop of one process.
pub struct Loop<'b> {
    pub recorder: Recorder,
    stats_pub: Publisher<StageStats>,
    stats_period: Duration,
    stats_dir: Option<PathBuf>,
    _bus: &'b Bus,
}

impl<'b> Loop<'b> {
    /// A loop for `process` on `bus`; `cycle_deadline` makes slower cycles count as misses;
    /// histograms go to `stats_dir` at shutdown (none: not written).
    pub fn new(
        bus: &'b Bus,
        process: &str,
        cycle_deadline: Option<Duration>,
        stats_period: Duration,
        stats_dir: Option<PathBuf>,
    ) -> Result<Self, BusError> {
        Ok(Self {
            recorder: Recorder::new(process, cycle_deadline.map(|d| d.as_nanos() as u64)),
            stats_pub: bus.publisher::<StageStats>()?,
            stats_period,
            stats_dir,
            _bus: bus,
        })
    }

    /// Runs until a termination signal or until `handle` returns [`Control::Stop`].
    ///
    /// `handle` gets each wake-up and the recorder (to add series of its own). The time it takes
    /// for `Data` and `Tick` wake-ups is the cycle time. Before `Data(i)` the input's wake-up
    /// events are consumed, so `handle` must take the input's messages or they wait until the
    /// next wake-up.
    pub fn run(
        &mut self,
        inputs: &[LoopInput<'_>],
        interval: Option<Duration>,
        mut handle: impl FnMut(Wake, &mut Recorder) -> Control,
    ) -> Result<Exit, BusError> {
        let werr = |e: &dyn core::fmt::Debug| BusError::Topic {
            topic: "waitset",
            reason: format!("{e:?}"),
        };
        crate::terminate::watch();
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Svc>()
            .map_err(|e| werr(&e))?;
        let mut guards = Vec::with_capacity(inputs.len());
        for input in inputs {
            let guard = match input.deadline {
                Some(d) => waitset.attach_deadline(input.source.listener(), d),
                None => waitset.attach_notification(input.source.listener()),
            }
            .map_err(|e| werr(&e))?;
            guards.push(guard);
        }
        let tick = match interval {
            Some(i) => Some(waitset.attach_interval(i).map_err(|e| werr(&e))?),
            None => None,
        };
        let stats_tick = waitset
            .attach_interval(self.stats_period)
            .map_err(|e| werr(&e))?;

        let recorder = &mut self.recorder;
        let stats_pub = &self.stats_pub;
        let mut stopped = false;
        let mut timed = |wake: Wake, recorder: &mut Recorder| {
            let t0 = monotonic_ns();
            let control = handle(wake, recorder);
            if !matches!(wake, Wake::Missed(_)) {
                recorder.record_cycle(monotonic_ns() - t0);
            }
            control
        };
        let mut on_wake = |id: iceoryx2::waitset::WaitSetAttachmentId<Svc>| {
            // A termination request that came while the cycle ran (iceoryx2 may have lost it).
            if crate::terminate::requested() {
                return CallbackProgression::Stop;
            }
            let mut control = Control::Continue;
            for (i, guard) in guards.iter().enumerate() {
                if id.has_event_from(guard) {
                    inputs[i].source.clear_events();
                    control = timed(Wake::Data(i), recorder);
                } else if id.has_missed_deadline(guard) {
                    inputs[i].source.stats().borrow_mut().e2e.misses += 1;
                    control = timed(Wake::Missed(i), recorder);
                }
            }
            if tick.as_ref().is_some_and(|t| id.has_event_from(t)) {
                control = timed(Wake::Tick, recorder);
            }
            if id.has_event_from(&stats_tick) {
                let input_stats: Vec<InputStats> = inputs
                    .iter()
                    .map(|i| i.source.stats().borrow().clone())
                    .collect();
                let summary = recorder.summary(&input_stats);
                let now = monotonic_ns();
                if let Err(e) = stats_pub.send(summary, now) {
                    tracing::warn!("cannot publish stats: {e}");
                }
                if let Some(line) = recorder.counters.line_due(now) {
                    tracing::info!("counters: {line}");
                }
                // The loop cycles: tell systemd's watchdog, with the stage's status.
                crate::notify::alive(&recorder.status);
            }
            if control == Control::Stop {
                stopped = true;
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        };
        let result = loop {
            match waitset
                .wait_and_process(&mut on_wake)
                .map_err(|e| werr(&e))?
            {
                // The wait was interrupted by a signal. Only SIGTERM and SIGINT end the loop
                // (latched by `terminate`, as iceoryx2 keeps only the last signal); anything
                // else (SIGCONT after a SIGSTOP from Ctrl-Z, a debugger or strace, SIGCHLD,
                // SIGWINCH) costs only the time the process was held.
                WaitSetRunResult::Interrupt if crate::terminate::requested() => {
                    break WaitSetRunResult::TerminationRequest
                }
                WaitSetRunResult::Interrupt => continue,
                other => break other,
            }
        };
        drop(guards);
        if let Some(line) = self.recorder.counters.line_due(u64::MAX) {
            tracing::info!("counters at exit: {line}");
        }
        self.write_histograms(inputs);
        Ok(match result {
            WaitSetRunResult::StopRequest if stopped => Exit::Stopped,
            _ => Exit::Signal,
        })
    }

    fn write_histograms(&self, inputs: &[LoopInput<'_>]) {
        let Some(dir) = &self.stats_dir else { return };
        let input_stats: Vec<InputStats> = inputs
            .iter()
            .map(|i| i.source.stats().borrow().clone())
            .collect();
        match self.recorder.dump(&input_stats, dir) {
            Ok(paths) => tracing::info!(?paths, "wrote latency histograms"),
            Err(e) => tracing::warn!(dir = %dir.display(), "cannot write latency histograms: {e}"),
        }
    }
}

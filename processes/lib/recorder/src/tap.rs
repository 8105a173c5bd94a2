//! The bus side of a recording, a replay and the bridge: subscribers of chosen topics handing
//! over typed messages ([`Tap`]), publishers of any topic ([`AnyPublisher`]), and the loop that
//! sleeps until something arrives ([`pump`]). Both enums are generated from the topic table.

use crate::json::AnyMessage;
use harness::any::AnySubscriber;
use harness::bus::Svc;
use harness::{Bus, BusError, FrameSample, Publisher, SliceSample};
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use shared_types::*;
use std::time::Duration;

/// One thing taken off the bus.
pub enum Taken<'a> {
    Message(AnyMessage),
    Frame(&'a FrameSample),
    DepthFrame(&'a SliceSample<DepthFrameHeader>),
}

macro_rules! any_ports {
    (FRAMES: frames, FrameHeader, $($fx:expr),*; $fdoc:literal;
     DEPTH_FRAMES: depth_frames, DepthFrameHeader, $($dx:expr),*; $ddoc:literal;
     $($c:ident: $name:ident, $ty:ident, $($x:expr),*; $doc:literal;)*) => {
        /// Hands every valid queued message of `sub` to `f` (frames: the newest only).
        fn take(sub: &AnySubscriber, f: &mut dyn FnMut(Taken<'_>)) {
            match sub {
                AnySubscriber::Frames(fs) => {
                    if let Some(frame) = fs.take_latest() {
                        f(Taken::Frame(&frame));
                    }
                }
                AnySubscriber::DepthFrames(fs) => {
                    if let Some(frame) = fs.take_latest() {
                        f(Taken::DepthFrame(&frame));
                    }
                }
                $(AnySubscriber::$ty(s) => {
                    s.take_each(|m| f(Taken::Message(AnyMessage::$ty(Box::new(*m)))));
                })*
            }
        }

        /// A publisher of a topic chosen at run time (every topic but frames and depth frames).
        pub enum AnyPublisher {
            $($ty(Publisher<$ty>),)*
        }

        impl AnyPublisher {
            pub fn open(bus: &Bus, topic: &str) -> Result<Self, BusError> {
                Ok(match topic {
                    $(stringify!($name) => Self::$ty(bus.publisher()?),)*
                    other => {
                        return Err(BusError::Topic {
                            topic: "?",
                            reason: format!("no publisher for topic '{other}'"),
                        })
                    }
                })
            }

            /// Publishes `m` with its own origin time (the publisher stamps seq and publish
            /// time anew); a message of another topic is refused.
            pub fn send(&self, m: &AnyMessage) -> Result<(), String> {
                match (self, m) {
                    $((Self::$ty(p), AnyMessage::$ty(m)) => p
                        .send(**m, m.stamp().t_origin_ns)
                        .map(|_| ())
                        .map_err(|e| e.to_string()),)*
                    #[allow(unreachable_patterns)]
                    _ => Err(format!("a '{}' message on another topic's publisher", m.topic())),
                }
            }
        }
    };
}

shared_types::for_each_topic!(any_ports);

/// Subscribers of the chosen topics, each with the largest queue its topic allows, so a
/// recorder that wakes late loses nothing the queue could hold.
pub struct Tap {
    subs: Vec<AnySubscriber>,
}

impl Tap {
    pub fn open(bus: &Bus, topics: &[&'static str]) -> Result<Self, String> {
        let subs = topics
            .iter()
            .map(|t| {
                let queue = shared_types::topics::by_name(t).map_or(1, |s| s.max_queue);
                AnySubscriber::open(bus, t, queue).map_err(|e| e.to_string())
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { subs })
    }

    /// Hands everything queued to `f`.
    pub fn drain(&self, f: &mut dyn FnMut(Taken<'_>)) {
        for s in &self.subs {
            s.waitable().clear_events();
            take(s, f);
        }
    }

    /// Messages dropped as invalid, per topic (only topics with drops).
    pub fn invalid(&self) -> Vec<(&'static str, u64)> {
        self.subs
            .iter()
            .map(|s| {
                (
                    s.waitable().topic(),
                    s.waitable().stats().borrow().e2e.invalid,
                )
            })
            .filter(|(_, n)| *n > 0)
            .collect()
    }
}

/// Whether [`pump`] goes on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    Continue,
    Stop,
}

/// Why [`pump`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    /// SIGINT or SIGTERM (only with `SignalHandlingMode::HandleTerminationRequests`).
    Signal,
    /// `after` said stop.
    Asked,
}

/// Sleeps until a message arrives or `tick` passes, drains `tap` into `on`, then asks `after`
/// whether to go on. The WaitSet lives here, with its attachments, for the whole loop.
pub fn pump(
    tap: &Tap,
    signals: SignalHandlingMode,
    tick: Duration,
    on: &mut dyn FnMut(Taken<'_>),
    after: &mut dyn FnMut() -> Flow,
) -> Result<Ended, String> {
    // iceoryx2 keeps only the last signal: a SIGTERM followed by a SIGCONT (as systemd stops
    // a process) while the tap drains would be lost without the harness's latch.
    let latched = matches!(signals, SignalHandlingMode::HandleTerminationRequests);
    if latched {
        harness::terminate::watch();
    }
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(signals)
        .create::<Svc>()
        .map_err(|e| format!("cannot create a wait set: {e:?}"))?;
    let _guards = tap
        .subs
        .iter()
        .map(|s| waitset.attach_notification(s.waitable().listener()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| format!("cannot wait on the topics: {e:?}"))?;
    loop {
        let r = waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, tick);
        tap.drain(on);
        if matches!(r, Ok(WaitSetRunResult::TerminationRequest))
            || (latched && harness::terminate::requested())
        {
            return Ok(Ended::Signal);
        }
        if after() == Flow::Stop {
            return Ok(Ended::Asked);
        }
    }
}

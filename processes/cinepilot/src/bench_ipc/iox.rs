//! The iceoryx2 side of `bench ipc`, through the harness's own ports: frames go through
//! `Bus::frame_publisher` / `FramePublisher::loan` / `FrameLoan::send` and
//! `Bus::frame_subscriber` / `FrameSubscriber::take_latest` (the camera's path), 64 B messages
//! through the typed `Publisher<Track>` / `Subscriber<Track>` (the tracker's path to the gimbal:
//! a 64 B `Track` at frame rate is the small latency-critical message the processes really send).
//! The receiver sleeps in an iceoryx2 WaitSet on the subscribers' `Waitable` listeners, as the
//! harness's event loop does, so the latency includes the same event-driven wake-up.

use harness::bus::{Bus, FramePublisher, Publisher, Svc};
use harness::{FrameSubscriber, Subscriber, Waitable};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::waitset::WaitSetRunResult;
use shared_types::{monotonic_ns, BoxPx, FrameHeader, PixelFormat, Stamp, Track};
use std::cell::RefCell;
use std::time::Duration;

/// The bench's own acknowledgement (receiver -> sender) and end-of-phase (sender -> receiver)
/// events, untimed, on the same node as the harness's ports.
const ACK_SERVICE: &str = "cinepilot_bench/ack";
const END_SERVICE: &str = "cinepilot_bench/end";

/// How long either side waits for the other before giving up.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(10);

fn err(e: impl core::fmt::Debug) -> String {
    format!("{e:?}")
}

type EventService = iceoryx2::service::port_factory::event::PortFactory<Svc>;

fn event_service(bus: &Bus, name: &str) -> Result<EventService, String> {
    bus.node()
        .service_builder(&ServiceName::new(name).map_err(err)?)
        .event()
        .open_or_create()
        .map_err(err)
}

fn notifier(bus: &Bus, name: &str) -> Result<Notifier<Svc>, String> {
    event_service(bus, name)?
        .notifier_builder()
        .create()
        .map_err(err)
}

fn listener(bus: &Bus, name: &str) -> Result<Listener<Svc>, String> {
    event_service(bus, name)?
        .listener_builder()
        .create()
        .map_err(err)
}

/// The fill byte of message `index`: the receiver checks it, so a torn or stale message counts.
pub fn fill_byte(index: u64) -> u8 {
    (index % 251) as u8
}

/// The 64 B case is a `Track`, the tracker's message to the gimbal.
const _: () = assert!(std::mem::size_of::<Track>() == 64);

/// Width and height [px] of a BGR frame of `bytes`, as the camera describes it.
fn geometry(bytes: usize) -> (u32, u32) {
    match bytes {
        921_600 => (640, 480),
        6_220_800 => (1920, 1080),
        // Any other size: rows of 1,024 pixels (the bench only uses the two sizes above).
        b => (1024, (b / 3072).max(1) as u32),
    }
}

/// The sending side: a frame publisher sized for the largest frame and a `Track` publisher.
pub struct Sender {
    frames: FramePublisher,
    tracks: Publisher<Track>,
    ack: Listener<Svc>,
    end: Notifier<Svc>,
    /// [ns] how long each publish call took (`Publisher::send` / `FrameLoan::send`: stamp,
    /// iceoryx2 send, event notification), by message index: the sender's share of the latency.
    pub publish_ns: RefCell<Vec<Sample>>,
}

impl Sender {
    pub fn new(bus: &Bus, max_bytes: usize) -> Result<Self, String> {
        Ok(Self {
            frames: bus.frame_publisher(max_bytes).map_err(|e| e.to_string())?,
            tracks: bus.publisher::<Track>().map_err(|e| e.to_string())?,
            ack: listener(bus, ACK_SERVICE)?,
            end: notifier(bus, END_SERVICE)?,
            publish_ns: RefCell::new(Vec::new()),
        })
    }

    /// Writes message `index` of `bytes` (a frame: every pixel byte, into the loaned shared
    /// memory, as a camera does), calls `ready` once the payload is written (the conditions'
    /// work and the pacing wait), then publishes it; the harness stamps `t_publish_ns` as the
    /// publish call starts (`Publisher::send`, which then loans and writes the 64 B) or just
    /// before iceoryx2's send (`FrameLoan::send`). Returns once the receiver acknowledged.
    pub fn send(&self, bytes: usize, index: u64, ready: impl FnOnce()) -> Result<(), String> {
        let fill = fill_byte(index);
        if bytes == 64 {
            let msg = Track {
                stamp: Stamp::default(),
                frame_seq: index,
                bbox: BoxPx {
                    x: fill as f32,
                    y: 0.0,
                    w: 1.0,
                    h: 1.0,
                },
                err_x: 0.0,
                err_y: 0.0,
                status: 0,
                _pad: [0; 7],
            };
            ready();
            let t = monotonic_ns();
            self.tracks.send(msg, t).map_err(|e| e.to_string())?;
            self.published(index, t);
        } else {
            let mut loan = self.frames.loan(bytes).map_err(|e| e.to_string())?;
            loan.pixels_mut().fill(fill);
            ready();
            let (width, height) = geometry(bytes);
            let mut header = FrameHeader {
                width,
                height,
                stride: width * 3,
                pixel_format: PixelFormat::Bgr8 as u32,
                source_index: index,
                ..FrameHeader::default()
            };
            let t = monotonic_ns();
            header.stamp.t_origin_ns = t;
            loan.send(header).map_err(|e| e.to_string())?;
            self.published(index, t);
        }
        if self.ack.timed_wait(|_| {}, PEER_TIMEOUT).map_err(err)? == 0 {
            return Err("the receiver stopped acknowledging".into());
        }
        Ok(())
    }

    fn published(&self, index: u64, t_start_ns: u64) {
        self.publish_ns
            .borrow_mut()
            .push((index, monotonic_ns().saturating_sub(t_start_ns)));
    }

    /// Tells the receiver that the iceoryx2 phase is over.
    pub fn end(&self) -> Result<(), String> {
        self.end.notify().map(|_| ()).map_err(err)
    }
}

/// One received message: the sender's index and its publish-to-usable latency [ns].
pub type Sample = (u64, u64);

/// The receiving side: the harness's frame and track subscribers, created before the sender
/// starts publishing (a sample sent before a subscriber exists is lost).
pub struct Receiver {
    frames: FrameSubscriber,
    tracks: Subscriber<Track>,
    ack: Notifier<Svc>,
    end: Listener<Svc>,
}

/// What the receiver measured: the samples of frames and of tracks in arrival order, and the
/// number of messages whose content was wrong.
pub struct Received {
    pub frames: Vec<Sample>,
    pub tracks: Vec<Sample>,
    pub bad: u64,
}

impl Receiver {
    pub fn new(bus: &Bus) -> Result<Self, String> {
        Ok(Self {
            frames: bus.frame_subscriber(1).map_err(|e| e.to_string())?,
            tracks: bus.subscriber(1).map_err(|e| e.to_string())?,
            ack: notifier(bus, ACK_SERVICE)?,
            end: listener(bus, END_SERVICE)?,
        })
    }

    /// Sleeps in a WaitSet on the subscribers' listeners (as the harness's loop does) and
    /// acknowledges every message, until the sender ends the phase.
    pub fn run(self) -> Result<Received, String> {
        let waitset = WaitSetBuilder::new().create::<Svc>().map_err(err)?;
        let frames_guard = waitset
            .attach_notification(self.frames.listener())
            .map_err(err)?;
        let tracks_guard = waitset
            .attach_notification(self.tracks.listener())
            .map_err(err)?;
        let end_guard = waitset.attach_notification(&self.end).map_err(err)?;
        let mut got = Received {
            frames: Vec::new(),
            tracks: Vec::new(),
            bad: 0,
        };
        let mut done = false;
        let mut failure = None;
        while !done && failure.is_none() {
            let mut woke = false;
            let result = waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        woke = true;
                        let mut acked = false;
                        if id.has_event_from(&frames_guard) {
                            self.frames.clear_events();
                            acked |= self.take_frame(&mut got);
                        }
                        if id.has_event_from(&tracks_guard) {
                            self.tracks.clear_events();
                            acked |= self.take_track(&mut got);
                        }
                        if acked {
                            if let Err(e) = self.ack.notify() {
                                failure = Some(err(e));
                            }
                        }
                        if id.has_event_from(&end_guard) {
                            let _ = self.end.try_wait(|_| {});
                            done = true;
                        }
                        CallbackProgression::Continue
                    },
                    PEER_TIMEOUT,
                )
                .map_err(err)?;
            if matches!(
                result,
                WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
            ) {
                return Err("interrupted".into());
            }
            if !woke && !done {
                return Err("the sender went silent".into());
            }
        }
        match failure {
            Some(e) => Err(e),
            None => Ok(got),
        }
    }

    /// Takes the newest frame, stamps the time it became usable, then checks its content
    /// (after the stamp: reading pixels is the consumer's work, not the transport's).
    fn take_frame(&self, got: &mut Received) -> bool {
        let Some(frame) = self.frames.take_latest() else {
            return false;
        };
        let now = monotonic_ns();
        let h = *frame.header();
        let p = frame.pixels();
        let fill = fill_byte(h.source_index);
        if p.first() != Some(&fill) || p.last() != Some(&fill) {
            got.bad += 1;
        }
        got.frames
            .push((h.source_index, now.saturating_sub(h.stamp.t_publish_ns)));
        true
    }

    fn take_track(&self, got: &mut Received) -> bool {
        let Some(t) = self.tracks.take_latest() else {
            return false;
        };
        let now = monotonic_ns();
        if t.bbox.x != fill_byte(t.frame_seq) as f32 {
            got.bad += 1;
        }
        got.tracks
            .push((t.frame_seq, now.saturating_sub(t.stamp.t_publish_ns)));
        true
    }
}

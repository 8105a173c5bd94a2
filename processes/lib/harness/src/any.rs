//! Any topic by name: for tools that subscribe to whatever the user names (`cinepilot echo`, the
//! latency probe) without a match over every message type in each of them.

use crate::bus::{Bus, BusError, FrameSubscriber, SliceSubscriber, Subscriber, Waitable};
use shared_types::*;

/// What a tool learns of one received message.
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    pub topic: &'static str,
    pub stamp: Stamp,
    /// [ns, CLOCK_MONOTONIC] when it was taken off the bus.
    pub t_rx_ns: u64,
    /// FNV-1a hash of the payload bytes (for frames: of the pixels), to compare content.
    pub checksum: u64,
    /// The whole message in Rust's debug notation (for frames: the header).
    pub text: String,
}

/// FNV-1a over `bytes`.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    })
}

fn bytes_of<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: messages are repr(C) plain data; reading their bytes (padding included, which the
    // publisher zeroes or copies whole) is reading initialised memory of the value's size.
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), core::mem::size_of::<T>()) }
}

/// Hands every queued valid slice of `fs` to `f` (the checksum is over its bytes, the text is
/// its header).
fn take_slices<H: SliceHeader>(
    fs: &SliceSubscriber<H>,
    topic: &'static str,
    with_text: bool,
    f: &mut impl FnMut(Received),
) {
    while let Some(frame) = fs.take_latest() {
        f(Received {
            topic,
            stamp: *frame.header().stamp(),
            t_rx_ns: monotonic_ns(),
            checksum: fnv1a(frame.pixels()),
            text: if with_text {
                format!("{:?}", frame.header())
            } else {
                String::new()
            },
        });
    }
}

/// Generates [`AnySubscriber`] from the topic table: frames and depth frames (the first two
/// rows) get zero-copy slice subscribers, every other row a typed [`Subscriber`] of its message.
macro_rules! any_subscriber {
    (FRAMES: frames, FrameHeader, $($fx:expr),*; $fdoc:literal;
     DEPTH_FRAMES: depth_frames, DepthFrameHeader, $($dx:expr),*; $ddoc:literal;
     $($c:ident: $name:ident, $ty:ident, $($x:expr),*; $doc:literal;)*) => {
        /// A subscriber of a topic chosen at run time.
        pub enum AnySubscriber {
            Frames(FrameSubscriber),
            DepthFrames(SliceSubscriber<DepthFrameHeader>),
            $($ty(Subscriber<$ty>),)*
        }

        impl AnySubscriber {
            /// Subscribes to the topic with short name `topic` (see [`shared_types::ALL_TOPICS`]).
            pub fn open(bus: &Bus, topic: &str, queue: usize) -> Result<Self, BusError> {
                Ok(match topic {
                    "frames" => Self::Frames(bus.frame_subscriber(queue)?),
                    "depth_frames" => Self::DepthFrames(bus.slice_subscriber(queue)?),
                    $(stringify!($name) => Self::$ty(bus.subscriber(queue)?),)*
                    other => {
                        let known: Vec<_> = ALL_TOPICS.iter().map(|t| t.name).collect();
                        return Err(BusError::Topic {
                            topic: "?",
                            reason: format!("unknown topic '{other}'; known: {}", known.join(", ")),
                        });
                    }
                })
            }

            pub fn waitable(&self) -> &dyn Waitable {
                match self {
                    Self::Frames(f) => f,
                    Self::DepthFrames(f) => f,
                    $(Self::$ty(s) => s,)*
                }
            }

            /// Takes every queued valid message; `with_text` adds the debug rendering.
            pub fn take_all(&self, with_text: bool, mut f: impl FnMut(Received)) {
                let topic = self.waitable().topic();
                match self {
                    Self::Frames(fs) => take_slices(fs, topic, with_text, &mut f),
                    Self::DepthFrames(fs) => take_slices(fs, topic, with_text, &mut f),
                    $(Self::$ty(s) => {
                        s.take_each(|m| {
                            f(Received {
                                topic,
                                stamp: *m.stamp(),
                                t_rx_ns: monotonic_ns(),
                                checksum: fnv1a(bytes_of(m)),
                                text: if with_text { format!("{m:?}") } else { String::new() },
                            })
                        });
                    })*
                }
            }
        }
    };
}

shared_types::for_each_topic!(any_subscriber);

/// The loop waits on whichever port the topic chose.
impl Waitable for AnySubscriber {
    fn listener(&self) -> &iceoryx2::port::listener::Listener<crate::bus::Svc> {
        self.waitable().listener()
    }
    fn stats(&self) -> &std::cell::RefCell<crate::latency::InputStats> {
        self.waitable().stats()
    }
    fn topic(&self) -> &'static str {
        self.waitable().topic()
    }
}

//! Typed publish/subscribe over iceoryx2, each topic paired with an event service of the same
//! name so that subscribers sleep in a WaitSet until data arrives, and image frames as zero-copy
//! slices in shared memory.

use crate::latency::InputStats;
use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use shared_types::{monotonic_ns, FrameHeader, Message, SliceHeader, TopicSpec};
use std::cell::{Cell, RefCell};
use std::marker::PhantomData;

/// The iceoryx2 service flavour CinePilot uses: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// A failure to set up or use the bus, naming the topic.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("iceoryx2 domain '{domain}': {reason}")]
    Domain { domain: String, reason: String },
    #[error("topic '{topic}': {reason}")]
    Topic { topic: &'static str, reason: String },
}

fn topic_err(topic: &TopicSpec, e: impl core::fmt::Debug) -> BusError {
    BusError::Topic {
        topic: topic.name,
        reason: format!("{e:?}"),
    }
}

/// A process's connection to the bus of one iceoryx2 domain.
pub struct Bus {
    node: Node<Svc>,
}

impl Bus {
    /// Joins `domain` as the node `process`. Resources of nodes that died in this domain are
    /// cleaned first (iceoryx2 does it when a node is created; we ask once more and log it), so a
    /// restarted process starts clean and its peers reconnect to it by themselves.
    pub fn open(domain: &str, process: &str) -> Result<Self, BusError> {
        let derr = |reason: String| BusError::Domain {
            domain: domain.to_string(),
            reason,
        };
        let config = domain_config(domain).map_err(derr)?;
        let node_name =
            NodeName::new(process).map_err(|e| derr(format!("node name '{process}': {e:?}")))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Svc>()
            .map_err(|e| derr(format!("cannot create node: {e:?}")))?;
        let cleaned = node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
            tracing::info!(
                cleaned = cleaned.cleanups,
                failed = cleaned.failed_cleanups,
                "cleaned resources of dead nodes"
            );
        }
        Ok(Self { node })
    }

    pub fn node(&self) -> &Node<Svc> {
        &self.node
    }

    /// A publisher of `T` on its topic.
    pub fn publisher<T: Message>(&self) -> Result<Publisher<T>, BusError> {
        let spec = T::TOPIC;
        let port = self
            .pubsub::<T>(&spec)?
            .publisher_builder()
            .create()
            .map_err(|e| topic_err(&spec, e))?;
        Ok(Publisher {
            port,
            notifier: self.notifier(&spec)?,
            seq: Cell::new(0),
        })
    }

    /// A subscriber of `T` keeping up to `queue` messages (1 = latest value only; older ones are
    /// overwritten, never block the publisher).
    pub fn subscriber<T: Message>(&self, queue: usize) -> Result<Subscriber<T>, BusError> {
        let spec = T::TOPIC;
        let port = subscriber_port(&self.pubsub::<T>(&spec)?, &spec, queue)?;
        Ok(Subscriber {
            port,
            listener: self.listener(&spec)?,
            stats: RefCell::new(InputStats::new(spec.name)),
            _t: PhantomData,
        })
    }

    /// A frame publisher whose slices hold up to `max_bytes` of pixels, allocated once up front
    /// (`AllocationStrategy::Static`): the data segment never grows or moves while flying.
    pub fn frame_publisher(&self, max_bytes: usize) -> Result<FramePublisher, BusError> {
        self.slice_publisher(max_bytes)
    }

    /// A frame subscriber keeping up to `queue` frames.
    pub fn frame_subscriber(&self, queue: usize) -> Result<FrameSubscriber, BusError> {
        self.slice_subscriber(queue)
    }

    /// A publisher of slices behind header `H` on `H`'s topic (frames, depth frames), each slice
    /// up to `max_bytes`, allocated once up front.
    pub fn slice_publisher<H: SliceHeader>(
        &self,
        max_bytes: usize,
    ) -> Result<SlicePublisher<H>, BusError> {
        let spec = H::TOPIC;
        let port = self
            .slice_service::<H>()?
            .publisher_builder()
            .initial_max_slice_len(max_bytes)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .map_err(|e| topic_err(&spec, e))?;
        Ok(SlicePublisher {
            port,
            notifier: self.notifier(&spec)?,
            seq: Cell::new(0),
            max_bytes,
        })
    }

    /// A subscriber of slices behind header `H`, keeping up to `queue` of them.
    pub fn slice_subscriber<H: SliceHeader>(
        &self,
        queue: usize,
    ) -> Result<SliceSubscriber<H>, BusError> {
        let spec = H::TOPIC;
        let port = subscriber_port(&self.slice_service::<H>()?, &spec, queue)?;
        Ok(SliceSubscriber {
            port,
            listener: self.listener(&spec)?,
            stats: RefCell::new(InputStats::new(spec.name)),
        })
    }

    fn service_name(spec: &TopicSpec) -> Result<ServiceName, BusError> {
        ServiceName::new(spec.service).map_err(|e| topic_err(spec, e))
    }

    fn pubsub<T: Message>(
        &self,
        spec: &TopicSpec,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, BusError>
    {
        let builder = self
            .node
            .service_builder(&Self::service_name(spec)?)
            .publish_subscribe::<T>();
        with_topic_limits(builder, spec)
            .open_or_create()
            .map_err(|e| topic_err(spec, e))
    }

    fn slice_service<H: SliceHeader>(
        &self,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], H>,
        BusError,
    > {
        let spec = H::TOPIC;
        let builder = self
            .node
            .service_builder(&Self::service_name(&spec)?)
            .publish_subscribe::<[u8]>()
            .user_header::<H>();
        with_topic_limits(builder, &spec)
            .open_or_create()
            .map_err(|e| topic_err(&spec, e))
    }

    fn event_service(
        &self,
        spec: &TopicSpec,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, BusError> {
        self.node
            .service_builder(&Self::service_name(spec)?)
            .event()
            .max_notifiers(spec.max_publishers + 2)
            .max_listeners(spec.max_subscribers + 2)
            .open_or_create()
            .map_err(|e| topic_err(spec, e))
    }

    fn notifier(&self, spec: &TopicSpec) -> Result<Notifier<Svc>, BusError> {
        self.event_service(spec)?
            .notifier_builder()
            .create()
            .map_err(|e| topic_err(spec, e))
    }

    fn listener(&self, spec: &TopicSpec) -> Result<Listener<Svc>, BusError> {
        self.event_service(spec)?
            .listener_builder()
            .create()
            .map_err(|e| topic_err(spec, e))
    }
}

/// The topic's declared limits on a publish-subscribe service, the same for typed messages and
/// for frame slices: both services of a topic must agree on them or `open_or_create` fails.
fn with_topic_limits<P, H>(
    builder: iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc>,
    spec: &TopicSpec,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc>
where
    P: core::fmt::Debug + IceoryxSend + ?Sized,
    H: core::fmt::Debug + ZeroCopySend,
{
    builder
        .max_publishers(spec.max_publishers)
        .max_subscribers(spec.max_subscribers)
        .subscriber_max_buffer_size(spec.max_queue)
        .history_size(spec.history)
        .enable_safe_overflow(true)
}

/// A subscriber port of `service` keeping up to `queue` samples, within the topic's bound.
fn subscriber_port<P, H>(
    service: &iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, P, H>,
    spec: &TopicSpec,
    queue: usize,
) -> Result<iceoryx2::port::subscriber::Subscriber<Svc, P, H>, BusError>
where
    P: core::fmt::Debug + IceoryxSend + ?Sized,
    H: core::fmt::Debug + ZeroCopySend,
{
    service
        .subscriber_builder()
        .buffer_size(queue.clamp(1, spec.max_queue))
        .create()
        .map_err(|e| topic_err(spec, e))
}

/// The iceoryx2 configuration of a domain: the global configuration with the domain as prefix.
pub fn domain_config(domain: &str) -> Result<Config, String> {
    // The system TOML is CinePilot's one configuration: iceoryx2 runs on its defaults (no
    // iceoryx2 config file is looked for), with the domain as the prefix of every resource.
    // The '.' ends the prefix: iceoryx2 appends node ids (digits) and service hashes (hex) to
    // it without a separator, so without one domain `a_1` would read as a prefix of `a_12`'s
    // files and cleaning one domain could touch another's.
    let mut config = Config::default();
    config.global.prefix = FileName::new(format!("{domain}.").as_bytes())
        .map_err(|e| format!("not a valid domain name: {e:?}"))?;
    Ok(config)
}

/// Publishes `T` and wakes the subscribers.
pub struct Publisher<T: Message> {
    port: iceoryx2::port::publisher::Publisher<Svc, T, ()>,
    notifier: Notifier<Svc>,
    seq: Cell<u64>,
}

impl<T: Message> Publisher<T> {
    /// Publishes `msg`, stamping its sequence number, origin time and publish time; returns the
    /// stamp it carried.
    pub fn send(&self, mut msg: T, t_origin_ns: u64) -> Result<shared_types::Stamp, BusError> {
        self.stamp(&mut msg, t_origin_ns);
        let sample = self
            .port
            .loan_uninit()
            .map_err(|e| topic_err(&T::TOPIC, e))?;
        sample
            .write_payload(msg)
            .send()
            .map_err(|e| topic_err(&T::TOPIC, e))?;
        self.wake()?;
        Ok(*msg.stamp())
    }

    /// Publishes a message written in place in shared memory (no copy of large messages such as
    /// trajectories): `fill` gets a zeroed message; the stamp is set after it returns.
    pub fn send_with(&self, t_origin_ns: u64, fill: impl FnOnce(&mut T)) -> Result<(), BusError> {
        let mut sample = self
            .port
            .loan_uninit()
            .map_err(|e| topic_err(&T::TOPIC, e))?;
        // SAFETY: every message is plain data for which all-zero bytes are valid (see
        // `Message::zeroed`); the payload is fully initialised before `assume_init`.
        let mut sample: SampleMut<Svc, T, ()> = unsafe {
            core::ptr::write_bytes(sample.payload_mut().as_mut_ptr(), 0, 1);
            sample.assume_init()
        };
        fill(sample.payload_mut());
        self.stamp(sample.payload_mut(), t_origin_ns);
        sample.send().map_err(|e| topic_err(&T::TOPIC, e))?;
        self.wake()
    }

    fn stamp(&self, msg: &mut T, t_origin_ns: u64) {
        let seq = self.seq.get();
        self.seq.set(seq + 1);
        let stamp = msg.stamp_mut();
        stamp.seq = seq;
        stamp.t_origin_ns = t_origin_ns;
        stamp.t_publish_ns = monotonic_ns();
    }

    /// Delivers the topic's history to subscribers that connected since the last send and
    /// wakes them. iceoryx2 hands a late subscriber its history only when the publisher sends or
    /// updates its connections, so a publisher of a rarely sent topic (`shot`) calls this now and
    /// then; subscribers that already have the sample wake and find nothing new.
    pub fn offer_history(&self) -> Result<(), BusError> {
        self.port
            .update_connections()
            .map_err(|e| topic_err(&T::TOPIC, e))?;
        self.wake()
    }

    fn wake(&self) -> Result<(), BusError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| topic_err(&T::TOPIC, e))
    }
}

/// Something the event loop can wait on: a subscriber's listener and its counters.
pub trait Waitable {
    fn listener(&self) -> &Listener<Svc>;
    fn stats(&self) -> &RefCell<InputStats>;
    fn topic(&self) -> &'static str;
    /// Consumes pending wake-up events, so the loop sleeps again until the next message.
    fn clear_events(&self) {
        let _ = self.listener().try_wait(|_| {});
    }
}

/// Receives `T`, validating every message and recording its end-to-end latency.
pub struct Subscriber<T: Message> {
    port: iceoryx2::port::subscriber::Subscriber<Svc, T, ()>,
    listener: Listener<Svc>,
    stats: RefCell<InputStats>,
    _t: PhantomData<T>,
}

impl<T: Message> Subscriber<T> {
    /// Takes every queued message, oldest first, handing each valid one to `f`. Invalid ones
    /// (NaN, out of range) are dropped, counted and logged at debug level. Returns how many
    /// valid messages were handled.
    pub fn take_each(&self, mut f: impl FnMut(&T)) -> usize {
        let mut handled = 0;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    if self.account(sample.payload()) {
                        f(sample.payload());
                        handled += 1;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(topic = T::TOPIC.name, "receive failed: {e:?}");
                    break;
                }
            }
        }
        handled
    }

    /// The newest valid message among those queued, if any (older ones are consumed).
    pub fn take_latest(&self) -> Option<T> {
        let mut latest = None;
        self.take_each(|m| latest = Some(*m));
        latest
    }

    fn account(&self, msg: &T) -> bool {
        let mut stats = self.stats.borrow_mut();
        match msg.validate() {
            Ok(()) => {
                let stamp = msg.stamp();
                stats.on_valid(stamp.seq, stamp.t_origin_ns, monotonic_ns());
                true
            }
            Err(e) => {
                stats.on_invalid();
                if let Some(since_last) = stats.invalid_log.hit() {
                    tracing::warn!(
                        topic = T::TOPIC.name,
                        dropped = stats.e2e.invalid,
                        since_last,
                        "dropped invalid message: {e}"
                    );
                }
                false
            }
        }
    }
}

impl<T: Message> Waitable for Subscriber<T> {
    fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }
    fn stats(&self) -> &RefCell<InputStats> {
        &self.stats
    }
    fn topic(&self) -> &'static str {
        T::TOPIC.name
    }
}

/// Publishes camera frames written in place into shared memory.
pub type FramePublisher = SlicePublisher<FrameHeader>;
/// One camera frame being written.
pub type FrameLoan<'a> = SliceLoan<'a, FrameHeader>;
/// A received camera frame.
pub type FrameSample = SliceSample<FrameHeader>;
/// Receives camera frames without copying them.
pub type FrameSubscriber = SliceSubscriber<FrameHeader>;

/// Publishes slices (pixels, depth) written in place into shared memory, behind a header `H`.
pub struct SlicePublisher<H: SliceHeader> {
    port: iceoryx2::port::publisher::Publisher<Svc, [u8], H>,
    notifier: Notifier<Svc>,
    seq: Cell<u64>,
    max_bytes: usize,
}

impl<H: SliceHeader> SlicePublisher<H> {
    /// Loans a slice of `len` bytes of shared memory to write one frame into.
    pub fn loan(&self, len: usize) -> Result<SliceLoan<'_, H>, BusError> {
        let spec = H::TOPIC;
        if len > self.max_bytes {
            return Err(BusError::Topic {
                topic: spec.name,
                reason: format!(
                    "frame of {len} bytes exceeds the configured {} bytes",
                    self.max_bytes
                ),
            });
        }
        let sample = self
            .port
            .loan_slice_uninit(len)
            .map_err(|e| topic_err(&spec, e))?;
        // SAFETY: the slice lies in the publisher's data segment, shared memory that iceoryx2
        // mapped and that is always backed by initialised bytes (zero pages or earlier frames);
        // `u8` has no invalid bit patterns, so viewing it as `[u8]` before the writer overwrites
        // it exposes at most stale bytes, never undefined values.
        let sample = unsafe { sample.assume_init() };
        Ok(SliceLoan {
            sample,
            publisher: self,
        })
    }
}

/// One frame being written: its bytes in shared memory and the header in front of them.
pub struct SliceLoan<'a, H: SliceHeader> {
    sample: SampleMut<Svc, [u8], H>,
    publisher: &'a SlicePublisher<H>,
}

impl<H: SliceHeader> SliceLoan<'_, H> {
    /// The bytes to write, in place in shared memory.
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        self.sample.payload_mut()
    }

    /// Publishes the frame with `header` (the stamp's sequence and publish time are set here;
    /// `header.stamp().t_origin_ns` must hold the capture time).
    pub fn send(mut self, mut header: H) -> Result<u64, BusError> {
        let spec = H::TOPIC;
        let seq = self.publisher.seq.get();
        self.publisher.seq.set(seq + 1);
        let stamp = header.stamp_mut();
        stamp.seq = seq;
        stamp.t_publish_ns = monotonic_ns();
        *self.sample.user_header_mut() = header;
        self.sample.send().map_err(|e| topic_err(&spec, e))?;
        self.publisher
            .notifier
            .notify()
            .map_err(|e| topic_err(&spec, e))?;
        Ok(seq)
    }
}

/// A received frame: its header and its bytes, read in place in shared memory.
pub struct SliceSample<H: SliceHeader>(Sample<Svc, [u8], H>);

impl<H: SliceHeader> SliceSample<H> {
    pub fn header(&self) -> &H {
        self.0.user_header()
    }
    pub fn pixels(&self) -> &[u8] {
        &self.0.payload()[..self.header().payload_len()]
    }
}

/// Receives slices behind header `H` from shared memory without copying them.
pub struct SliceSubscriber<H: SliceHeader> {
    port: iceoryx2::port::subscriber::Subscriber<Svc, [u8], H>,
    listener: Listener<Svc>,
    stats: RefCell<InputStats>,
}

impl<H: SliceHeader> SliceSubscriber<H> {
    /// The newest valid frame among those queued (older ones are released to the publisher).
    pub fn take_latest(&self) -> Option<SliceSample<H>> {
        let mut latest = None;
        loop {
            match self.port.receive() {
                Ok(Some(sample)) => {
                    let header = *sample.user_header();
                    let mut stats = self.stats.borrow_mut();
                    match header.validate(sample.payload().len()) {
                        Ok(()) => {
                            let stamp = header.stamp();
                            stats.on_valid(stamp.seq, stamp.t_origin_ns, monotonic_ns());
                            latest = Some(SliceSample(sample));
                        }
                        Err(e) => {
                            stats.on_invalid();
                            if let Some(since_last) = stats.invalid_log.hit() {
                                tracing::warn!(
                                    topic = H::TOPIC.name,
                                    dropped = stats.e2e.invalid,
                                    since_last,
                                    "dropped invalid frame: {e}"
                                );
                            }
                        }
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(topic = H::TOPIC.name, "receive failed: {e:?}");
                    break;
                }
            }
        }
        latest
    }
}

impl<H: SliceHeader> Waitable for SliceSubscriber<H> {
    fn listener(&self) -> &Listener<Svc> {
        &self.listener
    }
    fn stats(&self) -> &RefCell<InputStats> {
        &self.stats
    }
    fn topic(&self) -> &'static str {
        H::TOPIC.name
    }
}

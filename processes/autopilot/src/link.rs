//! The link over a real connection: [`AutopilotLink`] opens the transport, runs a receive
//! thread that passes every frame through the [`Gate`] (ids, signatures, the locked address)
//! and hands what passed to a bounded channel, and drives a [`Session`] (the protocol, free of
//! I/O) with it. Outgoing messages are numbered, signed when configured, and sent only to the
//! locked peer.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkReader};
use mavlink_conventions::keyfile::{self, KeyFileError, TimestampFile};
use mavlink_conventions::signing::{self, timestamp_now, SecretKey, Signer, Verifier};
use shared_types::{monotonic_ns, GimbalCmd, Trajectory};
use tracing::{info, warn};

use crate::gate::{Gate, GateConfig, GateCounters, SourcePolicy};
use crate::params::{AutopilotParams, ParamsError, SigningParams};
use crate::session::{LinkCounters, LinkOutput, Session};
use crate::transport::{self, Endpoint, OpenError, RxHalf, TxHalf};

/// Why the link could not start.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// A bad value under `[autopilot]` (exit 2).
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// A signing key or timestamp file that cannot be used (exit 2).
    #[error("autopilot link: {0}")]
    Key(#[from] KeyFileError),
    /// The socket, stream or device did not open (exit 1: it may work on a retry).
    #[error(transparent)]
    Open(#[from] OpenError),
}

impl LinkError {
    /// A configuration error (retrying cannot help) rather than a failure to open.
    pub fn is_config(&self) -> bool {
        !matches!(self, LinkError::Open(_))
    }
}

/// What the receive thread hands over.
struct Received {
    t_ns: u64,
    header: MavHeader,
    msg: Box<MavMessage>,
}

/// Accepted frames waiting for the protocol; a flood of valid frames beyond this is dropped
/// (counted), so memory stays bounded.
const QUEUE_LEN: usize = 1024;

/// How often the signing timestamp is written to its file.
const PERSIST_PERIOD_NS: u64 = 1_000_000_000;

/// The receive thread's side of the shared state.
#[derive(Default)]
struct Shared {
    gate: GateCounters,
    queue_full: u64,
    io_errors: u64,
    gcs_forwarded: u64,
    gcs_send_errors: u64,
}

/// A [`Session`] over a real connection.
///
/// `main.rs` calls [`AutopilotLink::tick`] every few milliseconds (10 ms is plenty: setpoints
/// keep their own cadence) and publishes what it returns.
pub struct AutopilotLink {
    session: Session,
    tx: TxHalf,
    rx: Receiver<Received>,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    rx_thread: Option<std::thread::JoinHandle<()>>,
    signer: Option<Signer>,
    /// The signer's last timestamp, for the receive thread to keep in its file (file I/O
    /// stays off this real-time loop).
    signed_up_to: Arc<AtomicU64>,
    sequence: u8,
    /// Messages not sent because a `udpin` link has no peer yet.
    unsent: u64,
    /// Why the last failed send failed (the stage logs the failures, rate-limited).
    last_send_error: Option<std::io::ErrorKind>,
}

/// What the transport and the gate counted (the protocol's own counters are the session's).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TransportCounters {
    pub gate: GateCounters,
    /// Accepted frames dropped because the protocol did not keep up (a flood of valid ones).
    pub rx_queue_full: u64,
    pub rx_io_errors: u64,
    /// Messages not sent because a `udpin` link has not locked onto a peer yet.
    pub tx_no_peer: u64,
    /// The flight controller's messages forwarded to the ground station (`gcs`), and the
    /// forwards that failed.
    pub gcs_forwarded: u64,
    pub gcs_send_errors: u64,
}

/// The key of one link, if it has one.
fn key(s: &SigningParams) -> Result<Option<SecretKey>, KeyFileError> {
    s.key_file.as_deref().map(keyfile::load_key).transpose()
}

fn timestamp_file(s: &SigningParams, key_file: &Path) -> TimestampFile {
    match &s.timestamp_file {
        Some(p) => TimestampFile::new(p.clone()),
        None => TimestampFile::beside(key_file),
    }
}

impl AutopilotLink {
    /// Validates the parameters, loads the keys and opens `params.connection`.
    pub fn open(params: &AutopilotParams) -> Result<Self, LinkError> {
        params.validate()?;
        let endpoint = Endpoint::parse(&params.connection).map_err(|reason| ParamsError {
            key: "connection",
            reason,
        })?;
        let fc_key = key(&params.signing)?;
        let signed_up_to = Arc::new(AtomicU64::new(0));
        let (signer, persist) = match (&fc_key, &params.signing.key_file) {
            (Some(k), Some(key_file)) if params.signing.sign_outgoing => {
                let file = timestamp_file(&params.signing, key_file);
                let signer = Signer::new(k.clone(), params.signing.link_id, file.load_floor()?);
                // Written once now, so that an unwritable folder is found before the flight.
                file.store(signer.last_timestamp().max(timestamp_now()))?;
                signed_up_to.store(signer.last_timestamp(), Ordering::Relaxed);
                let persist = TimestampKeeper {
                    file,
                    last: Arc::clone(&signed_up_to),
                    next_ns: 0,
                };
                (Some(signer), Some(persist))
            }
            _ => (None, None),
        };
        let fc = SourcePolicy {
            verifier: fc_key.map(Verifier::new),
            require_signed: params.signing.require,
        };
        let actor = SourcePolicy {
            verifier: key(&params.actor_signing)?.map(Verifier::new),
            require_signed: params.actor_signing.require,
        };
        let gate = Gate::new(
            GateConfig {
                fc_system: params.target_system,
                fc_component: params.target_component,
                gimbal_component: mavlink_conventions::ids::COMP_GIMBAL,
                actor_system: params.actor_gps_system_id,
                lock_addresses: endpoint.learns_peer(),
                peer_silence_ns: (params.peer_silence_s * 1e9) as u64,
            },
            fc,
            actor,
        );
        let gcs = match &params.gcs {
            Some(g) => {
                // Follow Me's own gate: no flight controller can be matched (system 0 sends
                // nothing), the actor's system and signing policy as on the link.
                let follow_me = match params.gcs_follow_me {
                    true => Some(Gate::new(
                        GateConfig {
                            fc_system: 0,
                            fc_component: 0,
                            gimbal_component: 0,
                            actor_system: params.actor_gps_system_id,
                            lock_addresses: true,
                            peer_silence_ns: (params.peer_silence_s * 1e9) as u64,
                        },
                        SourcePolicy {
                            verifier: None,
                            require_signed: true,
                        },
                        SourcePolicy {
                            verifier: key(&params.actor_signing)?.map(Verifier::new),
                            require_signed: params.actor_signing.require,
                        },
                    )),
                    false => None,
                };
                Some(
                    crate::gcs::GcsForward::open(g, follow_me)
                        .map_err(|reason| ParamsError { key: "gcs", reason })?,
                )
            }
            None => None,
        };
        let peer = Arc::new(Mutex::new(None));
        let (rx_half, tx) = transport::open(&params.connection, &endpoint, peer.clone())?;
        let (queue, rx) = mpsc::sync_channel(QUEUE_LEN);
        let stop = Arc::new(AtomicBool::new(false));
        let shared = Arc::new(Mutex::new(Shared::default()));
        let receiver = RxThread {
            gate,
            peer,
            queue,
            shared: shared.clone(),
            stop: stop.clone(),
            persist,
            gcs,
            fc_system: params.target_system,
        };
        let rx_thread = std::thread::Builder::new()
            .name("mavlink-rx".into())
            .spawn(move || receiver.run(rx_half))
            .map_err(|source| OpenError {
                connection: params.connection.clone(),
                source,
            })?;
        info!(
            connection = %params.connection,
            signing = params.signing.key_file.is_some(),
            require_signed = params.signing.require,
            actor_require_signed = params.actor_signing.require,
            "autopilot link open"
        );
        Ok(Self {
            session: Session::new(params, monotonic_ns()),
            tx,
            rx,
            shared,
            stop,
            rx_thread: Some(rx_thread),
            signer,
            signed_up_to,
            sequence: 0,
            unsent: 0,
            last_send_error: None,
        })
    }

    /// Takes in what arrived, offers the latest trajectory and gimbal command (either may be
    /// `None`: the previous ones stay in force while valid), sends what is due at `now_ns`,
    /// and returns the bus messages to publish.
    pub fn tick(
        &mut self,
        now_ns: u64,
        trajectory: Option<&Trajectory>,
        gimbal_cmd: Option<&GimbalCmd>,
    ) -> LinkOutput {
        let mut out = LinkOutput::default();
        loop {
            match self.rx.try_recv() {
                Ok(r) => self.session.receive(r.t_ns, &r.header, &r.msg, &mut out),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    self.session.io_error();
                    break;
                }
            }
        }
        if let Some(t) = trajectory {
            self.session.set_trajectory(t);
        }
        if let Some(g) = gimbal_cmd {
            self.session.set_gimbal_cmd(g);
        }
        for msg in self.session.tick(now_ns) {
            self.send(&msg);
        }
        if let Some(s) = &self.signer {
            self.signed_up_to
                .store(s.last_timestamp(), Ordering::Relaxed);
        }
        out
    }

    fn send(&mut self, msg: &MavMessage) {
        let header = MavHeader {
            sequence: self.sequence,
            ..self.session.header()
        };
        self.sequence = self.sequence.wrapping_add(1);
        let frame = signing::encode(header, msg, self.signer.as_mut(), timestamp_now());
        match self.tx.send(frame.raw_bytes()) {
            Ok(true) => {}
            // udpin before the flight controller's first HEARTBEAT: nobody to send to.
            Ok(false) => self.unsent += 1,
            Err(e) => {
                self.session.send_failed();
                self.last_send_error = Some(e.kind());
            }
        }
    }

    /// Why the last failed send failed, if one has (the count is the counters' `tx_errors`).
    pub fn last_send_error(&self) -> Option<std::io::ErrorKind> {
        self.last_send_error
    }

    /// The protocol's counters.
    pub fn counters(&self) -> LinkCounters {
        self.session.counters()
    }

    /// The receive thread's and the sender's counters.
    pub fn transport_counters(&self) -> TransportCounters {
        let shared = self.shared.lock().unwrap_or_else(|p| p.into_inner());
        TransportCounters {
            gate: shared.gate,
            rx_queue_full: shared.queue_full,
            rx_io_errors: shared.io_errors,
            tx_no_peer: self.unsent,
            gcs_forwarded: shared.gcs_forwarded,
            gcs_send_errors: shared.gcs_send_errors,
        }
    }

    pub fn session(&self) -> &Session {
        &self.session
    }
}

impl Drop for AutopilotLink {
    fn drop(&mut self) {
        if let Some(s) = &self.signer {
            self.signed_up_to
                .store(s.last_timestamp(), Ordering::Relaxed);
        }
        // Reads time out, so the receive thread ends within transport::READ_TIMEOUT, after
        // keeping the last signing timestamp.
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.rx_thread.take() {
            let _ = t.join();
        }
    }
}

/// Keeps the signer's last timestamp in its file about once a second, from the receive
/// thread.
struct TimestampKeeper {
    file: TimestampFile,
    last: Arc<AtomicU64>,
    next_ns: u64,
}

impl TimestampKeeper {
    /// Writes when a period has passed, or always with `now_ns = u64::MAX` (the last write).
    fn keep(&mut self, now_ns: u64) {
        if now_ns < self.next_ns {
            return;
        }
        self.next_ns = now_ns.saturating_add(PERSIST_PERIOD_NS);
        if let Err(e) = self.file.store(self.last.load(Ordering::Relaxed)) {
            warn!(%e, "cannot keep the signing timestamp");
        }
    }
}

/// The receive thread: reads, gates, queues.
struct RxThread {
    gate: Gate,
    /// Where replies go on `udpin`: the gate's flight-controller lock, published.
    peer: Arc<Mutex<Option<SocketAddr>>>,
    queue: SyncSender<Received>,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    persist: Option<TimestampKeeper>,
    /// Where the flight controller's accepted messages are forwarded, if anywhere.
    gcs: Option<crate::gcs::GcsForward>,
    fc_system: u8,
}

impl RxThread {
    fn run(mut self, rx: RxHalf) {
        match rx {
            RxHalf::Udp(socket) => self.datagrams(&socket),
            RxHalf::Stream(stream) => self.stream(stream),
        }
        if let Some(p) = &mut self.persist {
            p.keep(u64::MAX);
        }
    }

    /// Between reads (at least every transport::READ_TIMEOUT): the signing timestamp, and the
    /// ground station's Follow Me fixes.
    fn housekeeping(&mut self) {
        if let Some(p) = &mut self.persist {
            p.keep(monotonic_ns());
        }
        let fixes = match &mut self.gcs {
            Some(g) => g.follow_me(monotonic_ns(), timestamp_now()),
            None => return,
        };
        if !fixes.is_empty() {
            self.publish(monotonic_ns(), fixes);
        }
    }

    fn datagrams(&mut self, socket: &std::net::UdpSocket) {
        let mut buf = [0u8; 2048];
        while !self.stop.load(Ordering::Relaxed) {
            self.housekeeping();
            let (n, from) = match socket.recv_from(&mut buf) {
                Ok(r) => r,
                Err(e) if is_timeout(&e) => continue,
                Err(_) => {
                    // For example ICMP "connection refused" on udpout before the peer listens.
                    self.shared_mut().io_errors += 1;
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                }
            };
            let now_ns = monotonic_ns();
            let mut accepted = Vec::new();
            self.gate
                .datagram(now_ns, timestamp_now(), Some(from), &buf[..n], |h, m| {
                    accepted.push((h, m))
                });
            self.publish(now_ns, accepted);
        }
    }

    fn stream(&mut self, stream: Box<dyn std::io::Read + Send>) {
        let mut reader = MavlinkReader::new(stream);
        while !self.stop.load(Ordering::Relaxed) {
            self.housekeeping();
            let raw = match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => raw,
                Err(mavlink::error::MessageReadError::Io(e)) if is_timeout(&e) => continue,
                Err(mavlink::error::MessageReadError::Io(_)) => {
                    self.shared_mut().io_errors += 1;
                    std::thread::sleep(Duration::from_millis(100));
                    continue;
                }
                Err(mavlink::error::MessageReadError::Parse(_)) => continue,
            };
            let now_ns = monotonic_ns();
            self.gate.counters.datagrams += 1;
            let accepted = self.gate.frame(now_ns, timestamp_now(), None, &raw);
            self.publish(now_ns, accepted.into_iter().collect());
        }
    }

    fn shared_mut(&self) -> std::sync::MutexGuard<'_, Shared> {
        self.shared.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Queues what passed, then publishes the counters and the locked peer.
    fn publish(&mut self, t_ns: u64, accepted: Vec<(MavHeader, MavMessage)>) {
        let mut full = 0;
        if let Some(g) = &mut self.gcs {
            for (header, msg) in &accepted {
                if header.system_id == u32::from(self.fc_system) {
                    g.forward(header, msg);
                }
            }
        }
        for (header, msg) in accepted {
            let item = Received {
                t_ns,
                header,
                msg: Box::new(msg),
            };
            match self.queue.try_send(item) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) => full += 1,
                Err(TrySendError::Disconnected(_)) => self.stop.store(true, Ordering::Relaxed),
            }
        }
        let gate = self.gate.counters;
        let mut shared = self.shared_mut();
        shared.gate = gate;
        shared.queue_full += full;
        if let Some(g) = &self.gcs {
            shared.gcs_forwarded = g.sent;
            shared.gcs_send_errors = g.send_errors;
        }
        drop(shared);
        if let Some(p) = self.gate.fc_peer() {
            *self.peer.lock().unwrap_or_else(|p| p.into_inner()) = Some(p);
        }
    }
}

fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_a_bad_connection_names_it() {
        let params = AutopilotParams {
            connection: "serial:/dev/does-not-exist:57600".into(),
            ..Default::default()
        };
        let e = AutopilotLink::open(&params)
            .err()
            .expect("fails")
            .to_string();
        assert!(e.contains("/dev/does-not-exist"), "{e}");
        assert!(e.contains("connection"), "{e}");
    }
}

//! The gate every received frame passes before the link believes it: the sender must be the
//! flight controller (its system and component) or the actor's GPS module (its system); where
//! signing is required it must be signed with that link's key and fresh; on `udpin` it must
//! come from the address the link locked onto. Everything else is dropped here, in the receive
//! thread, and counted by reason, so a flood never reaches the protocol and never changes
//! where replies go.
//!
//! The lock (one per source): the flight controller's address is that of its first valid
//! HEARTBEAT, or of its first frame signed with the key; unsigned frames before that are
//! dropped (`before_lock`). A HEARTBEAT from another
//! address moves the lock only when it is signed with the key, or when the locked address has
//! been silent for `peer_silence_s` (a flight controller rebooted onto a new port); either is
//! logged. The actor's module locks onto the address of its first accepted frame; a frame the
//! actor signed is accepted from any address (it proves itself), an unsigned one only from
//! the locked address.
//!
//! Pure: time and addresses come from the caller.

use std::net::SocketAddr;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MAVLinkMessageRaw, MavHeader, Message};
use mavlink_conventions::signing::{Refusal, Verdict, Verifier};
use tracing::{info, warn};

/// Frames refused or absorbed by the gate, by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GateCounters {
    /// Datagrams (or stream reads) seen.
    pub datagrams: u64,
    /// Datagrams without one CRC-valid frame.
    pub garbage: u64,
    /// Frames accepted and handed to the protocol.
    pub accepted: u64,
    /// Frames from a system or component the link does not listen to.
    pub foreign_system: u64,
    /// Frames from an address other than the locked one.
    pub foreign_address: u64,
    /// Flight-controller frames before its first HEARTBEAT fixed its address.
    pub before_lock: u64,
    /// Unsigned MAVLink 2 frames where signing is required.
    pub unsigned: u64,
    /// MAVLink 1 frames where signing is required (MAVLink 1 cannot be signed).
    pub mavlink1: u64,
    pub bad_signature: u64,
    pub replayed: u64,
    pub stale: u64,
    /// CRC-valid frames that do not decode (an unknown message id, a bad enum value).
    pub undecodable: u64,
    /// The locked address moved (signed HEARTBEAT, or after the peer's silence).
    pub peer_changes: u64,
}

impl GateCounters {
    /// Frames refused for their signature or their lack of one.
    pub fn signing_refusals(&self) -> u64 {
        self.unsigned + self.mavlink1 + self.bad_signature + self.replayed + self.stale
    }
}

/// One sender's signing policy.
#[derive(Debug)]
pub struct SourcePolicy {
    /// `None`: this link does not sign (signatures are not checked).
    pub verifier: Option<Verifier>,
    pub require_signed: bool,
}

/// What the gate lets through.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GateConfig {
    pub fc_system: u8,
    pub fc_component: u8,
    /// The vehicle's gimbal device (MAV_COMP_ID_GIMBAL): its attitude reports are the
    /// flight controller's too, under the same lock and signing policy.
    pub gimbal_component: u8,
    pub actor_system: u8,
    /// Lock onto the senders' addresses (`udpin`); off for fixed peers and byte streams.
    pub lock_addresses: bool,
    pub peer_silence_ns: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    FlightController,
    Actor,
}

#[derive(Debug, Default)]
struct Lock {
    addr: Option<SocketAddr>,
    last_heard_ns: u64,
}

/// The receive-side gate of one link.
#[derive(Debug)]
pub struct Gate {
    config: GateConfig,
    fc: SourcePolicy,
    actor: SourcePolicy,
    fc_lock: Lock,
    actor_lock: Lock,
    pub counters: GateCounters,
}

impl Gate {
    pub fn new(config: GateConfig, fc: SourcePolicy, actor: SourcePolicy) -> Self {
        Self {
            config,
            fc,
            actor,
            fc_lock: Lock::default(),
            actor_lock: Lock::default(),
            counters: GateCounters::default(),
        }
    }

    /// The flight controller's locked address (where replies go on `udpin`).
    pub fn fc_peer(&self) -> Option<SocketAddr> {
        self.fc_lock.addr
    }

    /// One datagram from `from` (`None` on a byte stream) at `now_ns` (monotonic) and
    /// `now_ts` (signing clock): the frames it lets through go to `accept`.
    pub fn datagram(
        &mut self,
        now_ns: u64,
        now_ts: u64,
        from: Option<SocketAddr>,
        bytes: &[u8],
        mut accept: impl FnMut(MavHeader, MavMessage),
    ) {
        self.counters.datagrams += 1;
        let mut frames = 0;
        for raw in mavlink_conventions::signing::frames::<MavMessage>(bytes) {
            frames += 1;
            if let Some((h, m)) = self.frame(now_ns, now_ts, from, &raw) {
                accept(h, m);
            }
        }
        if frames == 0 {
            self.counters.garbage += 1;
        }
    }

    /// One CRC-valid frame: the message if it passes.
    pub fn frame(
        &mut self,
        now_ns: u64,
        now_ts: u64,
        from: Option<SocketAddr>,
        raw: &MAVLinkMessageRaw,
    ) -> Option<(MavHeader, MavMessage)> {
        let c = &self.config;
        let (sys, comp) = (raw.system_id(), raw.component_id());
        let vehicle = comp == c.fc_component || comp == c.gimbal_component;
        let source = if sys == u32::from(c.fc_system) && vehicle {
            Source::FlightController
        } else if sys == u32::from(c.actor_system) {
            Source::Actor
        } else {
            self.counters.foreign_system += 1;
            return None;
        };
        let policy = match source {
            Source::FlightController => &mut self.fc,
            Source::Actor => &mut self.actor,
        };
        let verdict = policy
            .verifier
            .as_mut()
            .map_or(Verdict::Unsigned, |v| v.check(raw, now_ts));
        let signed = match verdict {
            Verdict::Signed => true,
            Verdict::Unsigned if policy.require_signed => {
                match raw {
                    MAVLinkMessageRaw::V1(_) => self.counters.mavlink1 += 1,
                    MAVLinkMessageRaw::V2(_) => self.counters.unsigned += 1,
                }
                return None;
            }
            Verdict::Unsigned => false,
            Verdict::Refused(r) => {
                match r {
                    Refusal::BadSignature => self.counters.bad_signature += 1,
                    Refusal::Replayed => self.counters.replayed += 1,
                    Refusal::Stale => self.counters.stale += 1,
                }
                return None;
            }
        };
        let Ok(msg) = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) else {
            self.counters.undecodable += 1;
            return None;
        };
        if let (true, Some(from)) = (self.config.lock_addresses, from) {
            if !self.admit(source, now_ns, from, signed, &msg) {
                return None;
            }
        }
        self.counters.accepted += 1;
        let header = MavHeader {
            system_id: sys,
            component_id: comp,
            sequence: raw.sequence(),
        };
        Some((header, msg))
    }

    /// The address rule for a frame that passed the signing rule.
    fn admit(
        &mut self,
        source: Source,
        now_ns: u64,
        from: SocketAddr,
        signed: bool,
        msg: &MavMessage,
    ) -> bool {
        let heartbeat = matches!(msg, MavMessage::HEARTBEAT(_));
        let silence_ns = self.config.peer_silence_ns;
        let (lock, name) = match source {
            Source::FlightController => (&mut self.fc_lock, "flight controller"),
            Source::Actor => (&mut self.actor_lock, "actor GPS module"),
        };
        match lock.addr {
            Some(a) if a == from => {}
            None => {
                // A signed frame of any kind proves its sender, so a signed link locks on the
                // first telemetry (a restarted link streams again within a few ms instead of
                // waiting up to a second for the 1 Hz HEARTBEAT, before the vehicle's
                // offboard-loss failsafe); an unsigned one waits for a HEARTBEAT.
                if source == Source::FlightController && !heartbeat && !signed {
                    self.counters.before_lock += 1;
                    return false;
                }
                info!(peer = %from, signed, "MAVLink link locked onto the {name}");
                lock.addr = Some(from);
            }
            Some(old) => {
                let silent = now_ns.saturating_sub(lock.last_heard_ns) > silence_ns;
                let moves = match source {
                    Source::FlightController => heartbeat && (signed || silent),
                    Source::Actor => signed || (heartbeat && silent),
                };
                if !moves {
                    self.counters.foreign_address += 1;
                    return false;
                }
                self.counters.peer_changes += 1;
                warn!(
                    old = %old,
                    new = %from,
                    signed,
                    silent_s = now_ns.saturating_sub(lock.last_heard_ns) as f64 * 1e-9,
                    "MAVLink {name} moved to a new address"
                );
                lock.addr = Some(from);
            }
        }
        lock.last_heard_ns = now_ns;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    };
    use mavlink_conventions::signing::{encode, SecretKey, Signer};

    const TS: u64 = 60_000_000_000;
    const S: u64 = 1_000_000_000;

    fn addr(port: u16) -> Option<SocketAddr> {
        Some(SocketAddr::from(([127, 0, 0, 1], port)))
    }

    fn key(b: u8) -> SecretKey {
        SecretKey::from_bytes([b; 32])
    }

    fn gate(sign: Option<u8>, require: bool) -> Gate {
        let config = GateConfig {
            fc_system: 1,
            fc_component: 1,
            gimbal_component: 154,
            actor_system: 42,
            lock_addresses: true,
            peer_silence_ns: 5 * S,
        };
        let policy = || SourcePolicy {
            verifier: sign.map(|b| Verifier::new(key(b))),
            require_signed: require,
        };
        Gate::new(config, policy(), policy())
    }

    fn bytes(sys: u8, comp: u8, msg: &MavMessage, signer: Option<&mut Signer>) -> Vec<u8> {
        let h = MavHeader {
            system_id: sys.into(),
            component_id: comp,
            sequence: 0,
        };
        encode(h, msg, signer, TS).raw_bytes().to_vec()
    }

    fn hb() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    fn pos() -> MavMessage {
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA::default())
    }

    fn fix() -> MavMessage {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA::default())
    }

    fn count(g: &mut Gate, t_ns: u64, from: Option<SocketAddr>, b: &[u8]) -> usize {
        let mut n = 0;
        g.datagram(t_ns, TS + t_ns / 10_000, from, b, |_, _| n += 1);
        n
    }

    #[test]
    fn the_link_locks_onto_the_first_heartbeat_and_drops_other_addresses() {
        let mut g = gate(None, false);
        assert_eq!(count(&mut g, 0, addr(1000), &bytes(1, 1, &pos(), None)), 0);
        assert_eq!(g.counters.before_lock, 1);
        assert_eq!(count(&mut g, 1, addr(1000), &bytes(1, 1, &hb(), None)), 1);
        assert_eq!(g.fc_peer(), addr(1000));
        assert_eq!(count(&mut g, 2, addr(1000), &bytes(1, 1, &pos(), None)), 1);
        // Same ids from an attacker's port: dropped, and the replies stay where they were.
        assert_eq!(count(&mut g, 3, addr(6666), &bytes(1, 1, &hb(), None)), 0);
        assert_eq!(count(&mut g, 4, addr(6666), &bytes(1, 1, &pos(), None)), 0);
        assert_eq!(g.counters.foreign_address, 2);
        assert_eq!(g.fc_peer(), addr(1000));
        // Other systems and components, and garbage.
        assert_eq!(count(&mut g, 5, addr(1000), &bytes(7, 1, &hb(), None)), 0);
        assert_eq!(count(&mut g, 5, addr(1000), &bytes(1, 99, &hb(), None)), 0);
        assert_eq!(g.counters.foreign_system, 2);
        // The vehicle's gimbal device is the flight controller's, from its address.
        assert_eq!(count(&mut g, 5, addr(1000), &bytes(1, 154, &hb(), None)), 1);
        assert_eq!(count(&mut g, 5, addr(6666), &bytes(1, 154, &hb(), None)), 0);
        assert_eq!(count(&mut g, 6, addr(6666), &[0xFD; 40]), 0);
        assert_eq!(g.counters.garbage, 1);
    }

    #[test]
    fn an_unsigned_heartbeat_moves_the_lock_only_after_the_peer_fell_silent() {
        let mut g = gate(None, false);
        count(&mut g, 0, addr(1000), &bytes(1, 1, &hb(), None));
        assert_eq!(
            count(&mut g, 4 * S, addr(2000), &bytes(1, 1, &hb(), None)),
            0
        );
        assert_eq!(g.fc_peer(), addr(1000));
        assert_eq!(
            count(&mut g, 6 * S, addr(2000), &bytes(1, 1, &hb(), None)),
            1
        );
        assert_eq!(g.fc_peer(), addr(2000));
        assert_eq!(g.counters.peer_changes, 1);
    }

    #[test]
    fn a_frame_signed_with_the_key_locks_at_once_an_unsigned_one_waits_for_a_heartbeat() {
        let mut g = gate(Some(5), false);
        assert_eq!(count(&mut g, 0, addr(1000), &bytes(1, 1, &pos(), None)), 0);
        assert_eq!(g.counters.before_lock, 1);
        assert_eq!(g.fc_peer(), None);
        let mut fc = Signer::new(key(5), 0, 0);
        assert_eq!(
            count(&mut g, 1, addr(1000), &bytes(1, 1, &pos(), Some(&mut fc))),
            1
        );
        assert_eq!(g.fc_peer(), addr(1000));
        // Signed with another key: never a lock, nor a move.
        let mut g = gate(Some(5), false);
        let mut forger = Signer::new(key(6), 0, 0);
        assert_eq!(
            count(
                &mut g,
                1,
                addr(6666),
                &bytes(1, 1, &pos(), Some(&mut forger))
            ),
            0
        );
        assert_eq!(g.fc_peer(), None);
    }

    #[test]
    fn a_signed_heartbeat_moves_the_lock_at_once() {
        let mut g = gate(Some(5), false);
        let mut fc = Signer::new(key(5), 0, 0);
        count(&mut g, 0, addr(1000), &bytes(1, 1, &hb(), Some(&mut fc)));
        assert_eq!(
            count(&mut g, S, addr(2000), &bytes(1, 1, &hb(), Some(&mut fc))),
            1
        );
        assert_eq!(g.fc_peer(), addr(2000));
        // Signed with another key: refused whatever `require` says.
        let mut forger = Signer::new(key(6), 0, 0);
        assert_eq!(
            count(
                &mut g,
                S,
                addr(3000),
                &bytes(1, 1, &hb(), Some(&mut forger))
            ),
            0
        );
        assert_eq!(g.counters.bad_signature, 1);
        assert_eq!(g.fc_peer(), addr(2000));
    }

    #[test]
    fn required_signing_refuses_unsigned_mavlink1_and_replayed_frames_by_reason() {
        let mut g = gate(Some(5), true);
        let mut fc = Signer::new(key(5), 0, 0);
        let signed_hb = bytes(1, 1, &hb(), Some(&mut fc));
        assert_eq!(count(&mut g, 0, addr(1000), &signed_hb), 1);
        assert_eq!(count(&mut g, 1, addr(1000), &signed_hb), 0, "replay");
        assert_eq!(count(&mut g, 2, addr(1000), &bytes(1, 1, &pos(), None)), 0);
        let mut v1 = Vec::new();
        let h = MavHeader {
            system_id: 42,
            component_id: 220,
            sequence: 0,
        };
        mavlink::write_versioned_msg(&mut v1, mavlink::MavlinkVersion::V1, h, &fix()).unwrap();
        assert_eq!(count(&mut g, 3, addr(1000), &v1), 0);
        let c = g.counters;
        assert_eq!((c.replayed, c.unsigned, c.mavlink1), (1, 1, 1));
        assert_eq!(c.signing_refusals(), 3);
    }

    #[test]
    fn signed_actor_fixes_come_from_anywhere_unsigned_ones_only_from_its_address() {
        let mut g = gate(Some(9), false);
        let mut actor = Signer::new(key(9), 0, 0);
        assert_eq!(
            count(&mut g, 0, addr(1000), &bytes(42, 220, &fix(), None)),
            1
        );
        assert_eq!(
            count(&mut g, 1, addr(7777), &bytes(42, 220, &fix(), None)),
            0
        );
        assert_eq!(
            count(
                &mut g,
                2,
                addr(7777),
                &bytes(42, 220, &fix(), Some(&mut actor))
            ),
            1
        );
        assert_eq!(g.counters.foreign_address, 1);
    }

    #[test]
    fn without_an_address_lock_streams_pass_on_ids_and_signatures_alone() {
        let mut g = gate(None, false);
        g.config.lock_addresses = false;
        assert_eq!(count(&mut g, 0, None, &bytes(1, 1, &pos(), None)), 1);
        assert_eq!(count(&mut g, 0, None, &bytes(3, 1, &pos(), None)), 0);
    }
}

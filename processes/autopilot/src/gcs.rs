//! Forwarding to a ground station: what the flight controller says, after the link's gate
//! accepted it, re-sent to `gcs = "udpout:HOST:PORT"` from the receive thread, so that
//! QGroundControl beside CinePilot shows the vehicle as it would on its own link.
//!
//! The other direction carries one thing only, and only when `gcs_follow_me` asks for it: the
//! ground station's FOLLOW_TARGET (QGroundControl's Follow Me), through a gate of its own that
//! knows no flight controller (a GCS claiming to be one is dropped) and applies the actor's
//! signing policy. A failed send is counted, never waited on (the receive thread must keep up
//! with the flight controller).

use std::net::{SocketAddr, UdpSocket};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};

use crate::gate::Gate;
use crate::transport::Endpoint;

/// The GCS address of a `udpout:HOST:PORT` string; the error says what is wrong.
pub fn gcs_address(s: &str) -> Result<SocketAddr, String> {
    match Endpoint::parse(s)? {
        Endpoint::UdpOut(a) => Ok(a),
        _ => Err(format!(
            "'{s}': a ground station is forwarded to over UDP: udpout:HOST:PORT (QGroundControl listens on 14550)"
        )),
    }
}

/// The forwarding socket and what it sent.
pub struct GcsForward {
    socket: UdpSocket,
    to: SocketAddr,
    pub sent: u64,
    pub send_errors: u64,
    /// Follow Me: the gate FOLLOW_TARGET passes (None: nothing from the GCS is read).
    follow_me: Option<Gate>,
    /// Messages from the GCS that are not Follow Me fixes, dropped.
    pub dropped: u64,
}

impl GcsForward {
    /// Forwards to `gcs`; with a `follow_me` gate, also reads Follow Me fixes from it.
    pub fn open(gcs: &str, follow_me: Option<Gate>) -> Result<Self, String> {
        let to = gcs_address(gcs)?;
        let bind: SocketAddr = if to.is_ipv4() {
            "0.0.0.0:0".parse().expect("address")
        } else {
            "[::]:0".parse().expect("address")
        };
        let socket = UdpSocket::bind(bind).map_err(|e| format!("gcs '{gcs}': {e}"))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| format!("gcs '{gcs}': {e}"))?;
        Ok(Self {
            socket,
            to,
            sent: 0,
            send_errors: 0,
            follow_me,
            dropped: 0,
        })
    }

    /// The Follow Me fixes that arrived since the last call (none without `gcs_follow_me`).
    pub fn follow_me(&mut self, now_ns: u64, now_ts: u64) -> Vec<(MavHeader, MavMessage)> {
        let Some(gate) = &mut self.follow_me else {
            return Vec::new();
        };
        let (mut buf, mut out) = ([0u8; 2048], Vec::new());
        // Bounded: a flood from the GCS cannot keep the receive thread from its link.
        for _ in 0..64 {
            let Ok((n, from)) = self.socket.recv_from(&mut buf) else {
                break;
            };
            let dropped = &mut self.dropped;
            gate.datagram(now_ns, now_ts, Some(from), &buf[..n], |h, m| {
                if matches!(m, MavMessage::FOLLOW_TARGET(_)) {
                    out.push((h, m));
                } else {
                    *dropped += 1;
                }
            });
        }
        out
    }

    /// Sends `msg` with the sender's own header (system, component, sequence).
    pub fn forward(&mut self, header: &MavHeader, msg: &MavMessage) {
        let mut buf = Vec::with_capacity(280);
        if mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, *header, msg).is_err() {
            self.send_errors += 1;
            return;
        }
        match self.socket.send_to(&buf, self.to) {
            Ok(_) => self.sent += 1,
            // Nobody listening (ICMP refused) or the socket buffer full: the GCS misses one.
            Err(_) => self.send_errors += 1,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::Message as _;

    #[test]
    fn only_a_udpout_endpoint_is_a_ground_station() {
        assert!(gcs_address("udpout:127.0.0.1:14550").is_ok());
        let e = gcs_address("udpin:0.0.0.0:14550").unwrap_err();
        assert!(e.contains("udpout:HOST:PORT"), "{e}");
        assert!(gcs_address("qgc").is_err());
    }

    #[test]
    fn a_forwarded_message_arrives_as_the_flight_controller_sent_it() {
        let gcs = UdpSocket::bind("127.0.0.1:0").unwrap();
        gcs.set_read_timeout(Some(std::time::Duration::from_secs(2)))
            .unwrap();
        let port = gcs.local_addr().unwrap().port();
        let mut f = GcsForward::open(&format!("udpout:127.0.0.1:{port}"), None).unwrap();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 42,
        };
        let hb = MavMessage::HEARTBEAT(Default::default());
        f.forward(&header, &hb);
        let mut buf = [0u8; 300];
        let n = gcs.recv(&mut buf).unwrap();
        let frames: Vec<_> =
            mavlink_conventions::signing::frames::<MavMessage>(&buf[..n]).collect();
        assert_eq!(frames.len(), 1);
        let f0 = &frames[0];
        assert_eq!(
            (f0.system_id(), f0.component_id(), f0.sequence()),
            (1, 1, 42)
        );
        let m = MavMessage::parse(f0.version(), f0.message_id(), f0.payload()).unwrap();
        assert_eq!(m, hb);
        assert_eq!(f.sent, 1);
    }

    #[test]
    fn only_follow_target_from_the_actor_s_system_comes_back_from_the_gcs() {
        use crate::gate::{GateConfig, SourcePolicy};
        let gate = Gate::new(
            GateConfig {
                fc_system: 0,
                fc_component: 0,
                gimbal_component: 0,
                actor_system: 255,
                lock_addresses: true,
                peer_silence_ns: 1_000_000_000,
            },
            SourcePolicy {
                verifier: None,
                require_signed: true,
            },
            SourcePolicy {
                verifier: None,
                require_signed: false,
            },
        );
        let qgc = UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = qgc.local_addr().unwrap().port();
        let mut f = GcsForward::open(&format!("udpout:127.0.0.1:{port}"), Some(gate)).unwrap();
        let ours = f.socket.local_addr().unwrap();
        let send = |system_id: u32, msg: &MavMessage| {
            let header = MavHeader {
                system_id,
                component_id: 190,
                sequence: 0,
            };
            let mut buf = Vec::new();
            mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, msg).unwrap();
            qgc.send_to(&buf, ours).unwrap();
        };
        let follow =
            MavMessage::FOLLOW_TARGET(mavlink::dialects::ardupilotmega::FOLLOW_TARGET_DATA {
                est_capabilities: 1,
                lat: 473_977_000,
                lon: 85_456_000,
                ..Default::default()
            });
        send(255, &MavMessage::HEARTBEAT(Default::default()));
        send(1, &follow); // a GCS posing as the flight controller's system
        send(255, &MavMessage::COMMAND_LONG(Default::default()));
        send(255, &follow);
        std::thread::sleep(std::time::Duration::from_millis(50));
        let got = f.follow_me(0, 0);
        assert_eq!(got.len(), 1, "{got:?}");
        assert_eq!(got[0].0.system_id, 255);
        assert_eq!(f.dropped, 2, "the HEARTBEAT and the command");
    }
}

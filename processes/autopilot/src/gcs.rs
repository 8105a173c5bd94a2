//! Forwarding to a ground station: what the flight controller says, after the link's gate
//! accepted it, re-sent to `gcs = "udpout:HOST:PORT"` from the receive thread, so that
//! QGroundControl beside CinePilot shows the vehicle as it would on its own link.
//!
//! One direction only: the GCS's messages are not read. A failed send is counted, never waited
//! on (the receive thread must keep up with the flight controller).

use std::net::{SocketAddr, UdpSocket};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavHeader, MavlinkVersion};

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
}

impl GcsForward {
    pub fn open(gcs: &str) -> Result<Self, String> {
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
        })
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
        let mut f = GcsForward::open(&format!("udpout:127.0.0.1:{port}")).unwrap();
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 42,
        };
        let hb = MavMessage::HEARTBEAT(Default::default());
        f.forward(&header, &hb);
        let mut buf = [0u8; 300];
        let n = gcs.recv(&mut buf).unwrap();
        let frames: Vec<_> = mav_conventions::signing::frames::<MavMessage>(&buf[..n]).collect();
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
}

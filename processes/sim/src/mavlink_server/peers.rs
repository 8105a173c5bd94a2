//! The UDP side of the server, as PX4 handles its MAVLink peers: one bound socket that answers
//! every address that has sent to it (PX4's udpin behaviour), plus an optional fixed `udpout`
//! address sent to from the start (MAVSDK's listening mode, `udpin://0.0.0.0:14540`).
//! Every message goes to all peers, with one sequence counter per sending component, signed
//! with its system's key when it has one.

use std::collections::HashMap;
use std::io;
use std::net::{SocketAddr, UdpSocket};

use mavlink::dialects::common::MavMessage;
use mavlink::MavHeader;
use mavlink_conventions::signing::{self, timestamp_now, Signer};
use tracing::info;

/// The socket and the peers heard so far.
pub struct UdpPeers {
    socket: UdpSocket,
    udpout: Option<SocketAddr>,
    peers: Vec<SocketAddr>,
    sequence: HashMap<(u8, u8), u8>,
    /// Per sending system, its signer (the vehicle's key, the actor module's key).
    signers: HashMap<u8, Signer>,
    /// Datagrams sent (one per peer and message).
    pub tx_messages: u64,
    /// Messages that did not encode, datagrams that did not go out.
    pub tx_errors: u64,
}

impl UdpPeers {
    /// Binds `bind`, non-blocking.
    pub fn bind(bind: SocketAddr, udpout: Option<SocketAddr>) -> io::Result<Self> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            udpout,
            peers: Vec::new(),
            sequence: HashMap::new(),
            signers: HashMap::new(),
            tx_messages: 0,
            tx_errors: 0,
        })
    }

    /// Signs everything `system_id` sends from now on.
    pub fn sign_as(&mut self, system_id: u8, signer: Signer) {
        self.signers.insert(system_id, signer);
    }

    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The next datagram waiting, into `buf`: its length, `None` once none is left. Its
    /// sender becomes a peer.
    pub fn recv(&mut self, buf: &mut [u8]) -> Option<usize> {
        loop {
            let (n, from) = match self.socket.recv_from(buf) {
                Ok(r) => r,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return None,
                Err(_) => continue, // ICMP errors from a departed peer
            };
            if !self.peers.contains(&from) && Some(from) != self.udpout {
                info!(%from, "new MAVLink peer");
                self.peers.push(from);
            }
            return Some(n);
        }
    }

    /// Sends `msg` as MAVLink 2 from (`system_id`, `component_id`) to every peer.
    pub fn send(&mut self, system_id: u8, component_id: u8, msg: &MavMessage) {
        let seq = self.sequence.entry((system_id, component_id)).or_insert(0);
        let header = MavHeader {
            system_id: system_id as u32,
            component_id,
            sequence: *seq,
        };
        *seq = seq.wrapping_add(1);
        let signer = self.signers.get_mut(&system_id);
        let frame = signing::encode(header, msg, signer, timestamp_now());
        for peer in self.peers.iter().chain(self.udpout.iter()) {
            match self.socket.send_to(frame.raw_bytes(), peer) {
                Ok(_) => self.tx_messages += 1,
                Err(_) => self.tx_errors += 1,
            }
        }
    }
}

//! The copying baseline of `bench ipc`: the same messages over a Unix domain stream socket, so
//! every payload is copied into the kernel by the sender and out of it by the receiver. The
//! receiver blocks in `read`, so its wake-up is event-driven as on the iceoryx2 side.

use super::iox::{fill_byte, Sample, PEER_TIMEOUT};
use shared_types::monotonic_ns;
use std::io::{Read, Write};
use std::os::unix::net::UnixStream;

/// [bytes] the header in front of each payload: send time [ns], message index, payload length.
const HEAD: usize = 24;

/// The sending side, with a buffer for the largest payload.
pub struct Sender {
    stream: UnixStream,
    buf: Vec<u8>,
}

impl Sender {
    pub fn new(stream: UnixStream, max_bytes: usize) -> Result<Self, String> {
        stream
            .set_read_timeout(Some(PEER_TIMEOUT))
            .map_err(|e| e.to_string())?;
        Ok(Self {
            stream,
            buf: vec![0; max_bytes],
        })
    }

    /// Writes message `index` of `bytes` into the sender's buffer, calls `ready` (the pacing
    /// wait), stamps the send time and writes header and payload; returns once the receiver
    /// acknowledged.
    pub fn send(&mut self, bytes: usize, index: u64, ready: impl FnOnce()) -> Result<(), String> {
        self.buf[..bytes].fill(fill_byte(index));
        ready();
        let mut head = [0u8; HEAD];
        head[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        head[8..16].copy_from_slice(&index.to_le_bytes());
        head[16..24].copy_from_slice(&(bytes as u64).to_le_bytes());
        let io = |e: std::io::Error| format!("unix socket: {e}");
        self.stream.write_all(&head).map_err(io)?;
        self.stream.write_all(&self.buf[..bytes]).map_err(io)?;
        let mut ack = [0u8; 1];
        self.stream.read_exact(&mut ack).map_err(io)?;
        Ok(())
    }
}

/// The receiving side: reads messages until the sender closes the socket; returns the samples in
/// arrival order and the number of messages whose content was wrong.
pub fn receive(mut stream: UnixStream, max_bytes: usize) -> Result<(Vec<Sample>, u64), String> {
    stream
        .set_read_timeout(Some(PEER_TIMEOUT))
        .map_err(|e| e.to_string())?;
    let mut buf = vec![0u8; max_bytes];
    let mut head = [0u8; HEAD];
    let mut samples = Vec::new();
    let mut bad = 0u64;
    let word = |b: &[u8]| u64::from_le_bytes(b.try_into().expect("8 bytes"));
    while stream.read_exact(&mut head).is_ok() {
        let (t_send_ns, index, len) = (word(&head[..8]), word(&head[8..16]), word(&head[16..]));
        let len = (len as usize).clamp(1, max_bytes);
        stream
            .read_exact(&mut buf[..len])
            .map_err(|e| format!("unix socket: {e}"))?;
        let now = monotonic_ns();
        let fill = fill_byte(index);
        if buf[0] != fill || buf[len - 1] != fill {
            bad += 1;
        }
        samples.push((index, now.saturating_sub(t_send_ns)));
        stream
            .write_all(&[1])
            .map_err(|e| format!("unix socket: {e}"))?;
    }
    Ok((samples, bad))
}

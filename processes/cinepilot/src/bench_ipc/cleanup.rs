//! Leaves nothing behind: `bench ipc` removes its receiving process, its socket file and every
//! iceoryx2 file of its private domain on every exit path, errors and panics included, so a
//! failed run does not leak shared memory.

use std::path::PathBuf;
use std::process::Child;

/// Removes, on every exit path, what the bench created: the receiving process, the socket file
/// and every iceoryx2 file of the bench's private domain (a crashed peer leaves its own behind).
pub struct Cleanup {
    pub domain: String,
    pub socket: PathBuf,
    pub peer: Option<Child>,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        if let Some(peer) = &mut self.peer {
            if !matches!(peer.try_wait(), Ok(Some(_))) {
                let _ = peer.kill();
                let _ = peer.wait();
            }
        }
        let _ = std::fs::remove_file(&self.socket);
        // The bench's own ports are closed by now (this guard is created first, so it is
        // dropped last); a peer that was killed leaves its node, which goes with the domain.
        let cleaned = harness::clean::clean_domain(&self.domain);
        if !cleaned.domain_removed {
            eprintln!("cinepilot bench ipc: shared memory not fully removed: {cleaned}");
        }
    }
}

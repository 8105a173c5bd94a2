//! Leaves nothing behind: `bench ipc` removes its receiving process, its socket file and every
//! iceoryx2 file of its private domain on every exit path, errors and panics included, so a
//! failed run does not leak shared memory.

use std::path::{Path, PathBuf};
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
        if let Ok(config) = harness::bus::domain_config(&self.domain) {
            let root = PathBuf::from(config.global.root_path().to_string());
            for dir in [Path::new("/dev/shm"), root.as_path()] {
                remove_prefixed(dir, &self.domain);
            }
        }
    }
}

/// Deletes files under `dir` whose name starts with `prefix`, and the directories they leave
/// empty (a dead node's own directory); never anything else.
fn remove_prefixed(dir: &Path, prefix: &str) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let mut removed = false;
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            if remove_prefixed(&path, prefix) {
                let _ = std::fs::remove_dir(&path);
            }
        } else if entry.file_name().to_string_lossy().starts_with(prefix) {
            removed |= std::fs::remove_file(&path).is_ok();
        }
    }
    removed
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_files_with_the_prefix_and_the_directories_they_emptied_are_removed() {
        let root = tempfile::tempdir().unwrap();
        let node = root.path().join("nodes").join("123");
        std::fs::create_dir_all(&node).unwrap();
        let other = root.path().join("other");
        std::fs::create_dir_all(&other).unwrap();
        for f in [
            root.path().join("cinepilot_bench_42_a.data"),
            node.join("cinepilot_bench_42_node.details"),
            root.path().join("cinepilot_bench_420_a.data"),
            other.join("keep"),
        ] {
            std::fs::write(f, b"x").unwrap();
        }
        assert!(remove_prefixed(root.path(), "cinepilot_bench_42_"));
        assert!(!root.path().join("cinepilot_bench_42_a.data").exists());
        assert!(!node.exists(), "the node directory it emptied is gone");
        assert!(root.path().join("cinepilot_bench_420_a.data").exists());
        assert!(other.join("keep").exists());
    }
}

//! Reclaiming the shared memory that dead processes left behind. A process that ends normally
//! removes its node and, as the last user of a service, the service's files; one that is
//! SIGKILLed (or crashes, or loses power) leaves them, and iceoryx2 removes a dead node's files
//! only when a later node of the same domain asks. A domain whose processes all died is never
//! visited again (every `cinepilot sim` and every test has its own), so its files stay for
//! good, and one file per domain (the node counter, `…_node.….global_mgmt` in /dev/shm) stays
//! even after a clean exit. [`clean_all`] finds every domain on the machine from those counter
//! files, removes the stale resources of its dead nodes, and, when no node of it is alive any
//! more, the rest of its files and its counter: the domain is gone.
//!
//! Domain prefixes end in '.' (see [`crate::bus::domain_config`]), so one domain's files are
//! never taken for another's. Prefixes without it (older CinePilot builds, other iceoryx2
//! programs) get their dead nodes cleaned the iceoryx2 way and their counter removed only when
//! no node of theirs is alive, but no sweep by file name.

use crate::bus::Svc;
use iceoryx2::config::Config;
use iceoryx2::node::{NodeState, NodeView};
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";
const COUNTER_SUFFIX: &str = ".global_mgmt";

/// What cleaning one domain did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Cleaned {
    /// The domain (the prefix without its closing '.'; the raw prefix for foreign ones).
    pub domain: String,
    /// Names of the dead nodes whose resources were removed.
    pub dead_nodes: Vec<String>,
    /// Nodes still alive (then the domain is left in place).
    pub alive_nodes: usize,
    /// Files removed besides the dead nodes' own resources.
    pub files_removed: usize,
    /// The whole domain is gone.
    pub domain_removed: bool,
    /// What could not be removed, and why.
    pub failures: Vec<String>,
}

impl Cleaned {
    /// Whether anything was removed.
    pub fn removed_anything(&self) -> bool {
        !self.dead_nodes.is_empty() || self.files_removed > 0 || self.domain_removed
    }
}

impl std::fmt::Display for Cleaned {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "domain '{}': ", self.domain)?;
        if !self.dead_nodes.is_empty() {
            write!(
                f,
                "{} dead node(s) removed ({}); ",
                self.dead_nodes.len(),
                self.dead_nodes.join(", ")
            )?;
        }
        match (self.domain_removed, self.alive_nodes) {
            (true, _) => write!(f, "removed ({} more files)", self.files_removed)?,
            (false, 0) => write!(f, "kept")?,
            (false, n) => write!(f, "in use by {n} live node(s), kept")?,
        }
        for e in &self.failures {
            write!(f, "; {e}")?;
        }
        Ok(())
    }
}

/// The files of `domain` in shared memory and under iceoryx2's root directory: how many, and
/// their bytes.
pub fn domain_files(domain: &str) -> (usize, u64) {
    let prefix = format!("{domain}.");
    let root = PathBuf::from(Config::default().global.root_path().as_string().to_string());
    let (mut n, mut bytes) = (0, 0);
    let mut stack = vec![PathBuf::from(SHM_DIR), root];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(e.path());
            } else if e.file_name().to_string_lossy().starts_with(&prefix) {
                n += 1;
                bytes += e.metadata().map_or(0, |m| m.len());
            }
        }
    }
    (n, bytes)
}

/// The prefix of every file of every domain on the machine, from the node counters in /dev/shm.
pub fn prefixes() -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    let mut out: Vec<String> = entries
        .flatten()
        .filter_map(|e| counter_prefix(&e.file_name().to_string_lossy()).map(str::to_string))
        .collect();
    out.sort();
    out.dedup();
    out
}

/// The prefix of a node-counter file name: `<prefix><40 hex digits>_node.<version>.global_mgmt`.
fn counter_prefix(file: &str) -> Option<&str> {
    let stem = file.strip_suffix(COUNTER_SUFFIX)?;
    let at = stem.rfind("_node.")?;
    let head = &stem[..at];
    let hash_at = head.len().checked_sub(40)?;
    let hash = head.get(hash_at..)?;
    (hash_at > 0 && hash.bytes().all(|b| b.is_ascii_hexdigit())).then(|| &head[..hash_at])
}

/// Cleans every domain on the machine (sparing those just being born); only those where
/// something was removed or went wrong are returned.
pub fn clean_all() -> Vec<Cleaned> {
    prefixes()
        .iter()
        .map(|p| clean_prefix(p, true))
        .filter(|c| c.removed_anything() || !c.failures.is_empty())
        .collect()
}

/// Cleans the domain `domain` (as the processes name it in `system.domain`): the caller owns
/// it (a process at its exit, the launcher after its children ended), so a domain without any
/// node left is removed at once.
pub fn clean_domain(domain: &str) -> Cleaned {
    clean_prefix(&format!("{domain}."), false)
}

/// With `spare_newborn`, a domain without any node whose counter is only seconds old is left
/// alone: a process of someone else's may be about to create its first node in it.
fn clean_prefix(prefix: &str, spare_newborn: bool) -> Cleaned {
    let mut out = Cleaned {
        domain: prefix.strip_suffix('.').unwrap_or(prefix).to_string(),
        ..Cleaned::default()
    };
    let Ok(name) = FileName::new(prefix.as_bytes()) else {
        out.failures.push(format!("'{prefix}' is not a file name"));
        return out;
    };
    let mut config = Config::default();
    config.global.prefix = name;
    let mut undecided = 0;
    let listed = Node::<Svc>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => out.alive_nodes += 1,
            NodeState::Dead(view) => {
                let name = view
                    .details()
                    .as_ref()
                    .map(|d| d.name().to_string())
                    .unwrap_or_else(|| format!("{:?}", view.id()));
                match view.try_remove_stale_resources() {
                    Ok(()) => out.dead_nodes.push(name),
                    Err(e) => out.failures.push(format!("dead node {name}: {e:?}")),
                }
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => undecided += 1,
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        out.failures.push(format!("cannot list its nodes: {e:?}"));
        return out;
    }
    if out.alive_nodes > 0 {
        return out;
    }
    // A domain with no node at all whose counter is new may be being born: its first process
    // between creating the counter and creating its node. Leave it to its owner.
    if spare_newborn
        && out.dead_nodes.is_empty()
        && out.failures.is_empty()
        && undecided == 0
        && counter_is_new(prefix)
    {
        return out;
    }
    // No node is alive: what is left of the domain belongs to no one.
    let root = PathBuf::from(config.global.root_path().as_string().to_string());
    let ours = prefix.ends_with('.');
    for dir in [PathBuf::from(SHM_DIR), root] {
        remove_files(&dir, prefix, ours, &mut out);
    }
    out.domain_removed = out.failures.is_empty() && undecided == 0;
    if undecided > 0 {
        out.failures.push(format!(
            "{undecided} node(s) in an undefined or inaccessible state"
        ));
    }
    out
}

/// [s] how young a node counter must be for its node-less domain to count as being born.
const NEWBORN_S: u64 = 5;

fn counter_is_new(prefix: &str) -> bool {
    std::fs::read_dir(SHM_DIR)
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| counter_prefix(&e.file_name().to_string_lossy()) == Some(prefix))
        .any(|e| {
            e.metadata()
                .and_then(|m| m.modified())
                .is_ok_and(|t| t.elapsed().is_ok_and(|age| age.as_secs() < NEWBORN_S))
        })
}

/// Removes, under `dir` (recursively), the files of `prefix`: with `sweep` every file whose
/// name starts with it, else only the node counter.
fn remove_files(dir: &Path, prefix: &str, sweep: bool, out: &mut Cleaned) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            remove_files(&path, prefix, sweep, out);
            // A node's directory (`nodes/<id>`) goes once it is empty; `nodes` and `services`
            // themselves stay for the other domains.
            if dir.file_name().is_some_and(|n| n == "nodes") {
                let _ = std::fs::remove_dir(&path);
            }
            continue;
        }
        let counter = counter_prefix(&name) == Some(prefix);
        if counter || (sweep && name.starts_with(prefix)) {
            match std::fs::remove_file(&path) {
                Ok(()) => out.files_removed += 1,
                Err(e) => out.failures.push(format!("{}: {e}", path.display())),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn node_counter_names_give_their_domain_prefix_exactly() {
        let h = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        assert_eq!(
            counter_prefix(&format!("cpt_a_1.{h}_node.0_10_0.global_mgmt")),
            Some("cpt_a_1.")
        );
        assert_eq!(
            counter_prefix(&format!("cinepilot_sim_42{h}_node.0_10_0.global_mgmt")),
            Some("cinepilot_sim_42")
        );
        assert_eq!(
            counter_prefix(&format!("{h}_node.0_10_0.global_mgmt")),
            None
        );
        assert_eq!(counter_prefix("cpt_a.1234_node.0_10_0.global_mgmt"), None);
        assert_eq!(counter_prefix(&format!("cpt_a.{h}_node.0_10_0.data")), None);
    }

    #[test]
    fn a_domain_whose_nodes_died_is_removed_whole_and_a_live_one_is_kept() {
        let domain = format!("cpclean_{}", std::process::id());
        let count = || domain_files(&domain).0;
        {
            let bus = crate::Bus::open(&domain, "cleantest").unwrap();
            let _p = bus.publisher::<shared_types::StageStats>().unwrap();
            assert!(count() > 0);
            let kept = clean_domain(&domain);
            assert_eq!(kept.alive_nodes, 1, "{kept}");
            assert!(!kept.domain_removed && kept.files_removed == 0, "{kept}");
        }
        // A clean exit leaves only the node counter; cleaning takes it too.
        assert!(count() >= 1);
        assert!(prefixes().contains(&format!("{domain}.")));
        let gone = clean_domain(&domain);
        assert!(gone.domain_removed, "{gone}");
        assert_eq!(count(), 0, "{gone}");
        assert!(!prefixes().contains(&format!("{domain}.")));
    }
}

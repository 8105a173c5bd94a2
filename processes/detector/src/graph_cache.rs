//! The generated SSD text graph, kept between starts. Generating it parses the whole frozen
//! graph through OpenCV and rewrites it (a few hundred ms), which a restarted detector would
//! otherwise pay again before it is back; the result depends only on the frozen graph and the
//! settings, so it is cached in `$XDG_CACHE_HOME/cinepilot/text-graphs/` (or
//! `~/.cache/...`) under a key of the graph's path, size and modification time, the SSD
//! settings and the input size. A cache file carries its own length in its first line, so a
//! truncated or foreign one is ignored and regenerated; a cache that cannot be written costs
//! only the time.

use crate::text_graph::{generate_ssd_text_graph, SsdGraphParams, TextGraphError};
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

const HEADER: &str = "# cinepilot generated text graph, bytes:";

/// The text graph for `frozen_graph`, from the cache when it is there and intact.
pub fn ssd_text_graph(
    frozen_graph: &Path,
    ssd: &SsdGraphParams,
    width: i32,
    height: i32,
) -> Result<String, TextGraphError> {
    let cached = cache_file(frozen_graph, ssd, width, height);
    if let Some(text) = cached.as_deref().and_then(read) {
        tracing::debug!(graph = %frozen_graph.display(), "text graph from the cache");
        return Ok(text);
    }
    let text = generate_ssd_text_graph(frozen_graph, ssd, width, height)?;
    if let Some(path) = cached {
        if let Err(e) = write(&path, &text) {
            tracing::debug!(cache = %path.display(), "text graph not cached: {e}");
        }
    }
    Ok(text)
}

fn cache_file(
    frozen_graph: &Path,
    ssd: &SsdGraphParams,
    width: i32,
    height: i32,
) -> Option<PathBuf> {
    let meta = std::fs::metadata(frozen_graph).ok()?;
    let mtime = meta.modified().ok()?;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    std::fs::canonicalize(frozen_graph).ok()?.hash(&mut h);
    meta.len().hash(&mut h);
    mtime.hash(&mut h);
    format!("{ssd:?}").hash(&mut h);
    (width, height, env!("CARGO_PKG_VERSION")).hash(&mut h);
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|home| PathBuf::from(home).join(".cache")))?;
    Some(
        base.join("cinepilot")
            .join("text-graphs")
            .join(format!("{:016x}.pbtxt", h.finish())),
    )
}

fn read(path: &Path) -> Option<String> {
    let all = std::fs::read_to_string(path).ok()?;
    let (first, text) = all.split_once('\n')?;
    let len: usize = first.strip_prefix(HEADER)?.trim().parse().ok()?;
    (text.len() == len).then(|| text.to_string())
}

fn write(path: &Path, text: &str) -> std::io::Result<()> {
    let dir = path.parent().expect("a cache file has a directory");
    std::fs::create_dir_all(dir)?;
    // Written aside and renamed: a reader never sees half a file.
    let tmp = dir.join(format!(".{}.tmp", std::process::id()));
    std::fs::write(&tmp, format!("{HEADER} {}\n{text}", text.len()))?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cached_graph_is_read_back_only_when_intact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.pbtxt");
        write(&path, "node {\n  name: \"x\"\n}\n").unwrap();
        assert_eq!(read(&path).as_deref(), Some("node {\n  name: \"x\"\n}\n"));
        let full = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, &full[..full.len() - 3]).unwrap();
        assert_eq!(read(&path), None, "truncated");
        std::fs::write(&path, "node {}\n").unwrap();
        assert_eq!(read(&path), None, "not ours");
    }
}

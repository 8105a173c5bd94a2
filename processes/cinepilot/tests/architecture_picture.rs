//! The architecture picture in README.md is generated, not drawn: `docs/architecture.dot` must be
//! exactly what `cinepilot graph --profile sim --dot` writes today, so a change to the sim
//! profile's wiring that is not redrawn fails here (and the message says how to redraw it).

use std::path::Path;
use std::process::Command;

/// How to bring `docs/architecture.dot` and `docs/architecture.png` back in step with the profile.
const REGENERATE: &str = "cargo build --release -p cinepilot && \
target/release/cinepilot graph --profile sim --dot docs/architecture.dot && \
dot -Tpng -Gdpi=96 docs/architecture.dot -o docs/architecture.png";

#[test]
fn the_architecture_picture_is_the_graph_the_sim_profile_declares() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let committed_path = root.join("docs/architecture.dot");
    let committed = std::fs::read_to_string(&committed_path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; regenerate with: {REGENERATE}",
            committed_path.display()
        )
    });

    let dir = tempfile::tempdir().expect("a temporary directory");
    let fresh_path = dir.path().join("architecture.dot");
    let out = Command::new(env!("CARGO_BIN_EXE_cinepilot"))
        .args(["graph", "--profile", "sim", "--dot"])
        .arg(&fresh_path)
        .output()
        .expect("cinepilot runs");
    assert!(
        out.status.success(),
        "cinepilot graph --profile sim --dot failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let fresh = std::fs::read_to_string(&fresh_path).expect("cinepilot graph wrote the dot file");

    assert!(
        fresh == committed,
        "docs/architecture.dot is not the graph the sim profile declares; from the repository \
         root regenerate both files with:\n  {REGENERATE}\n--- committed\n{committed}\n--- \
         cinepilot graph --profile sim --dot\n{fresh}"
    );
}

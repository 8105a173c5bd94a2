//! Point-cloud loaders against files written by other tools: PyPI's `plyfile` (ASCII and
//! binary little-endian PLY) and PCL's PCD v0.7 layout (see `data_gen/make_fixtures.py`).

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::Vector3;
use world::map::load_point_cloud;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

const FIXTURES: [&str; 5] = [
    "terrain_ascii.ply",
    "terrain_binary.ply",
    "terrain_ascii.pcd",
    "terrain_binary.pcd",
    "terrain.xyz",
];

fn assert_same_points(a: &[Vector3<f64>], b: &[Vector3<f64>], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: point counts differ");
    for (p, q) in a.iter().zip(b) {
        // Single-precision files against the double-precision one.
        assert!((p - q).norm() < 1e-6, "{what}: {p:?} vs {q:?}");
    }
}

#[test]
fn fixtures_from_plyfile_and_pcl_layout_read_the_same_points() {
    let reference = load_point_cloud(&fixture("terrain_binary.ply")).unwrap();
    assert_eq!(reference.len(), 120);
    assert_eq!(
        reference[0],
        Vector3::new(-3.0, -2.0, 0.8 * (-13.0_f64 / 4.0).exp())
    );
    for name in FIXTURES {
        assert_same_points(&load_point_cloud(&fixture(name)).unwrap(), &reference, name);
    }
}

#[test]
fn freshly_generated_plyfile_output_matches_the_committed_fixtures() {
    let available = Command::new("python3")
        .args(["-c", "import plyfile, numpy"])
        .status()
        .is_ok_and(|s| s.success());
    if !available {
        eprintln!("python3 with plyfile not available: only the committed fixtures were checked");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data_gen/make_fixtures.py");
    let status = Command::new("python3")
        .arg(script)
        .arg(dir.path())
        .status()
        .unwrap();
    assert!(status.success(), "fixture generator failed");
    for name in FIXTURES {
        let fresh = load_point_cloud(&dir.path().join(name)).unwrap();
        let committed = load_point_cloud(&fixture(name)).unwrap();
        assert_same_points(&fresh, &committed, name);
    }
}

fn write_variant(
    name: &str,
    edit: impl FnOnce(Vec<u8>) -> Vec<u8>,
) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, edit(std::fs::read(fixture(name)).unwrap())).unwrap();
    (dir, path)
}

/// Replaces the first `from` in a (possibly binary) file.
fn replace(bytes: Vec<u8>, from: &str, to: &str) -> Vec<u8> {
    let at = bytes
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .expect("pattern in fixture");
    [&bytes[..at], to.as_bytes(), &bytes[at + from.len()..]].concat()
}

#[test]
fn truncated_binary_ply_is_rejected_with_the_byte_offset() {
    let (_dir, path) = write_variant("terrain_binary.ply", |mut b| {
        b.truncate(b.len() - 10);
        b
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(
        msg.contains("terrain_binary.ply") && msg.contains("byte") && msg.contains("truncated"),
        "{msg}"
    );
}

#[test]
fn ply_with_bad_header_is_rejected() {
    let (_dir, path) = write_variant("terrain_ascii.ply", |b| {
        replace(b, "format ascii 1.0", "format ascii 2.0")
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(msg.contains("line 2"), "{msg}");
    let (_dir, path) = write_variant("terrain_ascii.ply", |b| {
        replace(b, "property float y", "property float")
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(
        msg.contains("line 6") && msg.contains("malformed property"),
        "{msg}"
    );
    let (_dir, path) = write_variant("terrain_ascii.ply", |b| {
        replace(b, "property float y", "property float w")
    });
    assert!(load_point_cloud(&path)
        .unwrap_err()
        .to_string()
        .contains("no 'y' property"));
}

#[test]
fn ply_with_wrong_vertex_count_is_rejected() {
    for count in ["element vertex 121", "element vertex 119"] {
        let (_dir, path) = write_variant("terrain_ascii.ply", |b| {
            replace(b, "element vertex 120", count)
        });
        let msg = load_point_cloud(&path).unwrap_err().to_string();
        assert!(msg.contains("terrain_ascii.ply': line"), "{count}: {msg}");
    }
    let (_dir, path) = write_variant("terrain_binary.ply", |b| {
        replace(b, "element vertex 120", "element vertex 119")
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(msg.contains("bytes after the declared elements"), "{msg}");
}

#[test]
fn non_numeric_ply_field_is_rejected_with_its_line_number() {
    let (_dir, path) = write_variant("terrain_ascii.ply", |b| {
        let text = String::from_utf8(b).unwrap();
        let mut lines: Vec<String> = text.lines().map(String::from).collect();
        let header_end = lines.iter().position(|l| l == "end_header").unwrap();
        let target = header_end + 1 + 4; // fifth vertex
        let mut tokens: Vec<String> = lines[target].split(' ').map(String::from).collect();
        tokens[1] = "4.2e".into();
        lines[target] = tokens.join(" ");
        (lines.join("\n") + "\n").into_bytes()
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(
        msg.contains("line 18") && msg.contains("'y'") && msg.contains("4.2e"),
        "{msg}"
    );
}

#[test]
fn truncated_binary_pcd_and_short_ascii_pcd_are_rejected() {
    let (_dir, path) = write_variant("terrain_binary.pcd", |mut b| {
        b.truncate(b.len() - 3);
        b
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(msg.contains("byte") && msg.contains("truncated"), "{msg}");
    let (_dir, path) = write_variant("terrain_ascii.pcd", |b| {
        replace(b, "POINTS 120", "POINTS 121")
    });
    let msg = load_point_cloud(&path).unwrap_err().to_string();
    assert!(msg.contains("file ends after 120 of 121 points"), "{msg}");
}

//! On-disk cache of built distance maps, so a large terrain is transformed once, not at every
//! process start.
//!
//! Layout (little-endian): magic `CPSDFMAP` (8 bytes), format version `u32`, source key `u32`,
//! grid origin `3 x f64`, voxel size `f64`, truncation `f64`, dims `3 x u64`, values
//! `nx*ny*nz x f32` (x fastest), the sight field's values in the same layout when the map has one
//! (see [`SignedDistanceMap::sight`]), then the CRC-32 of every byte before it. The source key is the
//! CRC-32 of whatever describes the map's inputs (the map spec and the bytes of its files), so
//! a cache of another map is never mistaken for this one. Anything that does not check out
//! (wrong magic, version, key or checksum, short file) is reported as a miss and the map rebuilt.

use std::path::Path;

use nalgebra::Vector3;

use crate::grid::GridSpec;
use crate::sdf::SignedDistanceMap;
use world::MapError;

const MAGIC: &[u8; 8] = b"CPSDFMAP";
/// Bumped whenever the layout or the meaning of the values changes.
pub const FORMAT_VERSION: u32 = 2;
const HEADER_BYTES: usize = 80;

/// How [`load_or_build`] obtained its map.
#[derive(Debug, Clone, PartialEq)]
pub enum CacheOutcome {
    /// Read from a valid cache file.
    Hit,
    /// Built, because the cache was missing or unusable (the reason says which), and written.
    Rebuilt { reason: String },
}

/// CRC-32 of a map's source description, for [`load_or_build`].
pub fn source_key(parts: &[&[u8]]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    for p in parts {
        h.update(&(p.len() as u64).to_le_bytes());
        h.update(p);
    }
    h.finalize()
}

/// Serialises `map` with its source key.
pub fn encode(map: &SignedDistanceMap, key: u32) -> Vec<u8> {
    let g = map.grid();
    let mut out = Vec::with_capacity(HEADER_BYTES + 4 * g.len() + 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&key.to_le_bytes());
    for v in g.origin.iter() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out.extend_from_slice(&g.voxel_size.to_le_bytes());
    out.extend_from_slice(&map.truncation().to_le_bytes());
    for d in g.dims {
        out.extend_from_slice(&(d as u64).to_le_bytes());
    }
    for v in map.values() {
        out.extend_from_slice(&v.to_le_bytes());
    }
    if map.has_sight_field() {
        for v in map.sight().values() {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Parses a cache file's bytes; `Err` says why they are unusable.
fn decode(bytes: &[u8], key: u32) -> Result<SignedDistanceMap, String> {
    if bytes.len() < HEADER_BYTES + 4 {
        return Err(format!(
            "file is {} bytes, shorter than the header",
            bytes.len()
        ));
    }
    if &bytes[..8] != MAGIC {
        return Err("bad magic".into());
    }
    let (body, tail) = bytes.split_at(bytes.len() - 4);
    let stored = u32::from_le_bytes(tail.try_into().map_err(|_| "short checksum")?);
    let actual = crc32fast::hash(body);
    if stored != actual {
        return Err(format!(
            "checksum mismatch (stored {stored:08x}, computed {actual:08x})"
        ));
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap_or_default());
    let f64_at = |o: usize| f64::from_le_bytes(bytes[o..o + 8].try_into().unwrap_or_default());
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap_or_default());
    let version = u32_at(8);
    if version != FORMAT_VERSION {
        return Err(format!(
            "format version {version}, expected {FORMAT_VERSION}"
        ));
    }
    if u32_at(12) != key {
        return Err("cache was built from a different map source".into());
    }
    let origin = Vector3::new(f64_at(16), f64_at(24), f64_at(32));
    let dims = [
        u64_at(56) as usize,
        u64_at(64) as usize,
        u64_at(72) as usize,
    ];
    let voxel_size = f64_at(40);
    if !(voxel_size.is_finite() && voxel_size > 0.0) || origin.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "invalid grid (voxel size {voxel_size}, origin {origin:?})"
        ));
    }
    let grid = GridSpec {
        origin,
        voxel_size,
        dims,
    };
    let voxels = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    let data = body.len() - HEADER_BYTES;
    let one = voxels.and_then(|v| v.checked_mul(4));
    let fields = match one {
        Some(b) if b == data => 1,
        Some(b) if b.checked_mul(2) == Some(data) => 2,
        _ => 0,
    };
    if fields == 0 || dims.iter().any(|&d| d < 2) {
        return Err(format!("dims {dims:?} do not match the file size"));
    }
    let floats = |from: usize, count: usize| -> Vec<f32> {
        body[from..from + 4 * count]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    };
    let n = grid.len();
    let truncation = f64_at(48);
    let map = SignedDistanceMap::from_values(grid, truncation, floats(HEADER_BYTES, n))
        .map_err(|e| e.to_string())?;
    if fields == 1 {
        return Ok(map);
    }
    let sight = SignedDistanceMap::from_values(grid, truncation, floats(HEADER_BYTES + 4 * n, n))
        .map_err(|e| e.to_string())?;
    Ok(map.with_sight_field(sight))
}

/// Reads the map cached at `path` if it is valid for `key`; otherwise builds it with `build`
/// and writes the cache (via a temporary file and a rename, so a crash never leaves half a file).
pub fn load_or_build(
    path: &Path,
    key: u32,
    build: impl FnOnce() -> Result<SignedDistanceMap, MapError>,
) -> Result<(SignedDistanceMap, CacheOutcome), MapError> {
    let reason = match std::fs::read(path) {
        Ok(bytes) => match decode(&bytes, key) {
            Ok(map) => return Ok((map, CacheOutcome::Hit)),
            Err(reason) => reason,
        },
        Err(e) => format!("cannot read cache: {e}"),
    };
    let map = build()?;
    world::map::write_atomically(path, &encode(&map, key))?;
    Ok((map, CacheOutcome::Rebuilt { reason }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use world::geometry::{Primitive, Sphere};

    fn small_map() -> SignedDistanceMap {
        let grid =
            GridSpec::from_bounds(Vector3::repeat(-2.0), Vector3::repeat(2.0), 0.25).unwrap();
        let s = Primitive::Sphere(Sphere {
            center: Vector3::new(0.1, 0.0, 0.2),
            radius: 1.0,
        });
        SignedDistanceMap::from_primitives(grid, &[s], 1.5).unwrap()
    }

    #[test]
    fn cache_round_trips_and_then_hits() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.sdf");
        let key = source_key(&[b"spec"]);
        let (built, outcome) = load_or_build(&path, key, || Ok(small_map())).unwrap();
        assert!(matches!(outcome, CacheOutcome::Rebuilt { .. }));
        let (read, outcome) = load_or_build(&path, key, || panic!("must not rebuild")).unwrap();
        assert_eq!(outcome, CacheOutcome::Hit);
        assert_eq!(read, built);
    }

    #[test]
    fn corrupted_cache_file_is_detected_and_rebuilt() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.sdf");
        let key = source_key(&[b"spec"]);
        load_or_build(&path, key, || Ok(small_map())).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let mid = bytes.len() / 2;
        bytes[mid] ^= 0x01;
        std::fs::write(&path, &bytes).unwrap();
        let mut rebuilt = false;
        let (map, outcome) = load_or_build(&path, key, || {
            rebuilt = true;
            Ok(small_map())
        })
        .unwrap();
        assert!(rebuilt);
        match outcome {
            CacheOutcome::Rebuilt { reason } => assert!(reason.contains("checksum"), "{reason}"),
            CacheOutcome::Hit => panic!("corrupt cache was trusted"),
        }
        assert_eq!(map, small_map());
        assert_eq!(
            load_or_build(&path, key, || panic!()).unwrap().1,
            CacheOutcome::Hit
        );
    }

    #[test]
    fn cache_of_another_source_or_truncated_file_is_rebuilt() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.sdf");
        load_or_build(&path, source_key(&[b"a"]), || Ok(small_map())).unwrap();
        let (_, outcome) = load_or_build(&path, source_key(&[b"b"]), || Ok(small_map())).unwrap();
        assert!(
            matches!(outcome, CacheOutcome::Rebuilt { reason } if reason.contains("different"))
        );
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 9]).unwrap();
        let (_, outcome) = load_or_build(&path, source_key(&[b"b"]), || Ok(small_map())).unwrap();
        assert!(matches!(outcome, CacheOutcome::Rebuilt { .. }));
    }
}

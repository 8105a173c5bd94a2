//! Reading obstacle maps from files: point clouds (PLY, PCD, XYZ) and height maps (text grids, PGM).

mod header;
pub mod heightmap;
pub mod pcd;
pub mod ply;
pub mod terrain_cloud;
pub mod xyz;

use std::path::Path;

use nalgebra::Vector3;

use crate::error::MapError;

/// Writes `bytes` to `path` through a temporary file beside it, synced, then renamed: a crash
/// never leaves half a file where a map (a cache, a learnt surface) is read from next time.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), MapError> {
    use std::io::Write;
    let io = |source| MapError::Io {
        path: path.into(),
        source,
    };
    let tmp = path.with_extension("tmp");
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a point cloud, choosing the format by extension: `.ply`, `.pcd`, or `.xyz`/`.txt`/`.pts`.
pub fn load_point_cloud(path: &Path) -> Result<Vec<Vector3<f64>>, MapError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("ply") => ply::load(path),
        Some("pcd") => pcd::load(path),
        Some("xyz" | "txt" | "pts") => xyz::load(path),
        _ => Err(MapError::UnknownFormat { path: path.into() }),
    }
}

/// A cloud's points and the position of the sensor that took them, when the file says.
pub type PointsAndViewpoint = (Vec<Vector3<f64>>, Option<Vector3<f64>>);

/// Reads a point cloud as [`load_point_cloud`] does, with the sensor position a PCD file's
/// `VIEWPOINT` gives (other formats carry none).
pub fn load_point_cloud_with_viewpoint(path: &Path) -> Result<PointsAndViewpoint, MapError> {
    let is_pcd = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("pcd"));
    if is_pcd {
        pcd::load_with_viewpoint(path)
    } else {
        Ok((load_point_cloud(path)?, None))
    }
}

/// The bytes of the map file at `path`; a read error names the file.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io {
        path: path.into(),
        source,
    })
}

/// The text of the map file at `path`; a read error names the file.
pub(crate) fn read_text(path: &Path) -> Result<String, MapError> {
    std::fs::read_to_string(path).map_err(|source| MapError::Io {
        path: path.into(),
        source,
    })
}

/// An error at a 1-based `line` of the text map file at `path`.
pub(crate) fn text_error(path: &Path) -> impl Fn(usize, String) -> MapError + '_ {
    move |line, message| MapError::Text {
        path: path.into(),
        line,
        message,
    }
}

//! Elevation grids: terrain where everything below the surface is solid.
//!
//! Two file formats are read:
//!
//! * **Text grid** (`.txt`, `.csv`): `#` starts a comment; two header lines `cell_size <m>` and
//!   `origin <x> <y>` (the position of the first sample), then one line per row of heights in
//!   metres, separated by commas and/or whitespace. Row `r`, column `c` is the sample at
//!   `x = origin_x + c * cell_size`, `y = origin_y + r * cell_size`. Every row has the same length.
//! * **PGM** (`.pgm`, `P2` text or `P5` binary, 8- or 16-bit big-endian as the format defines):
//!   a grey value `v` maps to `z_min + v / maxval * (z_max - z_min)`; the placement (origin,
//!   cell size, height range) comes from the caller ([`PgmPlacement`]). Image row 0 is `y = origin_y`.

use std::path::Path;

use nalgebra::Vector2;

use crate::error::MapError;

/// Samples of terrain height on a regular horizontal grid, row-major (x fastest).
#[derive(Debug, Clone, PartialEq)]
pub struct HeightMap {
    /// Position of sample (row 0, column 0), m.
    pub origin: Vector2<f64>,
    /// Sample spacing, m.
    pub cell_size: f64,
    pub rows: usize,
    pub cols: usize,
    /// Heights, m, `heights[r * cols + c]`.
    pub heights: Vec<f64>,
}

/// Where a PGM height map sits in the world: the image itself carries only grey levels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PgmPlacement {
    /// Position of pixel (row 0, column 0), m.
    pub origin: [f64; 2],
    /// Pixel spacing, m.
    pub cell_size: f64,
    /// Height of grey level 0, m.
    pub z_min: f64,
    /// Height of grey level `maxval`, m.
    pub z_max: f64,
}

impl HeightMap {
    /// Bilinearly interpolated terrain height at `(x, y)`, or `None` outside the samples.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let u = (x - self.origin.x) / self.cell_size;
        let v = (y - self.origin.y) / self.cell_size;
        let (cmax, rmax) = ((self.cols - 1) as f64, (self.rows - 1) as f64);
        if !(0.0..=cmax).contains(&u) || !(0.0..=rmax).contains(&v) {
            return None;
        }
        let c = (u.floor() as usize).min(self.cols.saturating_sub(2));
        let r = (v.floor() as usize).min(self.rows.saturating_sub(2));
        let (fu, fv) = (u - c as f64, v - r as f64);
        let at = |r: usize, c: usize| {
            self.heights[r.min(self.rows - 1) * self.cols + c.min(self.cols - 1)]
        };
        let bottom = at(r, c) + fu * (at(r, c + 1) - at(r, c));
        let top = at(r + 1, c) + fu * (at(r + 1, c + 1) - at(r + 1, c));
        Some(bottom + fv * (top - bottom))
    }

    fn validate(self, path: &Path) -> Result<Self, MapError> {
        if self.rows < 2 || self.cols < 2 {
            return Err(MapError::Text {
                path: path.into(),
                line: 1,
                message: format!(
                    "height map needs at least 2 x 2 samples, found {} x {}",
                    self.rows, self.cols
                ),
            });
        }
        if !(self.cell_size.is_finite() && self.cell_size > 0.0) {
            return Err(MapError::Text {
                path: path.into(),
                line: 1,
                message: format!("cell_size must be positive, got {}", self.cell_size),
            });
        }
        Ok(self)
    }
}

/// Reads a text-grid height map (format in the module docs).
pub fn load_text(path: &Path) -> Result<HeightMap, MapError> {
    let text = super::read_text(path)?;
    let err = super::text_error(path);
    let (mut cell_size, mut origin) = (None, None);
    let mut heights = Vec::new();
    let (mut rows, mut cols) = (0, 0);
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let tokens: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty())
            .collect();
        if tokens.is_empty() {
            continue;
        }
        let number = |t: &str| -> Result<f64, MapError> {
            t.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(line_no, format!("expected a number, found '{t}'")))
        };
        match tokens[0] {
            "cell_size" => {
                if tokens.len() != 2 {
                    return Err(err(line_no, "expected 'cell_size <metres>'".into()));
                }
                cell_size = Some(number(tokens[1])?);
            }
            "origin" => {
                if tokens.len() != 3 {
                    return Err(err(line_no, "expected 'origin <x> <y>'".into()));
                }
                origin = Some(Vector2::new(number(tokens[1])?, number(tokens[2])?));
            }
            _ => {
                if cell_size.is_none() || origin.is_none() {
                    return Err(err(
                        line_no,
                        "height rows must follow the 'cell_size' and 'origin' lines".into(),
                    ));
                }
                if rows > 0 && tokens.len() != cols {
                    return Err(err(
                        line_no,
                        format!("row has {} heights, earlier rows have {cols}", tokens.len()),
                    ));
                }
                cols = tokens.len();
                for t in tokens {
                    heights.push(number(t)?);
                }
                rows += 1;
            }
        }
    }
    let (Some(cell_size), Some(origin)) = (cell_size, origin) else {
        return Err(err(
            text.lines().count().max(1),
            "missing 'cell_size' or 'origin' line".into(),
        ));
    };
    HeightMap {
        origin,
        cell_size,
        rows,
        cols,
        heights,
    }
    .validate(path)
}

/// Reads a PGM height map (`P2` or `P5`), placed in the world by `placement`.
pub fn load_pgm(path: &Path, placement: &PgmPlacement) -> Result<HeightMap, MapError> {
    let bytes = super::read_bytes(path)?;
    let bad = |offset: usize, message: String| MapError::Binary {
        path: path.into(),
        offset: offset as u64,
        message,
    };
    // Header: magic, width, height, maxval as whitespace-separated tokens, '#' comments.
    let mut pos = 0;
    let next_token = |pos: &mut usize| -> Option<(usize, String)> {
        loop {
            while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
                *pos += 1;
            }
            if *pos < bytes.len() && bytes[*pos] == b'#' {
                while *pos < bytes.len() && bytes[*pos] != b'\n' {
                    *pos += 1;
                }
                continue;
            }
            break;
        }
        let start = *pos;
        while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() {
            *pos += 1;
        }
        (start < *pos).then(|| (start, String::from_utf8_lossy(&bytes[start..*pos]).into()))
    };
    let (_, magic) = next_token(&mut pos).ok_or_else(|| bad(0, "empty file".into()))?;
    let binary = match magic.as_str() {
        "P5" => true,
        "P2" => false,
        other => {
            return Err(bad(
                0,
                format!("expected PGM magic 'P2' or 'P5', found '{other}'"),
            ))
        }
    };
    let mut header = [0usize; 3];
    for (slot, name) in header.iter_mut().zip(["width", "height", "maxval"]) {
        let (at, tok) =
            next_token(&mut pos).ok_or_else(|| bad(pos, format!("file ends before the {name}")))?;
        *slot = tok.parse().ok().filter(|&v: &usize| v > 0).ok_or_else(|| {
            bad(
                at,
                format!("{name} must be a positive integer, found '{tok}'"),
            )
        })?;
    }
    let [cols, rows, maxval] = header;
    if maxval > 65535 {
        return Err(bad(pos, format!("maxval {maxval} exceeds 65535")));
    }
    let count = cols
        .checked_mul(rows)
        .filter(|&c| c <= bytes.len())
        .ok_or_else(|| {
            bad(
                pos,
                format!("{cols} x {rows} pixels cannot fit in the file"),
            )
        })?;
    let mut grey = Vec::with_capacity(count);
    if binary {
        pos += 1; // exactly one whitespace byte separates the header from the raster
        let width = if maxval > 255 { 2 } else { 1 };
        let need = count * width;
        if bytes.len() < pos + need {
            return Err(bad(
                bytes.len(),
                format!(
                    "truncated raster: {rows} x {cols} pixels need {need} bytes from byte {pos}"
                ),
            ));
        }
        for px in bytes[pos..pos + need].chunks_exact(width) {
            grey.push(if width == 2 {
                u16::from_be_bytes([px[0], px[1]]) as usize
            } else {
                px[0] as usize
            });
        }
    } else {
        for index in 0..count {
            let (at, tok) = next_token(&mut pos).ok_or_else(|| {
                bad(
                    bytes.len(),
                    format!("file ends after {index} of {count} pixels"),
                )
            })?;
            grey.push(
                tok.parse()
                    .ok()
                    .filter(|&v: &usize| v <= maxval)
                    .ok_or_else(|| bad(at, format!("pixel {index}: invalid grey value '{tok}'")))?,
            );
        }
    }
    let span = placement.z_max - placement.z_min;
    HeightMap {
        origin: Vector2::new(placement.origin[0], placement.origin[1]),
        cell_size: placement.cell_size,
        rows,
        cols,
        heights: grey
            .into_iter()
            .map(|v| placement.z_min + v as f64 / maxval as f64 * span)
            .collect(),
    }
    .validate(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_height_map_is_bilinear_between_samples() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hill.csv");
        std::fs::write(
            &path,
            "# test hill\ncell_size 2\norigin -2 -2\n0, 0, 0\n0, 4, 0\n0, 0, 0\n",
        )
        .unwrap();
        let hm = load_text(&path).unwrap();
        assert_eq!((hm.rows, hm.cols), (3, 3));
        assert_eq!(hm.height_at(0.0, 0.0), Some(4.0));
        assert_eq!(hm.height_at(1.0, 0.0), Some(2.0));
        assert_eq!(hm.height_at(5.0, 0.0), None);
    }

    #[test]
    fn text_height_map_rejects_ragged_rows_and_names_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.txt");
        std::fs::write(&path, "cell_size 1\norigin 0 0\n1 2 3\n1 2\n").unwrap();
        let msg = load_text(&path).unwrap_err().to_string();
        assert!(msg.contains("line 4") && msg.contains("bad.txt"), "{msg}");
        std::fs::write(&path, "cell_size 1\norigin 0 0\n1 2 x3\n1 2 3\n").unwrap();
        let msg = load_text(&path).unwrap_err().to_string();
        assert!(msg.contains("line 3") && msg.contains("'x3'"), "{msg}");
    }

    #[test]
    fn sixteen_bit_binary_pgm_maps_grey_levels_to_the_height_range() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("terrain.pgm");
        let mut bytes = b"P5\n# comment\n2 2\n65535\n".to_vec();
        for v in [0u16, 65535, 32768, 16384] {
            bytes.extend_from_slice(&v.to_be_bytes());
        }
        std::fs::write(&path, &bytes).unwrap();
        let placement = PgmPlacement {
            origin: [0.0, 0.0],
            cell_size: 1.0,
            z_min: -1.0,
            z_max: 9.0,
        };
        let hm = load_pgm(&path, &placement).unwrap();
        assert_eq!(hm.heights[0], -1.0);
        assert_eq!(hm.heights[1], 9.0);
        bytes.truncate(bytes.len() - 1);
        std::fs::write(&path, &bytes).unwrap();
        let msg = load_pgm(&path, &placement).unwrap_err().to_string();
        assert!(msg.contains("truncated") && msg.contains("byte"), "{msg}");
    }

    #[test]
    fn ascii_pgm_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.pgm");
        std::fs::write(&path, "P2\n3 2\n10\n0 5 10\n10 5 0\n").unwrap();
        let placement = PgmPlacement {
            origin: [1.0, 1.0],
            cell_size: 0.5,
            z_min: 0.0,
            z_max: 2.0,
        };
        let hm = load_pgm(&path, &placement).unwrap();
        assert_eq!(hm.heights, vec![0.0, 1.0, 2.0, 2.0, 1.0, 0.0]);
    }
}

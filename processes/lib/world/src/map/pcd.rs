//! PCD point clouds (Point Cloud Library format v0.7): `DATA ascii` and `DATA binary`, with the
//! header's FIELDS, SIZE, TYPE and COUNT honoured so any field layout is read. Points whose
//! x, y or z is NaN (PCL's marker for an invalid point in organised clouds) are dropped.
//! `binary_compressed` (LZF) is rejected with a message saying to re-save as binary.

use std::path::Path;

use nalgebra::Vector3;

use super::header::HeaderLines;
use crate::error::MapError;

#[derive(Debug)]
struct Field {
    name: String,
    size: usize,
    kind: char,
    count: usize,
}

fn read_value(kind: char, b: &[u8]) -> Option<f64> {
    Some(match (kind, b.len()) {
        ('F', 4) => f32::from_le_bytes(b.try_into().ok()?) as f64,
        ('F', 8) => f64::from_le_bytes(b.try_into().ok()?),
        ('I', 1) => b[0] as i8 as f64,
        ('I', 2) => i16::from_le_bytes(b.try_into().ok()?) as f64,
        ('I', 4) => i32::from_le_bytes(b.try_into().ok()?) as f64,
        ('I', 8) => i64::from_le_bytes(b.try_into().ok()?) as f64,
        ('U', 1) => b[0] as f64,
        ('U', 2) => u16::from_le_bytes(b.try_into().ok()?) as f64,
        ('U', 4) => u32::from_le_bytes(b.try_into().ok()?) as f64,
        ('U', 8) => u64::from_le_bytes(b.try_into().ok()?) as f64,
        _ => return None,
    })
}

/// Reads the points of a PCD file.
pub fn load(path: &Path) -> Result<Vec<Vector3<f64>>, MapError> {
    Ok(parse(path, &super::read_bytes(path)?)?.0)
}

/// Reads the points of a PCD file and the position of its `VIEWPOINT` (the sensor that took
/// them), when the header has one.
pub fn load_with_viewpoint(path: &Path) -> Result<super::PointsAndViewpoint, MapError> {
    parse(path, &super::read_bytes(path)?)
}

fn parse(path: &Path, bytes: &[u8]) -> Result<super::PointsAndViewpoint, MapError> {
    let text_err = super::text_error(path);
    let mut header = HeaderLines::new(bytes);
    let (mut names, mut sizes, mut kinds, mut counts) = (None, None, None, None);
    let mut points_declared = None;
    let (mut width, mut height) = (None, None);
    let mut viewpoint = None;
    let binary = loop {
        let Some((line_no, line)) = header.next_line() else {
            return Err(text_err(
                header.line_no() + 1,
                "header has no 'DATA' line".into(),
            ));
        };
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut tokens = line.split_whitespace();
        let key = tokens.next().unwrap_or_default().to_ascii_uppercase();
        let rest: Vec<String> = tokens.map(String::from).collect();
        let integers = |rest: &[String]| -> Result<Vec<usize>, MapError> {
            rest.iter()
                .map(|t| {
                    t.parse().map_err(|_| {
                        text_err(line_no, format!("{key}: expected an integer, found '{t}'"))
                    })
                })
                .collect()
        };
        let single = |rest: &[String]| -> Result<usize, MapError> {
            match integers(rest)?.as_slice() {
                [v] => Ok(*v),
                _ => Err(text_err(line_no, format!("{key}: expected one integer"))),
            }
        };
        match key.as_str() {
            "VERSION" => {}
            "VIEWPOINT" => {
                let v: Vec<f64> = rest.iter().take(3).filter_map(|t| t.parse().ok()).collect();
                match v.as_slice() {
                    [x, y, z] if v.iter().all(|c| c.is_finite()) => {
                        viewpoint = Some(Vector3::new(*x, *y, *z))
                    }
                    _ => {
                        return Err(text_err(
                            line_no,
                            "VIEWPOINT: expected tx ty tz qw qx qy qz".into(),
                        ))
                    }
                }
            }
            "FIELDS" | "COLUMNS" => names = Some(rest),
            "SIZE" => sizes = Some(integers(&rest)?),
            "COUNT" => counts = Some(integers(&rest)?),
            "TYPE" => {
                kinds = Some(
                    rest.iter()
                        .map(|t| match t.as_str() {
                            "F" | "I" | "U" => Ok(t.chars().next().unwrap_or('F')),
                            _ => Err(text_err(line_no, format!("TYPE: unknown type '{t}'"))),
                        })
                        .collect::<Result<Vec<char>, _>>()?,
                )
            }
            "WIDTH" => width = Some(single(&rest)?),
            "HEIGHT" => height = Some(single(&rest)?),
            "POINTS" => points_declared = Some(single(&rest)?),
            "DATA" => match rest.first().map(String::as_str) {
                Some("ascii") => break false,
                Some("binary") => break true,
                Some("binary_compressed") => return Err(text_err(
                    line_no,
                    "DATA binary_compressed is not supported; re-save the cloud as binary or ascii"
                        .into(),
                )),
                other => {
                    return Err(text_err(
                        line_no,
                        format!("DATA: unknown encoding {other:?}"),
                    ))
                }
            },
            other => return Err(text_err(line_no, format!("unknown header key '{other}'"))),
        }
    };
    let (pos, line_no) = (header.data_start(), header.line_no());
    let names = names.ok_or_else(|| text_err(line_no, "header has no FIELDS line".into()))?;
    let sizes = sizes.ok_or_else(|| text_err(line_no, "header has no SIZE line".into()))?;
    let kinds = kinds.ok_or_else(|| text_err(line_no, "header has no TYPE line".into()))?;
    let counts = counts.unwrap_or_else(|| vec![1; names.len()]);
    if sizes.len() != names.len() || kinds.len() != names.len() || counts.len() != names.len() {
        return Err(text_err(
            line_no,
            format!(
                "FIELDS has {} entries but SIZE has {}, TYPE {} and COUNT {}",
                names.len(),
                sizes.len(),
                kinds.len(),
                counts.len()
            ),
        ));
    }
    let fields: Vec<Field> = (0..names.len())
        .map(|i| Field {
            name: names[i].clone(),
            size: sizes[i],
            kind: kinds[i],
            count: counts[i],
        })
        .collect();
    let count = match (points_declared, width, height) {
        (Some(p), _, _) => p,
        (None, Some(w), Some(h)) => w.saturating_mul(h),
        _ => {
            return Err(text_err(
                line_no,
                "header has no POINTS (or WIDTH and HEIGHT)".into(),
            ))
        }
    };
    // Offset of x, y, z within a record, in values (ascii) and in bytes (binary).
    let mut slots = [(0usize, 0usize, 'F', 0usize); 3];
    for (slot, axis) in slots.iter_mut().zip(["x", "y", "z"]) {
        let (mut value_at, mut byte_at) = (0, 0);
        let mut found = false;
        for f in &fields {
            if f.name == axis {
                if f.size > 8 || read_value(f.kind, &[0; 8][..f.size]).is_none() {
                    return Err(text_err(
                        line_no,
                        format!(
                            "field '{axis}' has unsupported TYPE {} SIZE {}",
                            f.kind, f.size
                        ),
                    ));
                }
                *slot = (value_at, byte_at, f.kind, f.size);
                found = true;
                break;
            }
            value_at += f.count;
            byte_at += f.size.saturating_mul(f.count);
        }
        if !found {
            return Err(text_err(line_no, format!("FIELDS has no '{axis}'")));
        }
    }
    let values_per_record = fields.iter().fold(0usize, |a, f| a.saturating_add(f.count));
    let record_bytes = fields.iter().fold(0usize, |a, f| {
        a.saturating_add(f.size.saturating_mul(f.count))
    });
    // A header may lie about its size: reserve no more than the file could hold.
    let mut points = Vec::with_capacity(count.min(bytes.len() / 2));
    let mut keep = |p: [f64; 3]| {
        if p.iter().all(|v| !v.is_nan()) {
            points.push(Vector3::from(p));
        }
    };
    if binary {
        let need = count.saturating_mul(record_bytes);
        if bytes.len() - pos < need {
            let whole = (bytes.len() - pos) / record_bytes.max(1);
            return Err(MapError::Binary {
                path: path.into(),
                offset: bytes.len() as u64,
                message: format!(
                    "truncated: {count} points of {record_bytes} bytes need {need} bytes of data from byte {pos}, file holds {whole} whole points"
                ),
            });
        }
        for rec in bytes[pos..pos + need].chunks_exact(record_bytes) {
            let mut p = [0.0; 3];
            for (axis, &(_, at, kind, size)) in slots.iter().enumerate() {
                p[axis] = read_value(kind, &rec[at..at + size]).unwrap_or(f64::NAN);
            }
            keep(p);
        }
    } else {
        let body = String::from_utf8_lossy(&bytes[pos..]);
        let mut lines = body
            .lines()
            .enumerate()
            .map(|(i, l)| (line_no + 1 + i, l))
            .filter(|(_, l)| !l.trim().is_empty());
        for index in 0..count {
            let (n, line) = lines.next().ok_or_else(|| {
                text_err(
                    line_no + body.lines().count() + 1,
                    format!("file ends after {index} of {count} points declared in the header"),
                )
            })?;
            let tokens: Vec<&str> = line.split_whitespace().collect();
            if tokens.len() != values_per_record {
                return Err(text_err(
                    n,
                    format!(
                        "expected {values_per_record} values, found {}",
                        tokens.len()
                    ),
                ));
            }
            let mut p = [0.0; 3];
            for (axis, &(at, _, _, _)) in slots.iter().enumerate() {
                let t = tokens[at];
                p[axis] = t.parse().map_err(|_| {
                    text_err(
                        n,
                        format!(
                            "field '{}': expected a number, found '{t}'",
                            ["x", "y", "z"][axis]
                        ),
                    )
                })?;
            }
            keep(p);
        }
        if let Some((n, _)) = lines.next() {
            return Err(text_err(
                n,
                format!("more data than the {count} points declared in the header"),
            ));
        }
    }
    Ok((points, viewpoint))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_pcd_with_rgb_and_nan_point_is_read() {
        let pcd = b"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n1 2 3 4278190080\nnan nan nan 0\n-1.5 0 2 0\n";
        let pts = parse(Path::new("m.pcd"), pcd).unwrap().0;
        assert_eq!(
            pts,
            vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(-1.5, 0.0, 2.0)]
        );
    }

    #[test]
    fn binary_pcd_honours_field_counts_and_sizes() {
        // normal_x..z as one field with COUNT 3 before x y z, doubles for z.
        let mut pcd = b"VERSION 0.7\nFIELDS n x y z\nSIZE 4 4 4 8\nTYPE F F F F\nCOUNT 3 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n".to_vec();
        for v in [9.0f32, 9.0, 9.0, 1.0, 2.0] {
            pcd.extend_from_slice(&v.to_le_bytes());
        }
        pcd.extend_from_slice(&3.5f64.to_le_bytes());
        let pts = parse(Path::new("m.pcd"), &pcd).unwrap().0;
        assert_eq!(pts, vec![Vector3::new(1.0, 2.0, 3.5)]);
        pcd.pop();
        let msg = parse(Path::new("m.pcd"), &pcd).unwrap_err().to_string();
        assert!(msg.contains("truncated") && msg.contains("byte"), "{msg}");
    }

    #[test]
    fn header_claiming_absurd_sizes_fails_cleanly_instead_of_allocating() {
        let pcd = b"FIELDS x y z\nSIZE 4 4 4000000000000\nTYPE F F F\nPOINTS 99999999999999\nDATA binary\n\0\0";
        let msg = parse(Path::new("m.pcd"), pcd).unwrap_err().to_string();
        assert!(msg.contains("unsupported TYPE"), "{msg}");
        let pcd = b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 99999999999999\nDATA binary\n\0\0";
        let msg = parse(Path::new("m.pcd"), pcd).unwrap_err().to_string();
        assert!(msg.contains("truncated"), "{msg}");
    }

    #[test]
    fn compressed_pcd_is_rejected_with_advice() {
        let pcd = b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary_compressed\n";
        let msg = parse(Path::new("m.pcd"), pcd).unwrap_err().to_string();
        assert!(msg.contains("line 5") && msg.contains("re-save"), "{msg}");
    }
}

//! PLY point clouds (Stanford polygon format): `ascii`, `binary_little_endian` and
//! `binary_big_endian`. Only the `vertex` element's `x`, `y`, `z` (any numeric type) are kept;
//! every other property and element (colours, normals, faces with list properties) is parsed
//! and skipped, so a file whose counts disagree with its body is rejected rather than misread.

use std::path::Path;

use nalgebra::Vector3;

use super::header::HeaderLines;
use crate::error::MapError;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }

    fn read(self, b: &[u8], little: bool) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                (if little {
                    <$t>::from_le_bytes(a)
                } else {
                    <$t>::from_be_bytes(a)
                }) as f64
            }};
        }
        match self {
            Scalar::I8 => b[0] as i8 as f64,
            Scalar::U8 => b[0] as f64,
            Scalar::I16 => num!(i16, 2),
            Scalar::U16 => num!(u16, 2),
            Scalar::I32 => num!(i32, 4),
            Scalar::U32 => num!(u32, 4),
            Scalar::F32 => num!(f32, 4),
            Scalar::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug)]
enum Property {
    Scalar { name: String, ty: Scalar },
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Ascii,
    Binary { little: bool },
}

/// Reads the vertices of a PLY file.
pub fn load(path: &Path) -> Result<Vec<Vector3<f64>>, MapError> {
    parse(path, &super::read_bytes(path)?)
}

fn parse(path: &Path, bytes: &[u8]) -> Result<Vec<Vector3<f64>>, MapError> {
    let text_err = super::text_error(path);
    // Header: ASCII lines up to and including "end_header".
    let mut header = HeaderLines::new(bytes);
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((line_no, line)) = header.next_line() else {
            return Err(text_err(
                header.line_no() + 1,
                "header has no 'end_header' line".into(),
            ));
        };
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if line_no == 1 {
            if line != "ply" {
                return Err(text_err(1, format!("expected 'ply' magic, found '{line}'")));
            }
            continue;
        }
        match tokens.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", kind, "1.0"] => {
                encoding = Some(match *kind {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Binary { little: true },
                    "binary_big_endian" => Encoding::Binary { little: false },
                    other => return Err(text_err(line_no, format!("unknown format '{other}'"))),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| {
                    text_err(
                        line_no,
                        format!("element count must be an integer, found '{count}'"),
                    )
                })?,
                properties: Vec::new(),
            }),
            ["property", rest @ ..] => {
                let element = elements.last_mut().ok_or_else(|| {
                    text_err(line_no, "property declared before any element".into())
                })?;
                let ty = |t: &str| {
                    Scalar::parse(t)
                        .ok_or_else(|| text_err(line_no, format!("unknown property type '{t}'")))
                };
                element.properties.push(match rest {
                    ["list", count, item, _name] => Property::List {
                        count: ty(count)?,
                        item: ty(item)?,
                    },
                    [t, name] => Property::Scalar {
                        name: name.to_string(),
                        ty: ty(t)?,
                    },
                    _ => {
                        return Err(text_err(
                            line_no,
                            format!("malformed property line '{line}'"),
                        ))
                    }
                });
            }
            ["end_header"] => break,
            _ => {
                return Err(text_err(
                    line_no,
                    format!("unexpected header line '{line}'"),
                ))
            }
        }
    }
    let (mut pos, line_no) = (header.data_start(), header.line_no());
    let encoding =
        encoding.ok_or_else(|| text_err(line_no, "header has no 'format' line".into()))?;
    let vertex = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| text_err(line_no, "header declares no 'vertex' element".into()))?;
    let mut xyz_slots = [usize::MAX; 3];
    for (slot, axis) in xyz_slots.iter_mut().zip(["x", "y", "z"]) {
        *slot = elements[vertex]
            .properties
            .iter()
            .position(|p| matches!(p, Property::Scalar { name, .. } if name == axis))
            .ok_or_else(|| text_err(line_no, format!("vertex element has no '{axis}' property")))?;
    }
    // A header may lie about its size: reserve no more than the file could hold.
    let mut points = Vec::with_capacity(elements[vertex].count.min(bytes.len() / 3));
    match encoding {
        Encoding::Ascii => {
            let body = String::from_utf8_lossy(&bytes[pos..]);
            let mut lines = body.lines().enumerate().map(|(i, l)| (line_no + 1 + i, l));
            for (e_index, element) in elements.iter().enumerate() {
                for record in 0..element.count {
                    let (n, line) = lines
                        .by_ref()
                        .find(|(_, l)| !l.trim().is_empty())
                        .ok_or_else(|| {
                            text_err(
                                line_no + body.lines().count() + 1,
                                format!(
                                    "file ends after {record} of {} '{}' records declared in the header",
                                    element.count, element.name
                                ),
                            )
                        })?;
                    let mut tokens = line.split_whitespace();
                    let mut values = [0.0; 3];
                    let mut token = |what: &str| -> Result<f64, MapError> {
                        let t = tokens.next().ok_or_else(|| {
                            text_err(
                                n,
                                format!("'{}' record too short: missing {what}", element.name),
                            )
                        })?;
                        t.parse::<f64>().map_err(|_| {
                            text_err(
                                n,
                                format!("property '{what}': expected a number, found '{t}'"),
                            )
                        })
                    };
                    for (p_index, prop) in element.properties.iter().enumerate() {
                        match prop {
                            Property::Scalar { name, .. } => {
                                let v = token(name)?;
                                if e_index == vertex {
                                    if let Some(axis) = xyz_slots.iter().position(|&s| s == p_index)
                                    {
                                        values[axis] = v;
                                    }
                                }
                            }
                            Property::List { .. } => {
                                let count = token("list length")?;
                                if !(count >= 0.0 && count.fract() == 0.0) {
                                    return Err(text_err(
                                        n,
                                        format!("list length must be a non-negative integer, found {count}"),
                                    ));
                                }
                                for _ in 0..count as usize {
                                    token("list item")?;
                                }
                            }
                        }
                    }
                    if let Some(extra) = tokens.next() {
                        return Err(text_err(
                            n,
                            format!(
                                "unexpected extra value '{extra}' in '{}' record",
                                element.name
                            ),
                        ));
                    }
                    if e_index == vertex {
                        points.push(Vector3::from(values));
                    }
                }
            }
            if let Some((n, l)) = lines.find(|(_, l)| !l.trim().is_empty()) {
                return Err(text_err(
                    n,
                    format!(
                        "unexpected data '{}' after the {} declared records (wrong element count?)",
                        l.trim(),
                        elements.iter().map(|e| e.count).sum::<usize>()
                    ),
                ));
            }
        }
        Encoding::Binary { little } => {
            let bin_err = |offset: usize, message: String| MapError::Binary {
                path: path.into(),
                offset: offset as u64,
                message,
            };
            for (e_index, element) in elements.iter().enumerate() {
                for record in 0..element.count {
                    let mut values = [0.0; 3];
                    for (p_index, prop) in element.properties.iter().enumerate() {
                        let mut take = |ty: Scalar| -> Result<f64, MapError> {
                            let end = pos + ty.size();
                            if end > bytes.len() {
                                return Err(bin_err(
                                    bytes.len(),
                                    format!(
                                        "truncated: file ends inside '{}' record {record} of {}",
                                        element.name, element.count
                                    ),
                                ));
                            }
                            let v = ty.read(&bytes[pos..end], little);
                            pos = end;
                            Ok(v)
                        };
                        match prop {
                            Property::Scalar { ty, .. } => {
                                let v = take(*ty)?;
                                if e_index == vertex {
                                    if let Some(axis) = xyz_slots.iter().position(|&s| s == p_index)
                                    {
                                        values[axis] = v;
                                    }
                                }
                            }
                            Property::List { count, item } => {
                                let n = take(*count)?;
                                for _ in 0..n as usize {
                                    take(*item)?;
                                }
                            }
                        }
                    }
                    if e_index == vertex {
                        points.push(Vector3::from(values));
                    }
                }
            }
            if pos != bytes.len() {
                return Err(bin_err(
                    pos,
                    format!(
                        "{} bytes after the declared elements (wrong element count?)",
                        bytes.len() - pos
                    ),
                ));
            }
        }
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_str(s: &[u8]) -> Result<Vec<Vector3<f64>>, MapError> {
        parse(Path::new("mem.ply"), s)
    }

    #[test]
    fn ascii_ply_with_extra_properties_and_faces_is_read() {
        let ply = b"ply\nformat ascii 1.0\ncomment x\nelement vertex 2\nproperty float x\nproperty uchar red\nproperty float y\nproperty double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n1 255 2 3\n4 0 5 6.5\n2 0 1\n";
        let pts = parse_str(ply).unwrap();
        assert_eq!(
            pts,
            vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.5)]
        );
    }

    #[test]
    fn header_claiming_absurd_counts_fails_cleanly_instead_of_allocating() {
        let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 999999999999\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0";
        let msg = parse_str(ply).unwrap_err().to_string();
        assert!(msg.contains("truncated"), "{msg}");
    }

    #[test]
    fn big_endian_binary_ply_is_read() {
        let mut ply = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
        for v in [1.5f64, -2.0, 3.25] {
            ply.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(
            parse_str(&ply).unwrap(),
            vec![Vector3::new(1.5, -2.0, 3.25)]
        );
    }

    #[test]
    fn ply_header_without_end_or_with_unknown_type_is_rejected_with_line() {
        let msg = parse_str(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("end_header"), "{msg}");
        let msg =
            parse_str(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n")
                .unwrap_err()
                .to_string();
        assert!(msg.contains("line 4") && msg.contains("quad"), "{msg}");
    }
}

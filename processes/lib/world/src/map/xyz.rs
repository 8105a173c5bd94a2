//! Plain XYZ text point clouds: one point per line as `x y z`, separated by whitespace and/or
//! commas; further columns (intensity, colour, normals) are ignored; `#` starts a comment.

use std::path::Path;

use nalgebra::Vector3;

use crate::error::MapError;

/// Reads the points of an XYZ file.
pub fn load(path: &Path) -> Result<Vec<Vector3<f64>>, MapError> {
    let text = super::read_text(path)?;
    let mut points = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut tokens = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|t| !t.is_empty());
        let mut p = [0.0; 3];
        for (axis, v) in ["x", "y", "z"].iter().zip(p.iter_mut()) {
            let t = tokens.next().ok_or_else(|| MapError::Text {
                path: path.into(),
                line: n + 1,
                message: format!("expected 3 numbers (x y z), '{axis}' is missing"),
            })?;
            *v = t
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| MapError::Text {
                    path: path.into(),
                    line: n + 1,
                    message: format!("{axis}: expected a number, found '{t}'"),
                })?;
        }
        points.push(Vector3::from(p));
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xyz_reads_comma_and_space_separated_points_and_names_bad_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.xyz");
        std::fs::write(&path, "# scan\n1 2 3 0.5\n4,5,6\n\n").unwrap();
        assert_eq!(
            load(&path).unwrap(),
            vec![Vector3::new(1.0, 2.0, 3.0), Vector3::new(4.0, 5.0, 6.0)]
        );
        std::fs::write(&path, "1 2 3\n4 five 6\n").unwrap();
        let msg = load(&path).unwrap_err().to_string();
        assert!(msg.contains("line 2") && msg.contains("'five'"), "{msg}");
    }
}

//! A recorded depth sequence: a directory of 16-bit single-channel PNGs (the layout of the TUM
//! RGB-D and similar datasets, or a RealSense recording exported frame by frame), read in name
//! order and paced in real time. Each image is stamped when it is read: the recording's own
//! times are not on this machine's clock.

use crate::{image_of_mat, DepthImage, DepthSource, SourceError};
use opencv::core::Mat;
use opencv::imgcodecs;
use opencv::prelude::*;
use shared_types::monotonic_ns;
use std::path::{Path, PathBuf};

pub struct PngSequence {
    name: String,
    files: Vec<PathBuf>,
    next: usize,
    looping: bool,
    period_ns: u64,
    next_due_ns: Option<u64>,
    index: u64,
    image: Mat,
}

impl PngSequence {
    /// Lists `dir`'s `.png` files; refuses a directory that is missing or holds none.
    pub fn open(dir: &Path, fps: f64, looping: bool) -> Result<Self, SourceError> {
        let name = dir.display().to_string();
        let open_err = |reason: String| SourceError::Open {
            source_name: name.clone(),
            reason,
        };
        let entries = std::fs::read_dir(dir).map_err(|e| open_err(e.to_string()))?;
        let mut files: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("png")))
            .collect();
        if files.is_empty() {
            return Err(open_err("holds no .png file".into()));
        }
        files.sort();
        Ok(Self {
            name,
            files,
            next: 0,
            looping,
            period_ns: (1e9 / fps) as u64,
            next_due_ns: None,
            index: 0,
            image: Mat::default(),
        })
    }

    /// Images in the sequence.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

impl DepthSource for PngSequence {
    fn name(&self) -> &str {
        &self.name
    }

    fn due(&mut self, now_ns: u64) -> bool {
        match self.next_due_ns {
            None => true,
            Some(t) => now_ns >= t,
        }
    }

    fn capture(&mut self) -> Result<DepthImage<'_>, SourceError> {
        if self.next >= self.files.len() {
            if !self.looping {
                return Err(SourceError::End {
                    source_name: self.name.clone(),
                });
            }
            self.next = 0;
        }
        let now = monotonic_ns();
        // Paced from the schedule, not from when the loop woke, so the rate holds on average.
        let due = self.next_due_ns.unwrap_or(now);
        self.next_due_ns = Some(if now > due + self.period_ns {
            now + self.period_ns
        } else {
            due + self.period_ns
        });
        let path = &self.files[self.next];
        self.next += 1;
        let index = self.index;
        self.index += 1;
        let file = path.display().to_string();
        self.image = imgcodecs::imread(&file, imgcodecs::IMREAD_ANYDEPTH).map_err(|e| {
            SourceError::Frame {
                source_name: file.clone(),
                reason: e.to_string(),
            }
        })?;
        if self.image.empty() {
            return Err(SourceError::Frame {
                source_name: file,
                reason: "not a readable image".into(),
            });
        }
        image_of_mat(&self.image, &file, now, index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, Vector, CV_16UC1, CV_8UC1};

    fn write_png(path: &Path, typ: i32, value: f64) {
        let m = Mat::new_rows_cols_with_default(4, 6, typ, Scalar::all(value)).unwrap();
        imgcodecs::imwrite(path.to_str().unwrap(), &m, &Vector::new()).unwrap();
    }

    #[test]
    fn a_png_sequence_is_read_in_name_order_with_its_16_bit_counts() {
        let dir = tempfile::tempdir().unwrap();
        write_png(&dir.path().join("0002.png"), CV_16UC1, 2000.0);
        write_png(&dir.path().join("0001.png"), CV_16UC1, 40000.0);
        std::fs::write(dir.path().join("notes.txt"), "not an image").unwrap();
        let mut s = PngSequence::open(dir.path(), 1000.0, false).unwrap();
        assert_eq!(s.len(), 2);
        let first = s.capture().unwrap();
        assert_eq!((first.width, first.height, first.stride), (6, 4, 12));
        assert_eq!(u16::from_le_bytes([first.bytes[0], first.bytes[1]]), 40000);
        let second = s.capture().unwrap();
        assert_eq!(u16::from_le_bytes([second.bytes[0], second.bytes[1]]), 2000);
        assert_eq!(second.source_index, 1);
        assert!(matches!(s.capture(), Err(SourceError::End { .. })));
    }

    #[test]
    fn an_8_bit_image_in_a_depth_sequence_is_refused_naming_the_file_and_the_next_is_read() {
        let dir = tempfile::tempdir().unwrap();
        write_png(&dir.path().join("a.png"), CV_8UC1, 9.0);
        std::fs::write(dir.path().join("b.png"), b"garbage").unwrap();
        write_png(&dir.path().join("c.png"), CV_16UC1, 1234.0);
        let mut s = PngSequence::open(dir.path(), 1000.0, true).unwrap();
        let e = s.capture().err().unwrap().to_string();
        assert!(e.contains("a.png") && e.contains("16-bit"), "{e}");
        let e = s.capture().err().unwrap().to_string();
        assert!(e.contains("b.png"), "{e}");
        let ok = s.capture().unwrap();
        assert_eq!(u16::from_le_bytes([ok.bytes[0], ok.bytes[1]]), 1234);
        // Looping: back to the first.
        assert!(s.capture().is_err());
    }

    #[test]
    fn a_missing_or_empty_directory_is_named_at_start_up() {
        let dir = tempfile::tempdir().unwrap();
        let e = PngSequence::open(dir.path(), 30.0, false)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("no .png"), "{e}");
        let e = PngSequence::open(&dir.path().join("nope"), 30.0, false)
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("nope"), "{e}");
    }
}

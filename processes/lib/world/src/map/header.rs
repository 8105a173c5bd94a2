//! The ASCII header that PLY and PCD files put before their (ASCII or binary) data: read line by
//! line from the raw bytes, since the data after it need not be text, keeping the line number for
//! error messages and the byte offset where the data begins.

/// A cursor over the header lines at the start of a point cloud file's bytes.
pub(crate) struct HeaderLines<'a> {
    bytes: &'a [u8],
    /// Byte offset just past the last line read.
    pos: usize,
    /// 1-based number of the last line read (0 before the first).
    line_no: usize,
}

impl<'a> HeaderLines<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Self {
            bytes,
            pos: 0,
            line_no: 0,
        }
    }

    /// The next newline-terminated line, trimmed (a `\r\n` ending too), with its 1-based number;
    /// `None` when no complete line is left, i.e. the header never ended.
    pub(crate) fn next_line(&mut self) -> Option<(usize, String)> {
        let len = self.bytes[self.pos..].iter().position(|&b| b == b'\n')?;
        let line = String::from_utf8_lossy(&self.bytes[self.pos..self.pos + len])
            .trim()
            .to_string();
        self.pos += len + 1;
        self.line_no += 1;
        Some((self.line_no, line))
    }

    /// The number of the last line read (0 before the first).
    pub(crate) fn line_no(&self) -> usize {
        self.line_no
    }

    /// Where the data after the last line read begins.
    pub(crate) fn data_start(&self) -> usize {
        self.pos
    }
}

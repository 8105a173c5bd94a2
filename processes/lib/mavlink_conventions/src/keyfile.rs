//! Signing keys and signing timestamps on disk: the only I/O in this crate.
//!
//! A key file holds the 32-byte secret as 64 hex digits (one line; what `cinepilot keys new`
//! writes) or as 32 raw bytes. It is refused when missing, not a regular file, of any other
//! length, or readable or writable by anyone but its owner (mode 0600 or 0400): a key that
//! others can read is no longer a secret, and refusing it at start-up says so before a flight
//! rather than after.
//!
//! The timestamp file keeps the last signing timestamp used, so that a restarted link never
//! signs with a timestamp its peer has already seen (the peer would refuse everything as
//! replayed until the clock caught up, and a clock set back would make it worse). It is
//! written about once a second; on load a margin covers what was used after the last write.

use std::fs;
use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use crate::signing::{SecretKey, KEY_LEN};

/// Added to a persisted timestamp on load: 10 s, far more than is used between two writes.
pub const RESTART_MARGIN_TICKS: u64 = 10 * 100_000;

/// A key or timestamp file that cannot be used; the message names the file.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    #[error("signing key file '{path}': {why}")]
    Key { path: PathBuf, why: String },
    #[error("signing timestamp file '{path}': {why}")]
    Timestamp { path: PathBuf, why: String },
}

fn key_error(path: &Path, why: impl Into<String>) -> KeyFileError {
    KeyFileError::Key {
        path: path.to_path_buf(),
        why: why.into(),
    }
}

/// Reads and checks the key in `path`.
pub fn load_key(path: &Path) -> Result<SecretKey, KeyFileError> {
    let meta = fs::metadata(path).map_err(|e| key_error(path, e.to_string()))?;
    if !meta.is_file() {
        return Err(key_error(path, "not a regular file"));
    }
    let mode = meta.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(key_error(
            path,
            format!(
                "mode {mode:04o} lets others read or change the key; \
                 `chmod 600 {}` (or make a new one with `cinepilot keys new`)",
                path.display()
            ),
        ));
    }
    let bytes = fs::read(path).map_err(|e| key_error(path, e.to_string()))?;
    parse_key(&bytes).map_err(|why| key_error(path, why))
}

/// 64 hex digits (surrounding whitespace allowed) or exactly 32 raw bytes.
fn parse_key(bytes: &[u8]) -> Result<SecretKey, String> {
    let text = std::str::from_utf8(bytes).map(str::trim);
    if let Ok(text) = text {
        if text.len() == 2 * KEY_LEN {
            let mut key = [0u8; KEY_LEN];
            return hex::decode_to_slice(text, &mut key)
                .map(|()| SecretKey::from_bytes(key))
                .map_err(|e| format!("64 characters but not hex digits: {e}"));
        }
    }
    match <[u8; KEY_LEN]>::try_from(bytes) {
        Ok(key) => Ok(SecretKey::from_bytes(key)),
        Err(_) => Err(format!(
            "{} bytes; a key is 64 hex digits or 32 raw bytes",
            bytes.len()
        )),
    }
}

/// Writes a fresh key to `path` as hex with mode 0600; never overwrites an existing file.
pub fn write_new_key(path: &Path) -> Result<SecretKey, KeyFileError> {
    let key = SecretKey::generate().map_err(|e| key_error(path, e.to_string()))?;
    let mut file = fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .map_err(|e| key_error(path, e.to_string()))?;
    writeln!(file, "{}", hex::encode(key.as_bytes()))
        .and_then(|()| file.sync_all())
        .map_err(|e| key_error(path, e.to_string()))?;
    Ok(key)
}

/// Where the last signing timestamp of a link is kept.
#[derive(Debug, Clone)]
pub struct TimestampFile {
    path: PathBuf,
}

impl TimestampFile {
    pub fn new(path: PathBuf) -> Self {
        Self { path }
    }

    /// The default beside a key file: `<key file>.timestamp`.
    pub fn beside(key_file: &Path) -> Self {
        let mut name = key_file.as_os_str().to_owned();
        name.push(".timestamp");
        Self::new(PathBuf::from(name))
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The floor for a new signer: the persisted timestamp plus [`RESTART_MARGIN_TICKS`], or
    /// 0 when there is no file yet. A file that exists but does not hold a number is an error:
    /// silently starting from 0 could reuse timestamps.
    pub fn load_floor(&self) -> Result<u64, KeyFileError> {
        let text = match fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(self.error(e.to_string())),
        };
        let last: u64 = text
            .trim()
            .parse()
            .map_err(|_| self.error(format!("'{}' is not a timestamp", text.trim())))?;
        Ok(last.saturating_add(RESTART_MARGIN_TICKS))
    }

    /// Writes `last` (atomically: a temporary file renamed over the old one).
    pub fn store(&self, last: u64) -> Result<(), KeyFileError> {
        let mut tmp = self.path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        fs::write(&tmp, format!("{last}\n"))
            .and_then(|()| fs::rename(&tmp, &self.path))
            .map_err(|e| self.error(e.to_string()))
    }

    fn error(&self, why: String) -> KeyFileError {
        KeyFileError::Timestamp {
            path: self.path.clone(),
            why,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_key_is_private_and_loads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fc.key");
        let key = write_new_key(&path).unwrap();
        let mode = fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        assert_eq!(load_key(&path).unwrap(), key);
        let again = write_new_key(&path).unwrap_err().to_string();
        assert!(again.contains("fc.key"), "never overwrites: {again}");
    }

    #[test]
    fn keys_others_can_read_are_refused_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("open.key");
        write_new_key(&path).unwrap();
        fs::set_permissions(&path, fs::Permissions::from_mode(0o644)).unwrap();
        let e = load_key(&path).unwrap_err().to_string();
        assert!(e.contains("open.key") && e.contains("0644"), "{e}");
    }

    #[test]
    fn missing_short_and_non_hex_keys_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let missing = load_key(&dir.path().join("none.key")).unwrap_err();
        assert!(missing.to_string().contains("none.key"), "{missing}");
        for (name, body) in [
            ("short.key", "abcd\n".to_string()),
            ("nothex.key", format!("{}\n", "zz".repeat(32))),
        ] {
            let path = dir.path().join(name);
            fs::write(&path, body).unwrap();
            fs::set_permissions(&path, fs::Permissions::from_mode(0o600)).unwrap();
            let e = load_key(&path).unwrap_err().to_string();
            assert!(e.contains(name), "{e}");
        }
        let raw = dir.path().join("raw.key");
        fs::write(&raw, [9u8; 32]).unwrap();
        fs::set_permissions(&raw, fs::Permissions::from_mode(0o400)).unwrap();
        assert_eq!(load_key(&raw).unwrap(), SecretKey::from_bytes([9; KEY_LEN]));
    }

    #[test]
    fn the_timestamp_floor_survives_a_restart_with_a_margin() {
        let dir = tempfile::tempdir().unwrap();
        let file = TimestampFile::beside(&dir.path().join("fc.key"));
        assert!(file.path().ends_with("fc.key.timestamp"));
        assert_eq!(file.load_floor().unwrap(), 0);
        file.store(1_234).unwrap();
        assert_eq!(file.load_floor().unwrap(), 1_234 + RESTART_MARGIN_TICKS);
        fs::write(file.path(), "yesterday").unwrap();
        let e = file.load_floor().unwrap_err().to_string();
        assert!(e.contains("fc.key.timestamp"), "{e}");
    }
}

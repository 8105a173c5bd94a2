//! MAVLink 2 message signing (<https://mavlink.io/en/guide/message_signing.html>), with the
//! reasons a frame is refused kept apart so that the link can count each one.
//!
//! A signed frame carries a link id, a 48-bit timestamp in 10 µs units since
//! 2015-01-01T00:00:00Z and the first 6 bytes of SHA-256(key ‖ header ‖ payload ‖ CRC ‖ link
//! id ‖ timestamp); the hash is the mavlink crate's (`calculate_signature`). What this module
//! adds is the policy around it:
//!
//! - [`Verifier::check`] refuses a wrong signature, a timestamp not after the last one of the
//!   same stream (link id, system, component: a replay), and a new stream more than a minute
//!   behind the newest timestamp seen (a stale recording), as the specification asks. Unsigned
//!   frames are not refused here: [`Verdict::Unsigned`] lets the caller decide per link.
//! - [`Signer`] stamps with a clock that never goes back: the wall clock, or one past the last
//!   timestamp used, whichever is later, starting after the timestamp persisted by the previous
//!   run (see [`crate::keyfile`]).
//!
//! Pure but for [`timestamp_now`]: the caller passes the time (`now_ts`).

use std::collections::HashMap;
use std::time::{SystemTime, UNIX_EPOCH};

use mavlink::consts::v2::{IFLAG_SIGNED, SIGNATURE_VALUE_SIZE};
use mavlink::{MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message};

/// Length of a signing key [bytes].
pub const KEY_LEN: usize = 32;

/// 2015-01-01T00:00:00Z as Unix time [s]: the epoch of signing timestamps.
const SIGNING_EPOCH_UNIX_S: u64 = 1_420_070_400;

/// A new stream whose first timestamp is this far behind the newest one seen is refused
/// (one minute, in 10 µs units, as the specification says).
pub const STALE_STREAM_TICKS: u64 = 60 * 100_000;

/// Signing timestamps span 48 bits.
const TIMESTAMP_MASK: u64 = (1 << 48) - 1;

/// A 32-byte signing secret. `Debug` does not print it.
#[derive(Clone, PartialEq, Eq)]
pub struct SecretKey([u8; KEY_LEN]);

impl SecretKey {
    pub fn from_bytes(bytes: [u8; KEY_LEN]) -> Self {
        Self(bytes)
    }

    /// A fresh key from the operating system's random source.
    pub fn generate() -> std::io::Result<Self> {
        use rand::TryRngCore;
        let mut key = [0u8; KEY_LEN];
        rand::rngs::OsRng
            .try_fill_bytes(&mut key)
            .map_err(std::io::Error::other)?;
        Ok(Self(key))
    }

    pub fn as_bytes(&self) -> &[u8; KEY_LEN] {
        &self.0
    }
}

impl std::fmt::Debug for SecretKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SecretKey(..)")
    }
}

/// Now as a signing timestamp (10 µs units since 2015-01-01); 0 if the clock is before then.
pub fn timestamp_now() -> u64 {
    let since_unix = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    let since_epoch_us = since_unix
        .as_micros()
        .saturating_sub(u128::from(SIGNING_EPOCH_UNIX_S) * 1_000_000);
    (since_epoch_us / 10) as u64 & TIMESTAMP_MASK
}

/// Why a signed frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// The signature does not match: another key, or a frame changed on the way.
    BadSignature,
    /// The timestamp is not after the last one of its stream: a replay.
    Replayed,
    /// A new stream that starts more than a minute behind the newest timestamp seen.
    Stale,
}

impl Refusal {
    pub fn as_str(self) -> &'static str {
        match self {
            Refusal::BadSignature => "bad signature",
            Refusal::Replayed => "replayed timestamp",
            Refusal::Stale => "stale timestamp",
        }
    }
}

/// What [`Verifier::check`] made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Signed with our key, timestamp fresh.
    Signed,
    /// No signature (every MAVLink 1 frame, and MAVLink 2 without the signed flag).
    Unsigned,
    Refused(Refusal),
}

/// Checks incoming signatures against one key, remembering each stream's last timestamp.
#[derive(Debug)]
pub struct Verifier {
    key: SecretKey,
    /// (link id, system, component) → last accepted timestamp. Only frames that carry a valid
    /// signature add a stream, so only holders of the key can grow it.
    streams: HashMap<(u8, u32, u8), u64>,
    /// Newest timestamp known: the wall clock or the newest accepted, whichever is later.
    newest: u64,
}

impl Verifier {
    pub fn new(key: SecretKey) -> Self {
        Self {
            key,
            streams: HashMap::new(),
            newest: 0,
        }
    }

    /// Checks `frame` at `now_ts` (a signing timestamp, [`timestamp_now`]). A frame that
    /// passes moves its stream's timestamp forward.
    pub fn check(&mut self, frame: &MAVLinkMessageRaw, now_ts: u64) -> Verdict {
        let MAVLinkMessageRaw::V2(raw) = frame else {
            return Verdict::Unsigned;
        };
        if raw.incompatibility_flags() & IFLAG_SIGNED == 0 {
            return Verdict::Unsigned;
        }
        self.newest = self.newest.max(now_ts);
        let ts = raw.signature_timestamp();
        let stream = (raw.signature_link_id(), raw.system_id(), raw.component_id());
        let mut expected = [0u8; SIGNATURE_VALUE_SIZE];
        raw.calculate_signature(self.key.as_bytes(), &mut expected);
        if expected != raw.signature_value() {
            return Verdict::Refused(Refusal::BadSignature);
        }
        match self.streams.get(&stream) {
            Some(&last) if ts <= last => return Verdict::Refused(Refusal::Replayed),
            None if ts + STALE_STREAM_TICKS < self.newest => {
                return Verdict::Refused(Refusal::Stale)
            }
            _ => {}
        }
        self.streams.insert(stream, ts);
        self.newest = self.newest.max(ts);
        Verdict::Signed
    }
}

/// Signs outgoing frames with one key and link id, on a timestamp that never goes back.
#[derive(Debug)]
pub struct Signer {
    key: SecretKey,
    link_id: u8,
    /// The last timestamp used.
    last: u64,
}

impl Signer {
    /// `floor`: no timestamp at or below it is used (the last one persisted by an earlier run,
    /// plus a margin for what it used after persisting).
    pub fn new(key: SecretKey, link_id: u8, floor: u64) -> Self {
        Self {
            key,
            link_id,
            last: floor,
        }
    }

    /// The last timestamp used (what to persist).
    pub fn last_timestamp(&self) -> u64 {
        self.last
    }

    /// Serialises `msg` as a signed MAVLink 2 frame stamped at `now_ts` (or just after the
    /// last timestamp, if the clock has not moved on).
    pub fn encode<M: Message>(
        &mut self,
        header: MavHeader,
        msg: &M,
        now_ts: u64,
    ) -> MAVLinkV2MessageRaw {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message_for_signing(header, msg);
        self.last = now_ts.max(self.last + 1) & TIMESTAMP_MASK;
        raw.signature_timestamp_bytes_mut()
            .copy_from_slice(&self.last.to_le_bytes()[..6]);
        *raw.signature_link_id_mut() = self.link_id;
        let mut signature = [0u8; SIGNATURE_VALUE_SIZE];
        raw.calculate_signature(self.key.as_bytes(), &mut signature);
        raw.signature_value_mut().copy_from_slice(&signature);
        raw
    }
}

/// Serialises `msg` as MAVLink 2, signed when a signer is given.
pub fn encode<M: Message>(
    header: MavHeader,
    msg: &M,
    signer: Option<&mut Signer>,
    now_ts: u64,
) -> MAVLinkV2MessageRaw {
    match signer {
        Some(s) => s.encode(header, msg, now_ts),
        None => {
            let mut raw = MAVLinkV2MessageRaw::new();
            raw.serialize_message(header, msg);
            raw
        }
    }
}

/// Every CRC-valid frame in `bytes` (one UDP datagram, or a chunk of a byte stream): bytes
/// that are not a frame are skipped, as a MAVLink parser resynchronises on the next magic.
pub fn frames<M: Message>(bytes: &[u8]) -> impl Iterator<Item = MAVLinkMessageRaw> + '_ {
    let mut reader = mavlink::MavlinkReader::new(bytes);
    std::iter::from_fn(move || {
        loop {
            match reader.read_any_raw_message::<M>() {
                Ok(frame) => return Some(frame),
                // The end of the bytes.
                Err(mavlink::error::MessageReadError::Io(_)) => return None,
                Err(mavlink::error::MessageReadError::Parse(_)) => continue,
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavMessage, HEARTBEAT_DATA};

    const NOW: u64 = 60_000_000_000; // about 19 years after 2015

    fn hb(sys: u32) -> (MavHeader, MavMessage) {
        let header = MavHeader {
            system_id: sys,
            component_id: 1,
            sequence: 0,
        };
        (header, MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
    }

    fn key(b: u8) -> SecretKey {
        SecretKey::from_bytes([b; KEY_LEN])
    }

    fn parsed(raw: &MAVLinkV2MessageRaw) -> MAVLinkMessageRaw {
        frames::<MavMessage>(raw.raw_bytes())
            .next()
            .expect("one frame")
    }

    #[test]
    fn a_frame_signed_with_the_key_passes_once_and_its_replay_is_refused() {
        let (h, m) = hb(1);
        let mut signer = Signer::new(key(7), 3, 0);
        let raw = signer.encode(h, &m, NOW);
        let mut verifier = Verifier::new(key(7));
        let frame = parsed(&raw);
        assert_eq!(verifier.check(&frame, NOW), Verdict::Signed);
        assert_eq!(
            verifier.check(&frame, NOW),
            Verdict::Refused(Refusal::Replayed)
        );
        // The next frame of the stream is newer, even with the clock standing still.
        let next = parsed(&signer.encode(h, &m, NOW));
        assert_eq!(verifier.check(&next, NOW), Verdict::Signed);
    }

    #[test]
    fn another_key_or_a_changed_byte_is_a_bad_signature() {
        let (h, m) = hb(1);
        let raw = Signer::new(key(1), 0, 0).encode(h, &m, NOW);
        let mut verifier = Verifier::new(key(2));
        assert_eq!(
            verifier.check(&parsed(&raw), NOW),
            Verdict::Refused(Refusal::BadSignature)
        );
        // Same key, but the sequence byte changed on the way (the CRC no longer matches, so
        // the frame is not even a frame: flip a signature byte instead).
        let mut bytes = raw.raw_bytes().to_vec();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x55;
        let tampered = frames::<MavMessage>(&bytes).next().expect("frame");
        assert_eq!(
            Verifier::new(key(1)).check(&tampered, NOW),
            Verdict::Refused(Refusal::BadSignature)
        );
    }

    #[test]
    fn a_new_stream_older_than_a_minute_is_stale() {
        let (h, m) = hb(1);
        let old = Signer::new(key(1), 0, 0).encode(h, &m, NOW - 2 * STALE_STREAM_TICKS);
        assert_eq!(
            Verifier::new(key(1)).check(&parsed(&old), NOW),
            Verdict::Refused(Refusal::Stale)
        );
        let recent = Signer::new(key(1), 0, 0).encode(h, &m, NOW - STALE_STREAM_TICKS / 2);
        assert_eq!(
            Verifier::new(key(1)).check(&parsed(&recent), NOW),
            Verdict::Signed
        );
    }

    #[test]
    fn unsigned_frames_are_reported_as_unsigned() {
        let (h, m) = hb(1);
        let raw = encode(h, &m, None, NOW);
        assert_eq!(
            Verifier::new(key(1)).check(&parsed(&raw), NOW),
            Verdict::Unsigned
        );
        let mut v1 = Vec::new();
        mavlink::write_versioned_msg(&mut v1, mavlink::MavlinkVersion::V1, h, &m).unwrap();
        let frame = frames::<MavMessage>(&v1).next().expect("v1 frame");
        assert!(matches!(frame, MAVLinkMessageRaw::V1(_)));
        assert_eq!(Verifier::new(key(1)).check(&frame, NOW), Verdict::Unsigned);
    }

    #[test]
    fn the_signer_never_goes_back_below_its_floor_or_its_last_stamp() {
        let (h, m) = hb(1);
        let mut signer = Signer::new(key(1), 0, NOW + 500);
        signer.encode(h, &m, NOW);
        assert_eq!(signer.last_timestamp(), NOW + 501);
        signer.encode(h, &m, NOW + 10_000);
        assert_eq!(signer.last_timestamp(), NOW + 10_000);
        signer.encode(h, &m, NOW);
        assert_eq!(signer.last_timestamp(), NOW + 10_001);
    }

    #[test]
    fn garbage_between_frames_is_skipped() {
        let (h, m) = hb(9);
        let mut bytes = vec![0xFD, 0x00, 0x13, 0x37];
        bytes.extend_from_slice(encode(h, &m, None, NOW).raw_bytes());
        bytes.extend_from_slice(&[0x00, 0x55, 0xFD, 0x01]);
        bytes.extend_from_slice(encode(h, &m, None, NOW).raw_bytes());
        let got: Vec<_> = frames::<MavMessage>(&bytes).collect();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].system_id(), 9);
    }

    #[test]
    fn the_clock_counts_ten_microsecond_ticks_since_2015() {
        let ts = timestamp_now();
        // After 2026-01-01 (11 years) and before 2104, when 48 bits run out.
        assert!(ts > 11 * 365 * 86_400 * 100_000, "{ts}");
        assert!(ts < TIMESTAMP_MASK);
    }
}

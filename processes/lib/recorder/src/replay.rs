//! `cinepilot replay`: an MCAP file's raw channels (`/cinepilot/<topic>`) published on a domain
//! again, with the recorded timing (`speed` times faster), so that a fresh planner, forecaster
//! or tracker runs on recorded inputs.
//!
//! The file is untrusted: a message that is not JSON, names no known topic or fails
//! [`shared_types::Message::validate`] is skipped and counted (the first of each topic logged
//! with the reason), a damaged or truncated file is read up to the damage, and nothing invalid
//! is published. Every absolute time in a message (stamp, `t0_ns`, `t_start_ns`, ...) is moved
//! to the replay's clock, so consumers see fresh data with the recorded spacing.

use crate::channels::bus_topic;
use crate::json::AnyMessage;
use crate::tap::AnyPublisher;
use harness::Bus;
use shared_types::monotonic_ns;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::time::Duration;

/// The messages of a file chosen for replay, in log-time order, and what was skipped.
#[derive(Debug, Default)]
pub struct Loaded {
    /// (log time [ns], message), sorted by log time.
    pub messages: Vec<(u64, AnyMessage)>,
    /// Raw-channel messages skipped, per topic, with the first reason.
    pub skipped: BTreeMap<String, (u64, String)>,
    /// Where reading stopped early, if it did (damaged or truncated file).
    pub damaged: Option<String>,
}

impl Loaded {
    pub fn skipped_total(&self) -> u64 {
        self.skipped.values().map(|(n, _)| n).sum()
    }
}

/// Reads the raw channels of `topics` from the MCAP bytes `buf`.
pub fn load(buf: &[u8], topics: &[&str]) -> Result<Loaded, String> {
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let stream = mcap::MessageStream::new_with_options(buf, options)
        .map_err(|e| format!("not an MCAP file: {e}"))?;
    let mut out = Loaded::default();
    for (i, m) in stream.enumerate() {
        let m = match m {
            Ok(m) => m,
            Err(e) if i == 0 => {
                return Err(format!("not an MCAP file, or damaged at its start: {e}"))
            }
            Err(e) => {
                out.damaged = Some(format!("after {i} messages: {e}"));
                break;
            }
        };
        let Some(topic) = bus_topic(&m.channel.topic) else {
            continue; // a Foxglove view, not a raw channel
        };
        if !topics.contains(&topic) {
            continue;
        }
        let decoded = if m.channel.message_encoding != "json" {
            Err(format!(
                "encoding '{}', not json",
                m.channel.message_encoding
            ))
        } else {
            serde_json::from_slice(&m.data)
                .map_err(|e| format!("not JSON: {e}"))
                .and_then(|v| AnyMessage::from_json(topic, &v).map_err(|e| e.to_string()))
        };
        match decoded {
            Ok(msg) => out.messages.push((m.log_time, msg)),
            Err(reason) => {
                let e = out
                    .skipped
                    .entry(topic.to_string())
                    .or_insert_with(|| (0, reason.clone()));
                if e.0 == 0 {
                    tracing::warn!(topic, "replay: skipped a message: {reason}");
                }
                e.0 += 1;
            }
        }
    }
    out.messages.sort_by_key(|(t, _)| *t);
    Ok(out)
}

/// What a replay did.
#[derive(Debug, Default)]
pub struct Replayed {
    pub published: BTreeMap<&'static str, u64>,
    pub failed: u64,
    pub loaded: Loaded,
    /// [s] of recording replayed.
    pub span_s: f64,
    /// Stopped by SIGINT/SIGTERM before the end.
    pub interrupted: bool,
}

impl fmt::Display for Replayed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let total: u64 = self.published.values().sum();
        writeln!(
            f,
            "replayed {total} messages over {:.1} s of recording{}",
            self.span_s,
            if self.interrupted {
                " (interrupted)"
            } else {
                ""
            }
        )?;
        for (topic, n) in &self.published {
            writeln!(f, "  {topic:<16} {n:>8}")?;
        }
        write!(f, "  skipped: {}", self.loaded.skipped_total())?;
        for (topic, (n, reason)) in &self.loaded.skipped {
            write!(f, "\n    {topic}: {n} (first: {reason})")?;
        }
        if self.failed > 0 {
            write!(f, "\n  not published (bus errors): {}", self.failed)?;
        }
        if let Some(d) = &self.loaded.damaged {
            write!(f, "\n  the file is damaged; read up to the damage, {d}")?;
        }
        Ok(())
    }
}

/// Publishes the raw channels of `topics` from the MCAP file at `path` on `domain`.
pub fn replay(domain: &str, path: &Path, topics: &[&str], speed: f64) -> Result<Replayed, String> {
    if !(speed.is_finite() && speed > 0.0 && speed <= 1000.0) {
        return Err(format!("--speed {speed}: must be a number in (0, 1000]"));
    }
    let buf = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let loaded = load(&buf, topics).map_err(|e| format!("{}: {e}", path.display()))?;
    drop(buf);
    let bus = Bus::open(domain, "replay").map_err(|e| e.to_string())?;
    let mut publishers: BTreeMap<&'static str, AnyPublisher> = BTreeMap::new();
    for (_, m) in &loaded.messages {
        if !publishers.contains_key(m.topic()) {
            let p = AnyPublisher::open(&bus, m.topic()).map_err(|e| e.to_string())?;
            publishers.insert(m.topic(), p);
        }
    }
    let mut out = Replayed::default();
    let (Some((first, _)), Some((last, _))) = (loaded.messages.first(), loaded.messages.last())
    else {
        out.loaded = loaded;
        return Ok(out);
    };
    let (first, last) = (*first, *last);
    out.span_s = (last - first) as f64 * 1e-9;
    let start = monotonic_ns();
    for (log_ns, m) in &loaded.messages {
        let due = start + ((log_ns - first) as f64 / speed) as u64;
        let now = monotonic_ns();
        if due > now && bus.node().wait(Duration::from_nanos(due - now)).is_err() {
            out.interrupted = true;
            break;
        }
        let mut m = m.clone();
        m.shift_times(due as i64 - m.stamp().t_origin_ns as i64);
        match publishers[m.topic()].send(&m) {
            Ok(()) => *out.published.entry(m.topic()).or_default() += 1,
            Err(e) => {
                out.failed += 1;
                if out.failed.is_power_of_two() {
                    tracing::warn!(topic = m.topic(), "replay: not published: {e}");
                }
            }
        }
    }
    out.loaded = loaded;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::channels::{raw_topic, Channels, ViewOptions};
    use foxglove::{Context, PartialMetadata, Schema};
    use shared_types::{Message, VehicleState};

    fn state(seq: u64, t_ns: u64) -> AnyMessage {
        let mut s = VehicleState::zeroed();
        s.stamp.seq = seq;
        s.stamp.t_origin_ns = t_ns;
        s.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
        s.pos_enu_m = [seq as f64, 0.0, 10.0];
        AnyMessage::VehicleState(Box::new(s))
    }

    #[test]
    fn a_recording_reads_back_in_order_and_bad_messages_are_skipped_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.mcap");
        let ctx = Context::new();
        let mcap = ctx.mcap_writer().create_new_buffered_file(&path).unwrap();
        let mut channels = Channels::new(
            &ctx,
            &["vehicle_state", "trajectory"],
            ViewOptions::default(),
        );
        for i in 0..5 {
            channels.on_message(&state(i, 1_000_000_000 + i * 10_000_000));
        }
        // A hostile writer on the same topic: not JSON, wrong fields, an invalid value.
        let bad = ctx
            .channel_builder(raw_topic("vehicle_state"))
            .message_encoding("json")
            .schema(Schema::new("x", "jsonschema", b"{}".to_vec()))
            .add_metadata("writer", "hostile")
            .build_raw()
            .unwrap();
        let mut nan = state(9, 1).to_json();
        nan["pos_enu_m"][0] = serde_json::json!(1e12);
        for payload in [
            b"{not json".to_vec(),
            b"{\"topic\":\"vehicle_state\"}".to_vec(),
            nan.to_string().into_bytes(),
        ] {
            bad.log_with_meta(&payload, PartialMetadata::with_log_time(5));
        }
        mcap.close().unwrap();

        let buf = std::fs::read(&path).unwrap();
        let loaded = load(&buf, &["vehicle_state"]).unwrap();
        assert_eq!(loaded.messages.len(), 5);
        assert!(loaded.messages.windows(2).all(|w| w[0].0 <= w[1].0));
        assert_eq!(loaded.messages[0].1, state(0, 1_000_000_000));
        let (n, first) = &loaded.skipped["vehicle_state"];
        assert_eq!(*n, 3);
        assert!(first.starts_with("not JSON"), "{first}");
        assert!(loaded.damaged.is_none());
        // Only the topics asked for.
        assert!(load(&buf, &["trajectory"]).unwrap().messages.is_empty());
        // A truncated file reads up to the damage; garbage is refused, not a panic.
        let cut = load(&buf[..buf.len() * 2 / 3], &["vehicle_state"]).unwrap();
        assert!(cut.messages.len() <= 5);
        assert!(load(b"garbage", &["vehicle_state"]).is_err());
        for n in [0, 8, 100, buf.len() / 2] {
            let _ = load(&buf[..n.min(buf.len())], &["vehicle_state"]);
        }
    }
}

//! The bus relayed to Foxglove: the chosen topics taken off the bus ([`Tap`]) and logged on the
//! [`Channels`] of one `foxglove::Context`, whose sinks are an MCAP file (`cinepilot record`,
//! `cinepilot sim`), the WebSocket bridge (`cinepilot view`, `cinepilot sim --view`), or both.
//! Shot requests from the bridge's clients are published here, on the bus loop's thread.

use crate::bridge::Bridge;
use crate::channels::{Channels, Tally, ViewOptions};
use crate::tap::{pump, Ended, Flow, Taken, Tap};
use foxglove::{Context, McapCompression, McapWriteOptions, McapWriterHandle};
use harness::{Bus, Publisher};
use iceoryx2::prelude::SignalHandlingMode;
use shared_types::{ShotRequest, ALL_TOPICS};
use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Topics left out unless named: a range sensor's sweeps, a depth camera's images and the map's
/// blocks run to megabytes a second, more than the rest of a flight together (the map the
/// flight learnt is written at its end anyway).
pub const BULKY_TOPICS: &[&str] = &["depth_frames", "point_scan", "map_update"];

/// The topics of `--topics a,b` (every topic but [`BULKY_TOPICS`] when `None`), checked
/// against the topic table.
pub fn parse_topics(list: Option<&str>) -> Result<Vec<&'static str>, String> {
    let Some(list) = list else {
        return Ok(ALL_TOPICS
            .iter()
            .map(|t| t.name)
            .filter(|n| !BULKY_TOPICS.contains(n))
            .collect());
    };
    list.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|name| {
            shared_types::topics::by_name(name)
                .map(|t| t.name)
                .ok_or_else(|| {
                    let known: Vec<_> = ALL_TOPICS.iter().map(|t| t.name).collect();
                    format!(
                        "--topics: unknown topic '{name}'; known: {}",
                        known.join(", ")
                    )
                })
        })
        .collect()
}

/// What a relay did, for its summary line and the tests.
#[derive(Debug, Clone, Default)]
pub struct Summary {
    /// The MCAP file written, if any.
    pub path: Option<PathBuf>,
    /// Messages per Foxglove channel.
    pub channels: BTreeMap<String, Tally>,
    /// Messages dropped as invalid, per bus topic.
    pub invalid: Vec<(&'static str, u64)>,
    pub jpeg_failed: u64,
    /// Shot requests from bridge clients published on the bus / refused.
    pub bridge_published: u64,
    pub bridge_refused: u64,
    /// [s] how long it ran.
    pub elapsed_s: f64,
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let total: u64 = self.channels.values().map(|t| t.messages).sum();
        match &self.path {
            Some(p) => {
                let bytes = std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
                writeln!(
                    f,
                    "{}: {total} messages in {:.1} s, {:.1} MB",
                    p.display(),
                    self.elapsed_s,
                    bytes as f64 / 1e6
                )?
            }
            None => writeln!(f, "{total} messages in {:.1} s", self.elapsed_s)?,
        }
        for (topic, t) in &self.channels {
            write!(f, "  {topic:<28} {:>8}", t.messages)?;
            if t.held > 0 {
                write!(f, "  ({} with the log time held at the previous)", t.held)?;
            }
            writeln!(f)?;
        }
        let dropped: u64 = self.invalid.iter().map(|(_, n)| n).sum();
        write!(f, "  dropped as invalid: {dropped}")?;
        for (topic, n) in &self.invalid {
            write!(f, " {topic}={n}")?;
        }
        if self.jpeg_failed > 0 {
            write!(f, "; frames not encoded: {}", self.jpeg_failed)?;
        }
        if self.bridge_published + self.bridge_refused > 0 {
            write!(
                f,
                "; bridge shot requests published {}, refused {}",
                self.bridge_published, self.bridge_refused
            )?;
        }
        Ok(())
    }
}

/// Chosen topics of one domain, relayed to the sinks of one context.
pub struct Relay {
    ctx: Arc<Context>,
    bus: Bus,
    tap: Tap,
    channels: Channels,
    mcap: Option<(PathBuf, McapWriterHandle<BufWriter<File>>)>,
    bridge: Option<(Bridge, Publisher<ShotRequest>)>,
    published: u64,
    started: Instant,
}

impl Relay {
    /// Joins `domain` as `node` and subscribes `topics`.
    pub fn open(
        domain: &str,
        node: &str,
        topics: &[&'static str],
        views: ViewOptions,
    ) -> Result<Self, String> {
        let bus = Bus::open(domain, node).map_err(|e| e.to_string())?;
        let tap = Tap::open(&bus, topics)?;
        let ctx = Context::new();
        let channels = Channels::new(&ctx, topics, views);
        Ok(Self {
            ctx,
            bus,
            tap,
            channels,
            mcap: None,
            bridge: None,
            published: 0,
            started: Instant::now(),
        })
    }

    /// Records every channel into a new MCAP file at `path` (zstd chunks).
    pub fn record_to(&mut self, path: &Path) -> Result<(), String> {
        let options = McapWriteOptions::new().compression(Some(McapCompression::Zstd));
        let handle = self
            .ctx
            .mcap_writer_with_options(options)
            .create_new_buffered_file(path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        self.mcap = Some((path.to_path_buf(), handle));
        Ok(())
    }

    /// Serves every channel live on `host:port` and takes shot requests; returns the port.
    pub fn serve(&mut self, host: &str, port: u16) -> Result<u16, String> {
        let publisher = self.bus.publisher().map_err(|e| e.to_string())?;
        let bridge = Bridge::start(&self.ctx, host, port)?;
        let port = bridge.port;
        self.bridge = Some((bridge, publisher));
        Ok(port)
    }

    /// Relays until `stop` is set, `duration` has passed, or (with `signals` =
    /// `HandleTerminationRequests`) SIGINT/SIGTERM; `progress` gets the count of messages
    /// taken so far about once a second.
    pub fn run(
        &mut self,
        signals: SignalHandlingMode,
        stop: &AtomicBool,
        duration: Option<Duration>,
        progress: &mut dyn FnMut(u64),
    ) -> Result<Ended, String> {
        let until = duration.map(|d| Instant::now() + d);
        let mut next_progress = Instant::now() + Duration::from_secs(1);
        let tap = &self.tap;
        let channels = &mut self.channels;
        let taken = std::cell::Cell::new(0u64);
        let on = &mut |t: Taken<'_>| {
            taken.set(taken.get() + 1);
            match t {
                Taken::Message(m) => channels.on_message(&m),
                Taken::Frame(f) => channels.on_frame(f.header(), f.pixels()),
                Taken::DepthFrame(f) => channels.on_depth_frame(f.header(), f.pixels()),
            }
        };
        let bridge = &self.bridge;
        let published = &mut self.published;
        let mut pending = Vec::new();
        let ended = pump(tap, signals, Duration::from_millis(20), on, &mut || {
            if let Some((b, publisher)) = bridge {
                pending.extend(b.inbox.try_iter());
                for r in pending.drain(..) {
                    match publisher.send(r, shared_types::monotonic_ns()) {
                        Ok(_) => *published += 1,
                        Err(e) => tracing::warn!("bridge: shot request not published: {e}"),
                    }
                }
            }
            if Instant::now() >= next_progress {
                next_progress += Duration::from_secs(1);
                progress(taken.get());
            }
            let done = stop.load(Ordering::Relaxed) || until.is_some_and(|u| Instant::now() >= u);
            if done {
                Flow::Stop
            } else {
                Flow::Continue
            }
        })?;
        Ok(ended)
    }

    /// What has been relayed so far.
    pub fn summary(&self) -> Summary {
        let (published, refused) = self.bridge.as_ref().map_or((0, 0), |(b, _)| {
            (self.published, b.counts.refused.load(Ordering::Relaxed))
        });
        Summary {
            path: self.mcap.as_ref().map(|(p, _)| p.clone()),
            channels: self.channels.tallies(),
            invalid: self.tap.invalid(),
            jpeg_failed: self.channels.jpeg_failed,
            bridge_published: published,
            bridge_refused: refused,
            elapsed_s: self.started.elapsed().as_secs_f64(),
        }
    }

    /// Stops the bridge and closes the MCAP file (its summary and footer written: the file is
    /// complete), and says what was relayed.
    pub fn finish(mut self) -> Result<Summary, String> {
        let summary = self.summary();
        if let Some((mut b, _)) = self.bridge.take() {
            b.stop();
        }
        if let Some((path, handle)) = self.mcap.take() {
            handle
                .close()
                .map_err(|e| format!("{}: cannot finish the file: {e}", path.display()))?;
        }
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_are_every_topic_or_the_named_ones_and_a_misspelt_one_is_named() {
        assert_eq!(
            parse_topics(None).unwrap().len(),
            ALL_TOPICS.len() - BULKY_TOPICS.len()
        );
        assert_eq!(
            parse_topics(Some("trajectory, shot")).unwrap(),
            ["trajectory", "shot"]
        );
        let e = parse_topics(Some("trajectory,shots")).unwrap_err();
        assert!(e.contains("'shots'") && e.contains("known: frames"), "{e}");
    }
}

//! Latency accounting: HdrHistograms of cycle compute time and of end-to-end latency per input,
//! summarised about once a second on the stats topic (with the stage's counters) and dumped in
//! full at shutdown.

use crate::counters::{Counter, Counters, Throttle};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use shared_types::stats::{name, LatencySeries, StageStats, MAX_SERIES};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Longest latency a histogram tracks [ns]; longer values are clamped to it (60 s).
const MAX_TRACKED_NS: u64 = 60_000_000_000;

fn new_histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, MAX_TRACKED_NS, 3).expect("static histogram bounds are valid")
}

/// The column titles that go with [`columns`].
pub const COLUMNS: &str = "   count      p50      p90      p99    p99.9       max  misses invalid";

/// The numbers of one series as fixed-width table columns (for `top`, reports and dumps).
pub fn columns(s: &LatencySeries) -> String {
    format!(
        "{:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7}",
        s.count, s.p50_us, s.p90_us, s.p99_us, s.p999_us, s.max_us, s.misses, s.invalid
    )
}

/// One latency series with its counters.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    /// [ns]
    pub hist: Histogram<u64>,
    pub misses: u64,
    pub invalid: u64,
}

impl Series {
    pub fn new(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            hist: new_histogram(),
            misses: 0,
            invalid: 0,
        }
    }

    /// Records one latency [ns], clamped into the tracked range.
    pub fn record_ns(&mut self, ns: u64) {
        self.hist.saturating_record(ns.clamp(1, MAX_TRACKED_NS));
    }

    /// The bus form of this series (microseconds).
    pub fn summary(&self) -> LatencySeries {
        let q = |q: f64| {
            if self.hist.is_empty() {
                0
            } else {
                self.hist.value_at_quantile(q) / 1000
            }
        };
        LatencySeries {
            name: name(&self.name),
            count: self.hist.len(),
            misses: self.misses,
            invalid: self.invalid,
            p50_us: q(0.5),
            p90_us: q(0.9),
            p99_us: q(0.99),
            p999_us: q(0.999),
            max_us: if self.hist.is_empty() {
                0
            } else {
                self.hist.max() / 1000
            },
        }
    }
}

/// The receive-side counters of one input.
#[derive(Debug, Clone)]
pub struct InputStats {
    /// End-to-end latency: receive time minus the message's origin time.
    pub e2e: Series,
    /// Messages taken off the bus (valid or not).
    pub received: u64,
    /// Messages whose sequence number skipped ahead (lost or overwritten in a latest-value queue).
    pub gaps: u64,
    /// Times the publisher's sequence started again (a restarted publisher).
    pub restarts: u64,
    /// [ns] when the last valid message arrived; 0 before the first.
    pub last_rx_ns: u64,
    /// When to log a dropped invalid message (the first, then at most every 10 s).
    pub invalid_log: Throttle,
    last_seq: Option<u64>,
}

impl InputStats {
    pub fn new(topic: &str) -> Self {
        Self {
            e2e: Series::new(format!("e2e.{topic}")),
            received: 0,
            gaps: 0,
            restarts: 0,
            last_rx_ns: 0,
            invalid_log: Throttle::default(),
            last_seq: None,
        }
    }

    /// Accounts one received message with sequence `seq` and origin `t_origin_ns`, seen at `now_ns`.
    pub fn on_valid(&mut self, seq: u64, t_origin_ns: u64, now_ns: u64) {
        self.received += 1;
        match self.last_seq {
            Some(last) if seq > last + 1 => self.gaps += 1,
            Some(last) if seq <= last => self.restarts += 1,
            _ => {}
        }
        self.last_seq = Some(seq);
        self.last_rx_ns = now_ns;
        self.e2e.record_ns(now_ns.saturating_sub(t_origin_ns));
    }

    /// Accounts one message that failed validation (dropped).
    pub fn on_invalid(&mut self) {
        self.received += 1;
        self.e2e.invalid += 1;
    }
}

/// A process's own series: the cycle compute time, plus extra series it chooses to record.
#[derive(Debug)]
pub struct Recorder {
    pub process: String,
    pub cycle: Series,
    /// [ns] the compute time above which a cycle counts as a miss.
    pub cycle_deadline_ns: Option<u64>,
    pub extra: Vec<Series>,
    /// What the stage says it is waiting for (on the stats topic); empty: nothing.
    pub status: String,
    /// The stage's named counters (on the stats topic).
    pub counters: Counters,
    started_ns: u64,
}

impl Recorder {
    pub fn new(process: &str, cycle_deadline_ns: Option<u64>) -> Self {
        Self {
            process: process.to_string(),
            cycle: Series::new("cycle"),
            cycle_deadline_ns,
            extra: Vec::new(),
            status: String::new(),
            counters: Counters::default(),
            started_ns: shared_types::monotonic_ns(),
        }
    }

    /// Records one cycle's compute time and counts it as a miss past the cycle deadline.
    pub fn record_cycle(&mut self, ns: u64) {
        self.cycle.record_ns(ns);
        if self.cycle_deadline_ns.is_some_and(|d| ns > d) {
            self.cycle.misses += 1;
        }
    }

    /// The extra series named `name`, created on first use.
    pub fn series(&mut self, name: &str) -> &mut Series {
        if let Some(i) = self.extra.iter().position(|s| s.name == name) {
            return &mut self.extra[i];
        }
        self.extra.push(Series::new(name));
        self.extra.last_mut().expect("just pushed")
    }

    /// The counter `name`, registered on first use (see [`Counters::register`]).
    pub fn counter(&mut self, name: &str) -> Counter {
        self.counters.register(name)
    }

    /// Every series: the cycle, the inputs' end-to-end series, then the extra ones.
    pub fn all<'a>(&'a self, inputs: &'a [InputStats]) -> impl Iterator<Item = &'a Series> + 'a {
        std::iter::once(&self.cycle)
            .chain(inputs.iter().map(|i| &i.e2e))
            .chain(self.extra.iter())
    }

    /// The stats message for this moment (the first [`MAX_SERIES`] series, the counters).
    pub fn summary(&self, inputs: &[InputStats]) -> StageStats {
        let mut s: StageStats = <StageStats as shared_types::Message>::zeroed();
        s.process = name(&self.process);
        s.pid = std::process::id();
        s.uptime_s = (shared_types::monotonic_ns() - self.started_ns) as f64 * 1e-9;
        let mut n = 0;
        for (slot, series) in s.series.iter_mut().zip(self.all(inputs)) {
            *slot = series.summary();
            n += 1;
        }
        s.n_series = n.min(MAX_SERIES) as u32;
        s.status = shared_types::stats::status(&self.status);
        self.counters.fill(&mut s);
        s
    }

    /// Writes every series to `dir`: `<process>-<pid>.hlog` (an HdrHistogram interval log, one
    /// tagged histogram per series, readable by HdrHistogram's tools) and `<process>-<pid>.txt`
    /// (a percentile table for people). Returns the paths written.
    pub fn dump(&self, inputs: &[InputStats], dir: &Path) -> std::io::Result<Vec<PathBuf>> {
        std::fs::create_dir_all(dir)?;
        let stem = format!("{}-{}", self.process, std::process::id());
        let hlog = dir.join(format!("{stem}.hlog"));
        let txt = dir.join(format!("{stem}.txt"));
        let mut log_bytes = Vec::new();
        {
            let mut serializer = V2DeflateSerializer::new();
            let mut writer = IntervalLogWriterBuilder::new()
                .add_comment(&format!(
                    "CinePilot {} latency histograms [ns]",
                    self.process
                ))
                .with_max_value_divisor(1e6)
                .begin_log_with(&mut log_bytes, &mut serializer)?;
            let uptime =
                std::time::Duration::from_nanos(shared_types::monotonic_ns() - self.started_ns);
            for series in self.all(inputs) {
                let tag = Tag::new(&series.name);
                writer
                    .write_histogram(&series.hist, std::time::Duration::ZERO, uptime, tag)
                    .map_err(|e| std::io::Error::other(format!("{e:?}")))?;
            }
        }
        std::fs::write(&hlog, log_bytes)?;
        let mut f = std::fs::File::create(&txt)?;
        writeln!(f, "{:<24} {}", "series [us]", COLUMNS)?;
        for series in self.all(inputs) {
            writeln!(f, "{:<24} {}", series.name, columns(&series.summary()))?;
        }
        if self.counters.values().next().is_some() {
            writeln!(f, "\n{:<24} {:>8}", "counter", "value")?;
        }
        for (counter, value) in self.counters.values() {
            writeln!(f, "{counter:<24} {value:>8}")?;
        }
        Ok(vec![hlog, txt])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_gaps_and_restarts_are_counted() {
        let mut s = InputStats::new("x");
        for seq in [0, 1, 2, 5, 6, 0, 1] {
            s.on_valid(seq, 0, 1000);
        }
        assert_eq!((s.received, s.gaps, s.restarts), (7, 1, 1));
    }

    #[test]
    fn cycles_over_the_deadline_are_misses() {
        let mut r = Recorder::new("p", Some(1_000_000));
        r.record_cycle(500_000);
        r.record_cycle(2_000_000);
        assert_eq!(r.cycle.misses, 1);
        let s = r.summary(&[]);
        assert_eq!(s.n_series, 1);
        assert_eq!(s.series[0].count, 2);
        assert!(s.series[0].max_us >= 1999, "{:?}", s.series[0]);
    }

    #[test]
    fn dump_writes_a_readable_interval_log_and_table() {
        let dir = tempfile::tempdir().unwrap();
        let mut r = Recorder::new("probe", None);
        let mut input = InputStats::new("frames");
        for i in 0..100u64 {
            r.record_cycle(10_000 + i);
            input.on_valid(i, 0, 50_000 + i * 1000);
        }
        let paths = r.dump(&[input], dir.path()).unwrap();
        let log = std::fs::read(&paths[0]).unwrap();
        let tags: Vec<String> =
            hdrhistogram::serialization::interval_log::IntervalLogIterator::new(&log)
                .filter_map(|e| match e {
                    Ok(hdrhistogram::serialization::interval_log::LogEntry::Interval(h)) => {
                        h.tag().map(|t| t.as_str().to_string())
                    }
                    _ => None,
                })
                .collect();
        assert_eq!(tags, ["cycle", "e2e.frames"]);
        let table = std::fs::read_to_string(&paths[1]).unwrap();
        assert!(table.contains("e2e.frames"), "{table}");
    }
}

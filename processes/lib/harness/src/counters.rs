//! A stage's named counters and rate-limited logging, kept by the harness so that no stage
//! writes its own periodic report or log throttle.
//!
//! A stage registers a [`Counter`] once ([`crate::Setup::counter`], or
//! [`crate::Recorder::counter`] from a cycle) and bumps it in the hot path: an atomic add on a
//! shared cell, no allocation, no lock. The loop publishes every counter with the stage's
//! latency summary on the `stats` topic (`cinepilot top` shows them) and logs one `counters`
//! line every [`LOG_PERIOD`] when any of them changed. A [`Throttle`] lets a stage warn about
//! the first occurrence of a failure and then at most once per period, with the count since.

use shared_types::monotonic_ns;
use shared_types::stats::{name, StageCounter, StageStats, MAX_COUNTERS};
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// How often the loop logs the counters' line (when something changed), and the period of a
/// [`Throttle::default`].
pub const LOG_PERIOD: Duration = Duration::from_secs(10);

/// One named counter; clones share the value (the handle is a reference count).
#[derive(Debug, Clone, Default)]
pub struct Counter(Arc<AtomicU64>);

impl Counter {
    /// Counts one occurrence.
    pub fn incr(&self) {
        self.add(1);
    }

    /// Counts `n` occurrences.
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    /// Sets the value: for a count an algorithm keeps itself (the link's protocol counters) or
    /// a level (voxels known), mirrored into the stats.
    pub fn set(&self, value: u64) {
        self.0.store(value, Ordering::Relaxed);
    }

    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// A counter's name and where its value comes from in a library's counters struct `S`.
pub type Field<S> = (&'static str, fn(&S) -> u64);

/// Counters that mirror the fields of a counters struct an algorithm keeps itself (the
/// autopilot's session, the localiser), so the library stays free of the harness: the stage
/// calls [`Mirror::update`] after each step.
#[derive(Debug)]
pub struct Mirror<S: 'static> {
    fields: &'static [Field<S>],
    counters: Vec<Counter>,
}

impl<S> Mirror<S> {
    /// Registers one counter per field in `counters`.
    pub fn new(counters: &mut Counters, fields: &'static [Field<S>]) -> Self {
        let counters = fields.iter().map(|(n, _)| counters.register(n)).collect();
        Self { fields, counters }
    }

    /// Sets every counter from `s`.
    pub fn update(&self, s: &S) {
        for ((_, field), counter) in self.fields.iter().zip(&self.counters) {
            counter.set(field(s));
        }
    }
}

/// Every counter of one stage, in the order registered.
#[derive(Debug, Default)]
pub struct Counters {
    entries: Vec<Entry>,
    /// [ns] when the last line was logged (0: never).
    logged_ns: u64,
}

#[derive(Debug)]
struct Entry {
    name: String,
    counter: Counter,
    /// The value in the last logged line.
    logged: u64,
}

impl Counters {
    /// The counter `name`: registered on first use, the same handle after. Names are cut at 23
    /// bytes on the bus; counters past the [`MAX_COUNTERS`]th are logged but not published.
    pub fn register(&mut self, name: &str) -> Counter {
        if let Some(e) = self.entries.iter().find(|e| e.name == name) {
            return e.counter.clone();
        }
        if self.entries.len() == MAX_COUNTERS {
            tracing::warn!(
                counter = name,
                "more than {MAX_COUNTERS} counters: this one is logged, not published on stats"
            );
        }
        let counter = Counter::default();
        self.entries.push(Entry {
            name: name.to_string(),
            counter: counter.clone(),
            logged: 0,
        });
        counter
    }

    /// Each counter's name and value, in the order registered.
    pub fn values(&self) -> impl Iterator<Item = (&str, u64)> + '_ {
        self.entries
            .iter()
            .map(|e| (e.name.as_str(), e.counter.get()))
    }

    /// Writes the first [`MAX_COUNTERS`] counters into the stats message.
    pub fn fill(&self, stats: &mut StageStats) {
        let mut n = 0;
        for (slot, (k, v)) in stats.counters.iter_mut().zip(self.values()) {
            *slot = StageCounter {
                name: name(k),
                value: v,
            };
            n += 1;
        }
        stats.n_counters = n as u32;
    }

    /// The line to log at `now_ns`, once [`LOG_PERIOD`] has passed since the last one and a
    /// counter changed since: `name=value` for each, followed by `(+delta)` for those that
    /// changed. `None` otherwise.
    pub fn line_due(&mut self, now_ns: u64) -> Option<String> {
        let period = LOG_PERIOD.as_nanos() as u64;
        if self.logged_ns != 0 && now_ns.saturating_sub(self.logged_ns) < period {
            return None;
        }
        if self.entries.iter().all(|e| e.counter.get() == e.logged) {
            return None;
        }
        self.logged_ns = now_ns.max(1);
        let mut line = String::new();
        for e in &mut self.entries {
            let v = e.counter.get();
            let _ = write!(
                line,
                "{}{}={v}",
                if line.is_empty() { "" } else { " " },
                e.name
            );
            if v != e.logged {
                let _ = write!(line, "({:+})", v as i128 - e.logged as i128);
            }
            e.logged = v;
        }
        Some(line)
    }
}

/// Rate-limited logging of one kind of event: the first occurrence is logged, later ones at
/// most once per period, each time with how many occurred since the last line (so a flood of
/// bad input costs one line per period, and none is silently lost: the counter has them all).
///
/// ```
/// let mut bad = harness::Throttle::default();
/// for i in 0..1000 {
///     if let Some(n) = bad.hit() {
///         tracing::warn!(occurrences = n, "bad input #{i}");
///     }
/// }
/// ```
#[derive(Debug, Clone)]
pub struct Throttle {
    period_ns: u64,
    /// [ns] when the next line may be logged (0: at the first occurrence).
    next_ns: u64,
    /// Occurrences not logged yet.
    pending: u64,
    /// The total last given to [`Throttle::reached`].
    total: u64,
}

impl Default for Throttle {
    /// A throttle of [`LOG_PERIOD`].
    fn default() -> Self {
        Self::new(LOG_PERIOD)
    }
}

impl Throttle {
    pub fn new(period: Duration) -> Self {
        Self {
            period_ns: period.as_nanos() as u64,
            next_ns: 0,
            pending: 0,
            total: 0,
        }
    }

    /// Counts one occurrence now; `Some(n)` when it should be logged, `n` being the
    /// occurrences since the last logged one, this one included.
    pub fn hit(&mut self) -> Option<u64> {
        self.hits_at(monotonic_ns(), 1)
    }

    /// [`Throttle::hit`] for `n` occurrences seen at once (a library's counter that rose by
    /// `n`); `n = 0` counts nothing and logs nothing.
    pub fn hits(&mut self, n: u64) -> Option<u64> {
        match n {
            0 => None,
            n => self.hits_at(monotonic_ns(), n),
        }
    }

    /// [`Throttle::hits`] for a count a library keeps itself, now `total`: counts its rise
    /// since the last call.
    pub fn reached(&mut self, total: u64) -> Option<u64> {
        let rise = total.saturating_sub(self.total);
        self.total = total;
        self.hits(rise)
    }

    /// [`Throttle::hit`] at `now_ns`.
    pub fn hit_at(&mut self, now_ns: u64) -> Option<u64> {
        self.hits_at(now_ns, 1)
    }

    fn hits_at(&mut self, now_ns: u64, n: u64) -> Option<u64> {
        self.pending += n;
        if now_ns < self.next_ns {
            return None;
        }
        self.next_ns = now_ns.saturating_add(self.period_ns).max(1);
        Some(std::mem::take(&mut self.pending))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn a_throttle_logs_the_first_occurrence_then_once_per_period_with_the_count_since() {
        let mut t = Throttle::new(Duration::from_secs(10));
        let logged: Vec<(u64, u64)> = (0..100u64)
            .filter_map(|i| t.hit_at(5 * S + i * S / 2).map(|n| (i, n)))
            .collect();
        // Occurrences every 0.5 s from 5 s on: logged at 5 s, 15 s, 25 s, 35 s, 45 s.
        assert_eq!(logged, [(0, 1), (20, 20), (40, 20), (60, 20), (80, 20)]);
    }

    #[test]
    fn a_throttle_on_a_librarys_count_logs_its_rises() {
        let mut t = Throttle::new(Duration::from_secs(3600));
        assert_eq!(t.reached(0), None, "no occurrence yet");
        assert_eq!(t.reached(4), Some(4), "the first rise is logged");
        assert_eq!(t.reached(9), None, "within the period");
        assert_eq!(t.reached(9), None);
    }

    #[test]
    fn registering_a_name_twice_gives_the_same_counter() {
        let mut c = Counters::default();
        let a = c.register("refused");
        c.register("refused").add(2);
        a.incr();
        assert_eq!(c.values().collect::<Vec<_>>(), [("refused", 3)]);
    }

    #[test]
    fn the_counters_line_comes_once_per_period_and_only_after_a_change() {
        let mut c = Counters::default();
        let (sent, lost) = (c.register("sent"), c.register("lost"));
        assert_eq!(c.line_due(S), None, "nothing counted yet");
        sent.add(5);
        assert_eq!(c.line_due(2 * S).as_deref(), Some("sent=5(+5) lost=0"));
        sent.incr();
        assert_eq!(c.line_due(5 * S), None, "within the period");
        lost.incr();
        assert_eq!(c.line_due(12 * S).as_deref(), Some("sent=6(+1) lost=1(+1)"));
        assert_eq!(c.line_due(30 * S), None, "nothing changed");
    }

    #[test]
    fn a_mirror_sets_each_counter_from_its_field() {
        static FIELDS: [Field<(u64, u64)>; 2] = [("a", |s| s.0), ("b", |s| s.1)];
        let mut c = Counters::default();
        let m = Mirror::new(&mut c, &FIELDS);
        m.update(&(4, 9));
        assert_eq!(c.values().collect::<Vec<_>>(), [("a", 4), ("b", 9)]);
    }

    #[test]
    fn counters_fill_the_stats_message_in_registration_order() {
        let mut c = Counters::default();
        c.register("holds").set(7);
        c.register("setpoints").add(3);
        let mut st = <StageStats as shared_types::Message>::zeroed();
        c.fill(&mut st);
        assert_eq!(st.n_counters, 2);
        assert_eq!(shared_types::stats::name_str(&st.counters[0].name), "holds");
        assert_eq!((st.counters[0].value, st.counters[1].value), (7, 3));
    }
}

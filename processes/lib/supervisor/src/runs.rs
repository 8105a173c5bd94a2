//! Latency summaries kept across restarts. A process publishes its summary since its own
//! start, so after a kill or a hang the next run starts from zero: without this, the report
//! would show only the last run and lose the misses of the run that died. Each run's latest
//! summary is kept (by pid) and the report gets them merged: counts, deadline misses and
//! invalid inputs add up; a percentile of the merge is the worst of the runs' (an upper bound:
//! the summaries carry no histogram to merge exactly; the full histograms of runs that ended
//! cleanly are in `system.stats_dir`).

use shared_types::stats::{name_str, LatencySeries, StageStats};
use std::collections::BTreeMap;

/// Every run's latest summary, per process.
#[derive(Debug, Default)]
pub struct RunHistory {
    runs: BTreeMap<String, Vec<StageStats>>,
}

impl RunHistory {
    /// Takes a summary: it replaces the same run's earlier one, or starts a new run.
    pub fn take(&mut self, st: &StageStats) {
        let runs = self.runs.entry(name_str(&st.process)).or_default();
        match runs.last_mut() {
            Some(last) if last.pid == st.pid => *last = *st,
            _ => runs.push(*st),
        }
    }

    /// How many runs of `process` published a summary.
    pub fn runs(&self, process: &str) -> usize {
        self.runs.get(process).map_or(0, Vec::len)
    }

    /// Every process's runs merged into one summary (the last run's pid, status and uptime).
    pub fn merged(&self) -> BTreeMap<String, StageStats> {
        self.runs
            .iter()
            .filter_map(|(k, v)| merge(v).map(|s| (k.clone(), s)))
            .collect()
    }
}

fn merge(runs: &[StageStats]) -> Option<StageStats> {
    let mut out = *runs.last()?;
    let mut series: Vec<LatencySeries> = Vec::new();
    for run in runs {
        for s in &run.series[..(run.n_series as usize).min(run.series.len())] {
            if let Some(m) = series.iter_mut().find(|m| m.name == s.name) {
                m.count += s.count;
                m.misses += s.misses;
                m.invalid += s.invalid;
                m.p50_us = m.p50_us.max(s.p50_us);
                m.p90_us = m.p90_us.max(s.p90_us);
                m.p99_us = m.p99_us.max(s.p99_us);
                m.p999_us = m.p999_us.max(s.p999_us);
                m.max_us = m.max_us.max(s.max_us);
            } else if series.len() < out.series.len() {
                series.push(*s);
            }
        }
    }
    out.n_series = series.len() as u32;
    out.series = [LatencySeries::default(); shared_types::stats::MAX_SERIES];
    out.series[..series.len()].copy_from_slice(&series);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::stats::name;

    fn summary(pid: u32, cycles: u64, misses: u64, p99_us: u64) -> StageStats {
        let mut st: StageStats = blank();
        st.process = name("planner");
        st.pid = pid;
        st.n_series = 1;
        st.series[0] = LatencySeries {
            name: name("cycle"),
            count: cycles,
            misses,
            p50_us: p99_us / 2,
            p99_us,
            max_us: p99_us * 2,
            ..LatencySeries::default()
        };
        st
    }

    fn blank() -> StageStats {
        StageStats {
            stamp: Default::default(),
            process: [0; 24],
            pid: 0,
            n_series: 0,
            uptime_s: 0.0,
            series: [LatencySeries::default(); shared_types::stats::MAX_SERIES],
            status: [0; shared_types::stats::STATUS_LEN],
            n_counters: 0,
            _pad: 0,
            counters: [Default::default(); shared_types::stats::MAX_COUNTERS],
        }
    }

    #[test]
    fn a_killed_runs_misses_stay_in_the_report() {
        let mut h = RunHistory::default();
        h.take(&summary(10, 50, 1, 900));
        h.take(&summary(10, 100, 3, 1000)); // the same run, later
        h.take(&summary(11, 40, 0, 700)); // restarted
        assert_eq!(h.runs("planner"), 2);
        let m = h.merged()["planner"];
        assert_eq!(m.pid, 11);
        assert_eq!(m.n_series, 1);
        let s = m.series[0];
        assert_eq!((s.count, s.misses), (140, 3));
        assert_eq!((s.p99_us, s.max_us), (1000, 2000), "the worst run's");
    }
}

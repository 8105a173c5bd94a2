//! `cinepilot top`: a live table of every stage's latency summary and counters, from the stats
//! topic.

use harness::latency::{columns, COLUMNS};
use harness::Bus;
use rt_config::SystemConfig;
use shared_types::stats::{name_str, status_str, StageStats};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::io::IsTerminal;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The table of the latest summary of each process.
pub fn table(latest: &BTreeMap<String, StageStats>) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<12} {:>7} {:<22} {COLUMNS}",
        "process", "pid", "series [us]"
    );
    if latest.is_empty() {
        let _ = writeln!(out, "(no stage has published stats yet)");
    }
    for (process, st) in latest {
        for (i, s) in st.series[..st.n_series as usize].iter().enumerate() {
            let (p, pid) = if i == 0 {
                (process.as_str(), st.pid.to_string())
            } else {
                ("", String::new())
            };
            let _ = writeln!(
                out,
                "{p:<12} {pid:>7} {:<22} {}",
                name_str(&s.name),
                columns(s)
            );
        }
        let status = status_str(&st.status);
        if !status.is_empty() {
            let _ = writeln!(out, "{:<12} {:>7} {status}", "", "");
        }
        for line in counter_lines(st) {
            let _ = writeln!(out, "{:<12} {:>7} {line}", "", "");
        }
    }
    out
}

/// Width of a line of counters, so that a table row stays under 110 columns.
const COUNTER_LINE: usize = 88;

/// The stage's counters as `name=value` pairs, a few to a line.
fn counter_lines(st: &StageStats) -> Vec<String> {
    let n = (st.n_counters as usize).min(st.counters.len());
    let mut lines: Vec<String> = Vec::new();
    for c in &st.counters[..n] {
        let pair = format!("{}={}", name_str(&c.name), c.value);
        match lines.last_mut() {
            Some(l) if l.len() + 1 + pair.len() <= COUNTER_LINE => {
                l.push(' ');
                l.push_str(&pair);
            }
            _ => lines.push(pair),
        }
    }
    lines
}

pub fn run(cfg: &SystemConfig, count: Option<u64>) -> Result<ExitCode, String> {
    let bus = Bus::open(&cfg.system.domain, "top").map_err(|e| e.to_string())?;
    let sub = bus
        .subscriber::<StageStats>(shared_types::topics::STATS.max_queue)
        .map_err(|e| e.to_string())?;
    let tty = std::io::stdout().is_terminal();
    let mut latest = BTreeMap::new();
    let mut printed = 0;
    let mut next = Instant::now() + Duration::from_secs(1);
    loop {
        sub.take_each(|st| {
            latest.insert(name_str(&st.process), *st);
        });
        if Instant::now() >= next {
            next += Duration::from_secs(1);
            if tty {
                print!("\x1b[2J\x1b[H");
            }
            println!("cinepilot top: domain '{}'", cfg.system.domain);
            println!("{}", table(&latest));
            printed += 1;
            if count.is_some_and(|c| printed >= c) {
                return Ok(ExitCode::SUCCESS);
            }
        }
        if bus.node().wait(Duration::from_millis(50)).is_err() {
            return Ok(ExitCode::SUCCESS);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::stats::{name, StageCounter};
    use shared_types::Message;

    #[test]
    fn top_shows_each_stages_counters_under_its_series() {
        let mut st = StageStats::zeroed();
        st.process = name("mapper");
        st.n_series = 1;
        st.series[0].name = name("cycle");
        st.n_counters = 30;
        for (i, c) in st.counters[..30].iter_mut().enumerate() {
            *c = StageCounter {
                name: name(&format!("counter_{i}")),
                value: i as u64 * 7,
            };
        }
        let table = table(&BTreeMap::from([("mapper".to_string(), st)]));
        assert!(table.contains("counter_0=0 counter_1=7"), "{table}");
        assert!(table.contains("counter_29=203"), "{table}");
        let counter_lines: Vec<&str> = table.lines().filter(|l| l.contains("counter_")).collect();
        assert!(counter_lines.len() > 1, "{table}");
        assert!(counter_lines.iter().all(|l| l.len() <= 110), "{table}");
    }
}

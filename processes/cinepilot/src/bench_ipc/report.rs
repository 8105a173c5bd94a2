//! The figures of `bench ipc`: one row per case (quantiles from an HdrHistogram of the
//! receiver's samples), the table, a PASS/FAIL verdict per target, and the final JSON line.

use super::iox::Sample;
use hdrhistogram::Histogram;
use serde::Serialize;

/// Samples a quantile needs before it means anything: p99 from 1,000, p99.9 from 10,000.
const P99_MIN_SAMPLES: u64 = 1_000;
const P999_MIN_SAMPLES: u64 = 10_000;

/// Targets of issue 12: iceoryx2's p99 may vary at most this much across payload sizes...
const FLATNESS_MAX: f64 = 1.5;
/// ...and the copying socket must be at least this many times slower at the largest size.
const SOCKET_SLOWER_MIN: f64 = 20.0;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Transport {
    Iceoryx2,
    UnixSocket,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Pacing {
    /// Back to back after each acknowledgement, with the same idle gap for every size.
    #[serde(rename = "max")]
    Max,
    /// 30 Hz, a camera's rate: a pacing check, with too few samples for a tail by default.
    #[serde(rename = "30Hz")]
    Hz30,
}

/// One measured case: which messages of the receiver's samples it owns.
#[derive(Debug, Clone)]
pub struct Case {
    pub transport: Transport,
    pub bytes: usize,
    pub pacing: Pacing,
    /// The sender's message indices of the timed messages (warm-up excluded), ascending.
    pub indices: Vec<u64>,
    /// [Hz] of the whole stream the case's messages took turns in.
    pub rate_hz: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub transport: Transport,
    pub bytes: usize,
    pub pacing: Pacing,
    pub count: u64,
    pub rate_hz: f64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
    /// Whether `count` supports the p99 and the p99.9 (see the thresholds above).
    pub p99_meaningful: bool,
    pub p999_meaningful: bool,
}

impl Row {
    /// The case's row from the receiver's samples of its transport (matched by message index).
    pub fn of(case: &Case, samples: &[Sample]) -> Self {
        let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("static bounds");
        for &(index, ns) in samples {
            if case.indices.binary_search(&index).is_ok() {
                let _ = h.record(ns.max(1));
            }
        }
        let us = |ns: u64| ns as f64 / 1000.0;
        let count = h.len();
        Self {
            transport: case.transport,
            bytes: case.bytes,
            pacing: case.pacing,
            count,
            rate_hz: case.rate_hz,
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p999_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
            p99_meaningful: count >= P99_MIN_SAMPLES,
            p999_meaningful: count >= P999_MIN_SAMPLES,
        }
    }
}

/// A target of the issue, checked.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    pub target: String,
    pub value: f64,
    pub pass: bool,
    /// The verdict rests on fewer samples than its quantile needs.
    pub indicative: bool,
}

fn find(rows: &[Row], t: Transport, bytes: usize, pacing: Pacing) -> Option<&Row> {
    rows.iter()
        .find(|r| r.transport == t && r.bytes == bytes && r.pacing == pacing)
}

/// (a) iceoryx2's p99 at the max rate within 1.5x across sizes; (b) the socket's p50 at the
/// largest size at least 20x iceoryx2's. The p50 is used for (b) because the copy is a fixed
/// cost that the median measures, while both transports' p99 are set by the scheduler.
pub fn verdicts(rows: &[Row], sizes: &[usize]) -> Vec<Verdict> {
    let iox: Vec<&Row> = sizes
        .iter()
        .filter_map(|&b| find(rows, Transport::Iceoryx2, b, Pacing::Max))
        .collect();
    let p99s = iox.iter().map(|r| r.p99_us);
    // A missing size fails the target (NaN compares false).
    let flatness = if iox.len() == sizes.len() {
        p99s.clone().fold(0.0, f64::max) / p99s.fold(f64::INFINITY, f64::min)
    } else {
        f64::NAN
    };
    let big = *sizes.last().expect("sizes");
    let socket = find(rows, Transport::UnixSocket, big, Pacing::Max);
    let iox_big = find(rows, Transport::Iceoryx2, big, Pacing::Max);
    let slower = match (socket, iox_big) {
        (Some(s), Some(i)) => s.p50_us / i.p50_us,
        _ => f64::NAN,
    };
    vec![
        Verdict {
            target: format!(
                "iceoryx2 p99 at max rate, largest/smallest across sizes <= {FLATNESS_MAX}x"
            ),
            value: flatness,
            pass: flatness <= FLATNESS_MAX,
            indicative: iox.len() < sizes.len() || iox.iter().any(|r| !r.p99_meaningful),
        },
        Verdict {
            target: format!(
                "unix-socket p50 / iceoryx2 p50 at {big} B, max rate >= {SOCKET_SLOWER_MIN}x"
            ),
            value: slower,
            pass: slower >= SOCKET_SLOWER_MIN,
            indicative: false,
        },
    ]
}

fn quantile(v: f64, meaningful: bool) -> String {
    if meaningful {
        format!("{v:>9.1}")
    } else {
        format!("{:>9}", "-")
    }
}

/// Prints the table, one line per verdict and the JSON line; `context` goes into the JSON.
pub fn print(rows: &[Row], verdicts: &[Verdict], context: serde_json::Value) {
    println!(
        "{:<12} {:>10} {:>6} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "transport",
        "bytes",
        "pacing",
        "count",
        "rate Hz",
        "p50 us",
        "p99 us",
        "p99.9 us",
        "max us"
    );
    for r in rows {
        let transport = match r.transport {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::UnixSocket => "unix-socket",
        };
        let pacing = match r.pacing {
            Pacing::Max => "max",
            Pacing::Hz30 => "30Hz",
        };
        println!(
            "{:<12} {:>10} {:>6} {:>7} {:>9.0} {:>9.1} {} {} {:>9.1}",
            transport,
            r.bytes,
            pacing,
            r.count,
            r.rate_hz,
            r.p50_us,
            quantile(r.p99_us, r.p99_meaningful),
            quantile(r.p999_us, r.p999_meaningful),
            r.max_us
        );
    }
    println!(
        "(-: too few samples for the quantile: p99 needs {P99_MIN_SAMPLES}, \
         p99.9 {P999_MIN_SAMPLES}; the 30 Hz rows are a pacing check)"
    );
    for v in verdicts {
        println!(
            "{} {}: {:.2}x{}",
            if v.pass { "PASS" } else { "FAIL" },
            v.target,
            v.value,
            if v.indicative {
                " (indicative: too few samples)"
            } else {
                ""
            }
        );
    }
    let mut json = serde_json::json!({
        "bench": "ipc",
        "pass": verdicts.iter().all(|v| v.pass),
        "verdicts": verdicts,
        "rows": rows,
    });
    if let (Some(j), serde_json::Value::Object(c)) = (json.as_object_mut(), context) {
        j.extend(c);
    }
    println!("{json}");
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(transport: Transport, bytes: usize, p50_us: f64, p99_us: f64) -> Row {
        Row {
            transport,
            bytes,
            pacing: Pacing::Max,
            count: 10_000,
            rate_hz: 1000.0,
            p50_us,
            p99_us,
            p999_us: p99_us,
            max_us: p99_us,
            p99_meaningful: true,
            p999_meaningful: true,
        }
    }

    #[test]
    fn verdicts_check_the_flatness_of_the_p99_and_the_socket_p50_ratio() {
        let sizes = [64, 921_600, 6_220_800];
        let mut rows: Vec<Row> = sizes
            .iter()
            .map(|&b| row(Transport::Iceoryx2, b, 10.0, 20.0))
            .collect();
        rows.push(row(Transport::UnixSocket, 6_220_800, 200.0, 300.0));
        let v = verdicts(&rows, &sizes);
        assert!(v[0].pass && (v[0].value - 1.0).abs() < 1e-9, "{v:?}");
        assert!(v[1].pass && (v[1].value - 20.0).abs() < 1e-9, "{v:?}");
        assert!(!v[0].indicative);

        rows[2].p99_us = 31.0; // 6 MB p99 1.55x the others
        rows[3].p50_us = 199.0; // socket 19.9x
        let v = verdicts(&rows, &sizes);
        assert!(!v[0].pass && !v[1].pass, "{v:?}");

        rows[0].p99_meaningful = false;
        assert!(verdicts(&rows, &sizes)[0].indicative);
    }

    #[test]
    fn a_missing_row_fails_its_verdict() {
        let v = verdicts(&[], &[64, 6_220_800]);
        assert!(!v[0].pass && !v[1].pass, "{v:?}");
    }
}

//! cinepilot-probe: subscribes to the topics under `[probe.inputs]`, records end-to-end latency
//! (published on the stats topic like any stage), reports silences as deadline misses and
//! recoveries, and optionally appends one JSON line per message and per missed deadline to
//! `params.record`, so that
//! latency-under-load and fault-injection tests can see exactly what arrived when.

use harness::any::AnySubscriber;
use harness::process::{ProcessContext, EXIT_STARTUP};
use harness::{Control, LoopInput, Wake};
use std::io::Write;

fn main() {
    let ctx = ProcessContext::init("probe");
    let topics: Vec<String> = ctx.common().inputs.keys().cloned().collect();
    if topics.is_empty() {
        tracing::error!("config: key 'probe.inputs' names no topic to probe");
        std::process::exit(rt_config::EXIT_CONFIG);
    }
    let subs: Vec<AnySubscriber> = topics
        .iter()
        .map(|t| AnySubscriber::open(&ctx.bus, t, ctx.input_queue(t)))
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| {
            tracing::error!("{e}");
            std::process::exit(EXIT_STARTUP);
        });
    let mut record = ctx.config.probe.params.record.as_ref().map(|path| {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .unwrap_or_else(|e| {
                tracing::error!(file = %path.display(), "cannot open record file: {e}");
                std::process::exit(EXIT_STARTUP);
            });
        std::io::LineWriter::new(file)
    });
    ctx.apply_rt();

    let inputs: Vec<LoopInput> = subs
        .iter()
        .zip(&topics)
        .map(|(s, t)| LoopInput {
            source: s.waitable(),
            deadline: ctx.input_deadline(t),
        })
        .collect();
    let mut silent = vec![false; subs.len()];
    let mut lp = ctx.new_loop();
    let result = lp.run(&inputs, None, |wake, _| {
        match wake {
            Wake::Data(i) => {
                let mut n = 0;
                subs[i].take_all(false, |m| {
                    n += 1;
                    if let Some(w) = record.as_mut() {
                        let line = serde_json::json!({
                            "kind": "message",
                            "topic": m.topic,
                            "seq": m.stamp.seq,
                            "t_origin_ns": m.stamp.t_origin_ns,
                            "t_publish_ns": m.stamp.t_publish_ns,
                            "t_rx_ns": m.t_rx_ns,
                            "checksum": m.checksum,
                        });
                        if let Err(e) = writeln!(w, "{line}") {
                            tracing::warn!("cannot append to the record file: {e}");
                        }
                    }
                });
                if n > 0 && silent[i] {
                    silent[i] = false;
                    tracing::info!(topic = %topics[i], "data again");
                }
            }
            Wake::Missed(i) => {
                if let Some(w) = record.as_mut() {
                    let line = serde_json::json!({
                        "kind": "deadline_missed",
                        "topic": topics[i],
                        "t_rx_ns": shared_types::monotonic_ns(),
                    });
                    if let Err(e) = writeln!(w, "{line}") {
                        tracing::warn!("cannot append to the record file: {e}");
                    }
                }
                if !silent[i] {
                    silent[i] = true;
                    tracing::warn!(topic = %topics[i], "deadline missed: no data");
                }
            }
            Wake::Tick => {}
        }
        Control::Continue
    });
    if let Err(e) = result {
        tracing::error!("{e}");
        std::process::exit(EXIT_STARTUP);
    }
}

//! cinepilot-probe: subscribes to the topics under `[probe.inputs]`, records end-to-end latency
//! (published on the stats topic like any stage), reports silences as deadline misses and
//! recoveries, and optionally appends one JSON line per message and per missed deadline to
//! `params.record`, so that
//! latency-under-load and fault-injection tests can see exactly what arrived when.

use harness::any::AnySubscriber;
use harness::{Control, Cycle, Event, Port, Schedule, Setup, Stage, StartError};
use rt_config::ProbeParams;
use std::fs::File;
use std::io::{LineWriter, Write};

fn main() {
    harness::run::<Probe>("probe");
}

/// One probed topic and whether it is silent now (so silences and recoveries log once).
struct Probed {
    port: Port<AnySubscriber>,
    silent: bool,
}

struct Probe {
    inputs: Vec<Probed>,
    record: Option<LineWriter<File>>,
}

impl Stage for Probe {
    type Params = ProbeParams;
    const SCHEDULE: Schedule = Schedule::OnData;

    fn new(params: ProbeParams, ctx: &mut Setup<'_>) -> Result<Self, StartError> {
        let topics: Vec<String> = ctx.config().probe.inputs.keys().cloned().collect();
        if topics.is_empty() {
            return Err(StartError::Config(
                "config: key 'probe.inputs' names no topic to probe".into(),
            ));
        }
        let inputs = topics
            .iter()
            .map(|t| {
                Ok(Probed {
                    port: ctx.subscribe_any(t)?,
                    silent: false,
                })
            })
            .collect::<Result<_, StartError>>()?;
        let record = match &params.record {
            Some(path) => {
                let file = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(path)
                    .map_err(|e| {
                        StartError::startup(format!(
                            "cannot open record file '{}': {e}",
                            path.display()
                        ))
                    })?;
                Some(LineWriter::new(file))
            }
            None => None,
        };
        Ok(Self { inputs, record })
    }

    fn process(&mut self, event: Event, _: &mut Cycle<'_>) -> Control {
        let (topic, data) = match event {
            Event::Data(t) => (t, true),
            Event::Missed(t) => (t, false),
            Event::Tick => return Control::Continue,
        };
        let Some(input) = self.inputs.iter_mut().find(|i| i.port.topic() == topic) else {
            return Control::Continue;
        };
        if data {
            let mut n = 0;
            let record = &mut self.record;
            input.port.take_all(false, |m| {
                n += 1;
                append(
                    record,
                    serde_json::json!({
                        "kind": "message",
                        "topic": m.topic,
                        "seq": m.stamp.seq,
                        "t_origin_ns": m.stamp.t_origin_ns,
                        "t_publish_ns": m.stamp.t_publish_ns,
                        "t_rx_ns": m.t_rx_ns,
                        "checksum": m.checksum,
                    }),
                );
            });
            if n > 0 && input.silent {
                input.silent = false;
                tracing::info!(topic = %topic, "data again");
            }
        } else {
            append(
                &mut self.record,
                serde_json::json!({
                    "kind": "deadline_missed",
                    "topic": topic,
                    "t_rx_ns": shared_types::monotonic_ns(),
                }),
            );
            if !input.silent {
                input.silent = true;
                tracing::warn!(topic = %topic, "deadline missed: no data");
            }
        }
        Control::Continue
    }
}

fn append(record: &mut Option<LineWriter<File>>, line: serde_json::Value) {
    if let Some(w) = record.as_mut() {
        if let Err(e) = writeln!(w, "{line}") {
            tracing::warn!("cannot append to the record file: {e}");
        }
    }
}

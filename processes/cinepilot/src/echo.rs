//! `cinepilot echo TOPIC`: print each message of a topic as it arrives, as Rust debug text or,
//! with `--json`, one JSON object a line (only the valid slots; `cinepilot_recorder::json`, the
//! form MCAP recordings and the Foxglove bridge use). Invalid messages are dropped and counted,
//! as in every process. When nothing arrives, it says what it waited for and exits 1.

use harness::Bus;
use iceoryx2::prelude::SignalHandlingMode;
use recorder::json::{depth_frame_header_json, frame_header_json};
use recorder::tap::{pump, Flow, Taken, Tap};
use rt_config::SystemConfig;
use shared_types::SliceHeader;
use std::cell::Cell;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How `echo` prints and when it stops.
pub struct EchoOptions {
    /// Exit after this many messages.
    pub count: Option<u64>,
    /// [s] exit after this long without a message.
    pub timeout_s: f64,
    /// One JSON object a line instead of debug text.
    pub json: bool,
}

fn line(t: &Taken<'_>, json: bool) -> String {
    match (t, json) {
        (Taken::Message(m), true) => m.to_json().to_string(),
        (Taken::Frame(f), true) => frame_header_json(f.header()).to_string(),
        (Taken::DepthFrame(f), true) => depth_frame_header_json(f.header()).to_string(),
        (Taken::Message(m), false) => {
            let s = m.stamp();
            format!(
                "{} seq={} t_origin_ns={} {}",
                m.topic(),
                s.seq,
                s.t_origin_ns,
                m.debug_text()
            )
        }
        (Taken::Frame(f), false) => slice_line(f.header()),
        (Taken::DepthFrame(f), false) => slice_line(f.header()),
    }
}

/// A frame's or a depth frame's line: its topic, stamp and header.
fn slice_line<H: SliceHeader>(h: &H) -> String {
    let s = h.stamp();
    format!(
        "{} seq={} t_origin_ns={} {h:?}",
        H::TOPIC.name,
        s.seq,
        s.t_origin_ns
    )
}

pub fn run(cfg: &SystemConfig, topic: &str, o: &EchoOptions) -> Result<ExitCode, String> {
    let domain = &cfg.system.domain;
    let topics = recorder::parse_topics(Some(topic))?;
    let bus = Bus::open(domain, "echo").map_err(|e| e.to_string())?;
    let tap = Tap::open(&bus, &topics)?;
    let timeout = Duration::from_secs_f64(o.timeout_s.max(0.01));
    // Read by both callbacks of the loop.
    let seen = Cell::new(0u64);
    let last = Cell::new(Instant::now());
    let done = || o.count.is_some_and(|c| seen.get() >= c);
    pump(
        &tap,
        SignalHandlingMode::HandleTerminationRequests,
        Duration::from_millis(20).min(timeout),
        &mut |t| {
            if !done() {
                seen.set(seen.get() + 1);
                last.set(Instant::now());
                println!("{}", line(&t, o.json));
            }
        },
        &mut || {
            if done() || last.get().elapsed() >= timeout {
                Flow::Stop
            } else {
                Flow::Continue
            }
        },
    )?;
    for (topic, invalid) in tap.invalid() {
        eprintln!("cinepilot echo: dropped {invalid} invalid messages on '{topic}'");
    }
    if seen.get() == 0 {
        eprintln!(
            "cinepilot echo: nothing on '{topic}' in domain '{domain}' for {:.1} s (is its publisher running in that domain?)",
            timeout.as_secs_f64()
        );
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

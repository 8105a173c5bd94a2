//! `cinepilot view`: the live Foxglove bridge of a domain. Foxglove connects to
//! `ws://HOST:PORT` and sees the same channels a recording has (camera, boxes, the 3-D scene,
//! every topic's raw JSON, the latency stats); its publish panel may send a `shot_request`
//! (JSON), which is checked and put on the bus for the director. Runs until Ctrl-C / SIGTERM.

use super::record::{duration_arg, RelayArgs};
use harness::process::ProcessArgs;
use iceoryx2::prelude::SignalHandlingMode;
use recorder::Relay;
use rt_config::SystemConfig;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    pub args: ProcessArgs,
    #[command(flatten)]
    pub relay: RelayArgs,
    /// The address to listen on (0.0.0.0 to let other machines connect).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// The port to listen on (0: any free one, printed).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Stop by itself after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
}

/// The line a user (and a test) reads to know where to connect.
pub fn serving_line(host: &str, port: u16, domain: &str) -> String {
    format!(
        "Foxglove bridge on ws://{host}:{port} for domain '{domain}' (Foxglove: Open connection -> Foxglove WebSocket; layout: docs/foxglove-layout.json)"
    )
}

pub fn run(cfg: &SystemConfig, a: &ViewArgs) -> Result<ExitCode, String> {
    let duration = duration_arg(a.duration)?;
    let domain = &cfg.system.domain;
    let mut relay = Relay::open(domain, "view", &a.relay.topics()?, a.relay.views()?)?;
    let port = relay.serve(&a.host, a.port)?;
    println!("cinepilot view: {}", serving_line(&a.host, port, domain));
    relay.run(
        SignalHandlingMode::HandleTerminationRequests,
        &AtomicBool::new(false),
        duration,
        &mut |_| {},
    )?;
    println!("{}", relay.finish()?);
    Ok(ExitCode::SUCCESS)
}

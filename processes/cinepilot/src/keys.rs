//! `cinepilot keys`: MAVLink 2 signing keys for the flight-controller and actor links.
//!
//! - `keys new --out FILE` writes a fresh 32-byte key as hex, mode 0600, never over an existing
//!   file.
//! - `keys provision --key FILE --connection serial:DEVICE:BAUD` gives the key to a flight
//!   controller with SETUP_SIGNING (PX4 keeps it on its SD card, ArduPilot in its parameters'
//!   storage), then waits for a HEARTBEAT signed with it to say whether the vehicle took it.
//!   SETUP_SIGNING carries the secret in clear, so it goes over a link the user trusts: a serial
//!   or USB cable. A network connection is refused unless `--allow-network` says the network
//!   is trusted too.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use autopilot::transport::{self, Endpoint, RxHalf};
use mavlink::dialects::ardupilotmega::{MavMessage, SETUP_SIGNING_DATA};
use mavlink::{MavHeader, MavlinkReader};
use mavlink_conventions::keyfile;
use mavlink_conventions::signing::{self, timestamp_now, Verdict, Verifier};

#[derive(Debug, clap::Subcommand)]
pub enum Keys {
    /// Write a new signing key (64 hex digits, mode 0600) to FILE.
    New {
        #[arg(long)]
        out: PathBuf,
    },
    /// Send a key to a flight controller (SETUP_SIGNING) and check that it signs with it.
    Provision(ProvisionArgs),
}

#[derive(Debug, clap::Args)]
pub struct ProvisionArgs {
    /// The key file (what `signing.key_file` will name).
    #[arg(long)]
    key: PathBuf,
    /// The connection to the flight controller: `serial:/dev/ttyACM0:115200` (USB) or, with
    /// `--allow-network`, `udpout:HOST:PORT` / `udpin:HOST:PORT` / `tcpout:HOST:PORT`.
    #[arg(long)]
    connection: String,
    /// The flight controller's system id.
    #[arg(long, default_value_t = 1)]
    target_system: u8,
    /// The flight controller's component id.
    #[arg(long, default_value_t = 1)]
    target_component: u8,
    /// Send the key over a network connection (it travels in clear: only on a trusted
    /// network, e.g. SITL on this machine).
    #[arg(long)]
    allow_network: bool,
    /// How long to wait for a signed HEARTBEAT [s].
    #[arg(long, default_value_t = 5.0)]
    timeout: f64,
}

pub fn run(keys: Keys) -> Result<ExitCode, String> {
    match keys {
        Keys::New { out } => {
            keyfile::write_new_key(&out).map_err(|e| e.to_string())?;
            println!(
                "wrote {} (mode 0600); name it in `signing.key_file` (and the sim's `signing.key_file`), \
                 then `cinepilot keys provision --key {} --connection serial:DEVICE:BAUD` gives it to the flight controller",
                out.display(),
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Keys::Provision(a) => provision(&a),
    }
}

fn provision(a: &ProvisionArgs) -> Result<ExitCode, String> {
    let key = keyfile::load_key(&a.key).map_err(|e| e.to_string())?;
    let endpoint = Endpoint::parse(&a.connection).map_err(|e| format!("--connection {e}"))?;
    if !matches!(endpoint, Endpoint::Serial { .. }) && !a.allow_network {
        return Err(format!(
            "--connection '{}': SETUP_SIGNING sends the key in clear; use a serial/USB link, \
             or add --allow-network if this network is trusted",
            a.connection
        ));
    }
    let peer = Default::default();
    let (rx, mut tx) = transport::open(&a.connection, &endpoint, std::sync::Arc::clone(&peer))
        .map_err(|e| e.to_string())?;
    let header = MavHeader {
        system_id: 1,
        component_id: mavlink_conventions::ids::COMP_ONBOARD_COMPUTER,
        sequence: 0,
    };
    let setup = |ts: u64| {
        MavMessage::SETUP_SIGNING(SETUP_SIGNING_DATA {
            initial_timestamp: ts,
            target_system: a.target_system,
            target_component: a.target_component,
            secret_key: *key.as_bytes(),
        })
    };
    let mut verifier = Verifier::new(key.clone());
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout.max(0.5));
    let mut next_send = Instant::now();
    let mut unsigned_heartbeats = 0;
    // On udpin the flight controller's address comes from its first datagram.
    let mut buf = [0u8; 2048];
    let mut stream_reader = None;
    let socket = match rx {
        RxHalf::Udp(s) => Some(s),
        RxHalf::Stream(r) => {
            stream_reader = Some(MavlinkReader::new(r));
            None
        }
    };
    while Instant::now() < deadline {
        if Instant::now() >= next_send {
            next_send = Instant::now() + Duration::from_millis(500);
            let frame = signing::encode(header, &setup(timestamp_now()), None, 0);
            tx.send(frame.raw_bytes())
                .map_err(|e| format!("{}: {e}", a.connection))?;
        }
        let frames: Vec<mavlink::MAVLinkMessageRaw> = match (&socket, &mut stream_reader) {
            (Some(s), _) => match s.recv_from(&mut buf) {
                Ok((n, from)) => {
                    let mut p = peer.lock().unwrap_or_else(|p| p.into_inner());
                    p.get_or_insert(from);
                    signing::frames::<MavMessage>(&buf[..n]).collect()
                }
                Err(_) => Vec::new(),
            },
            (None, Some(r)) => r.read_any_raw_message::<MavMessage>().into_iter().collect(),
            (None, None) => unreachable!("one reader"),
        };
        for raw in frames {
            let from_fc = raw.system_id() == u32::from(a.target_system)
                && raw.component_id() == a.target_component;
            let heartbeat = raw.message_id() == 0;
            if !(from_fc && heartbeat) {
                continue;
            }
            match verifier.check(&raw, timestamp_now()) {
                Verdict::Signed => {
                    println!(
                        "the flight controller (system {}, component {}) signs with {}: provisioned",
                        a.target_system,
                        a.target_component,
                        a.key.display()
                    );
                    return Ok(ExitCode::SUCCESS);
                }
                Verdict::Unsigned => unsigned_heartbeats += 1,
                Verdict::Refused(r) => {
                    return Err(format!(
                        "the flight controller signs with another key ({}); it may already have one: \
                         clear it on the vehicle first (PX4: remove /fs/microsd/mavlink/mavlink-signing-key.bin)",
                        r.as_str()
                    ))
                }
            }
        }
    }
    Err(format!(
        "no HEARTBEAT signed with {} within {:.1} s ({unsigned_heartbeats} unsigned ones): the \
         flight controller did not take the key (PX4: check MAV_SIGN_CFG; ArduPilot: the port \
         must speak MAVLink 2, SERIALn_PROTOCOL = 2)",
        a.key.display(),
        a.timeout
    ))
}

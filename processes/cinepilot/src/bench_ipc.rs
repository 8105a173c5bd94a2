//! `cinepilot bench ipc`: publish-to-receive latency between two processes, iceoryx2 zero-copy
//! against a copying baseline (a Unix domain socket), in the same run.
//!
//! For each payload size (64 B, 640x480x3, 1920x1080x3) and each pacing (30 Hz, and the highest
//! sustainable rate: the next message leaves as soon as the receiver acknowledged the previous
//! one, so no queue builds up), the sender fills the payload, stamps CLOCK_MONOTONIC and sends;
//! the receiver stamps again once the message is usable (iceoryx2: woken by the event and
//! holding the sample; socket: all bytes read) and checks the first and last payload bytes.
//! Latency includes the event-driven wake-up in both cases.

use hdrhistogram::Histogram;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use serde::Serialize;
use shared_types::monotonic_ns;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

type Svc = ipc::Service;

pub const SIZES: [usize; 3] = [64, 640 * 480 * 3, 1920 * 1080 * 3];

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Seconds per 30 Hz case.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Messages per max-rate case (at most 5 s each).
    #[arg(long, default_value_t = 5000)]
    pub max_rate_messages: u64,
}

#[derive(Debug, clap::Args)]
pub struct PeerArgs {
    #[arg(long)]
    domain: String,
    #[arg(long)]
    socket: String,
}

#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("cinepilot.BenchHeader.v1")]
struct BenchHeader {
    t_send_ns: u64,
    seq: u64,
    /// Case index; `DONE` ends the iceoryx2 phase.
    case: u32,
    _pad: u32,
}

const DONE: u32 = u32::MAX;
/// Set in `case` for warm-up messages: sent and acknowledged but not recorded, so that first
/// touches of fresh pages and cold caches of each case do not count as its latency.
const WARMUP: u32 = 1 << 30;
const WARMUP_MESSAGES: u64 = 20;

#[derive(Debug, Clone, Serialize)]
pub struct Row {
    pub transport: &'static str,
    pub bytes: usize,
    pub pacing: &'static str,
    pub count: u64,
    pub rate_hz: f64,
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

fn cases() -> Vec<(usize, bool)> {
    SIZES
        .iter()
        .flat_map(|&s| [(s, false), (s, true)])
        .collect()
}

fn hist() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("static bounds")
}

fn services(domain: &str) -> Result<(Node<Svc>, ServiceName, ServiceName), String> {
    let config = harness::bus::domain_config(domain)?;
    let node = NodeBuilder::new()
        .config(&config)
        .create::<Svc>()
        .map_err(|e| format!("{e:?}"))?;
    let data = ServiceName::new("bench/data").map_err(|e| format!("{e:?}"))?;
    let ack = ServiceName::new("bench/ack").map_err(|e| format!("{e:?}"))?;
    Ok((node, data, ack))
}

type DataService =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [u8], BenchHeader>;

fn data_service(node: &Node<Svc>, name: &ServiceName) -> Result<DataService, String> {
    node.service_builder(name)
        .publish_subscribe::<[u8]>()
        .user_header::<BenchHeader>()
        .subscriber_max_buffer_size(2)
        .open_or_create()
        .map_err(|e| format!("{e:?}"))
}

fn event_ports(
    node: &Node<Svc>,
    name: &ServiceName,
) -> Result<(Notifier<Svc>, Listener<Svc>), String> {
    let svc = node
        .service_builder(name)
        .event()
        .open_or_create()
        .map_err(|e| format!("{e:?}"))?;
    Ok((
        svc.notifier_builder()
            .create()
            .map_err(|e| format!("{e:?}"))?,
        svc.listener_builder()
            .create()
            .map_err(|e| format!("{e:?}"))?,
    ))
}

pub fn run(args: Args) -> Result<ExitCode, String> {
    let domain = format!("cinepilot_bench_{}", std::process::id());
    let socket = std::env::temp_dir().join(format!("cinepilot-bench-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&socket);
    let unix =
        UnixListener::bind(&socket).map_err(|e| format!("socket {}: {e}", socket.display()))?;

    let (node, data_name, ack_name) = services(&domain)?;
    let data = data_service(&node, &data_name)?;
    let publisher = data
        .publisher_builder()
        .initial_max_slice_len(*SIZES.last().expect("sizes"))
        .allocation_strategy(AllocationStrategy::Static)
        .create()
        .map_err(|e| format!("{e:?}"))?;
    let (data_notifier, _) = event_ports(&node, &data_name)?;
    let (_, ack_listener) = event_ports(&node, &ack_name)?;

    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut peer = Command::new(exe)
        .args(["bench", "ipc-peer", "--domain", &domain, "--socket"])
        .arg(&socket)
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start the receiving process: {e}"))?;
    // The peer connects its socket once its iceoryx2 ports exist.
    let (mut stream, _) = unix.accept().map_err(|e| e.to_string())?;
    std::thread::sleep(Duration::from_millis(200));

    let cases = cases();
    let mut rates = Vec::new();
    eprintln!("bench ipc: iceoryx2 ...");
    for (ci, &(bytes, max_rate)) in cases.iter().enumerate() {
        let rate = paced(&args, max_rate, |seq, warm| {
            let mut sample = publisher
                .loan_slice_uninit(bytes)
                .map_err(|e| format!("{e:?}"))?;
            let fill = (seq % 251) as u8;
            // Write the payload as a camera would: every byte, into the loaned memory.
            let pixels = sample.payload_mut();
            for b in pixels.iter_mut() {
                b.write(fill);
            }
            // SAFETY: every byte was written just above.
            let mut sample = unsafe { sample.assume_init() };
            *sample.user_header_mut() = BenchHeader {
                t_send_ns: monotonic_ns(),
                seq,
                case: ci as u32 | if warm { WARMUP } else { 0 },
                _pad: 0,
            };
            sample.send().map_err(|e| format!("{e:?}"))?;
            data_notifier.notify().map_err(|e| format!("{e:?}"))?;
            let acks = ack_listener
                .timed_wait(|_| {}, Duration::from_secs(2))
                .map_err(|e| format!("{e:?}"))?;
            if acks == 0 {
                return Err("the receiver stopped acknowledging".into());
            }
            Ok(())
        })?;
        rates.push(rate);
    }
    let mut done = publisher
        .loan_slice_uninit(1)
        .map_err(|e| format!("{e:?}"))?;
    done.payload_mut()[0].write(0);
    // SAFETY: the one byte was written.
    let mut done = unsafe { done.assume_init() };
    done.user_header_mut().case = DONE;
    done.send().map_err(|e| format!("{e:?}"))?;
    data_notifier.notify().map_err(|e| format!("{e:?}"))?;

    eprintln!("bench ipc: unix socket ...");
    let mut buf = vec![0u8; *SIZES.last().expect("sizes")];
    let mut ack = [0u8; 1];
    for (ci, &(bytes, max_rate)) in cases.iter().enumerate() {
        let rate = paced(&args, max_rate, |seq, warm| {
            let fill = (seq % 251) as u8;
            buf[..bytes].fill(fill);
            let mut head = [0u8; 24];
            head[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
            head[8..16].copy_from_slice(&seq.to_le_bytes());
            head[16..20]
                .copy_from_slice(&(ci as u32 | if warm { WARMUP } else { 0 }).to_le_bytes());
            head[20..24].copy_from_slice(&(bytes as u32).to_le_bytes());
            stream.write_all(&head).map_err(|e| e.to_string())?;
            stream.write_all(&buf[..bytes]).map_err(|e| e.to_string())?;
            stream.read_exact(&mut ack).map_err(|e| e.to_string())?;
            Ok(())
        })?;
        rates.push(rate);
    }
    drop(stream);

    let mut line = String::new();
    BufReader::new(peer.stdout.take().ok_or("no peer output")?)
        .read_line(&mut line)
        .map_err(|e| e.to_string())?;
    let _ = peer.wait();
    let _ = std::fs::remove_file(&socket);
    let peer_rows: Vec<[f64; 5]> =
        serde_json::from_str(&line).map_err(|e| format!("peer output '{line}': {e}"))?;

    let mut rows = Vec::new();
    for (i, r) in peer_rows.iter().enumerate() {
        let (bytes, max_rate) = cases[i % cases.len()];
        rows.push(Row {
            transport: if i < cases.len() {
                "iceoryx2"
            } else {
                "unix-socket"
            },
            bytes,
            pacing: if max_rate { "max" } else { "30Hz" },
            count: r[0] as u64,
            rate_hz: rates[i],
            p50_us: r[1],
            p99_us: r[2],
            p999_us: r[3],
            max_us: r[4],
        });
    }
    print_table(&rows);
    Ok(ExitCode::SUCCESS)
}

/// Sends with `send(seq)` at 30 Hz for `args.seconds`, or back to back (each after the previous
/// acknowledgement) for `args.max_rate_messages` or 5 s; returns the achieved rate.
fn paced(
    args: &Args,
    max_rate: bool,
    mut send: impl FnMut(u64, bool) -> Result<(), String>,
) -> Result<f64, String> {
    for seq in 0..WARMUP_MESSAGES {
        send(seq, true)?;
    }
    let t0 = Instant::now();
    let period = Duration::from_secs_f64(1.0 / 30.0);
    let (n, limit) = if max_rate {
        (args.max_rate_messages, Duration::from_secs(5))
    } else {
        (
            (args.seconds * 30.0).ceil() as u64,
            Duration::from_secs_f64(args.seconds + 5.0),
        )
    };
    let mut sent = 0;
    for seq in 0..n {
        if !max_rate {
            let due = t0 + period * seq as u32;
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        send(WARMUP_MESSAGES + seq, false)?;
        sent += 1;
        if t0.elapsed() > limit {
            break;
        }
    }
    Ok(sent as f64 / t0.elapsed().as_secs_f64())
}

fn print_table(rows: &[Row]) {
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
        println!(
            "{:<12} {:>10} {:>6} {:>7} {:>9.0} {:>9.1} {:>9.1} {:>9.1} {:>9.1}",
            r.transport,
            r.bytes,
            r.pacing,
            r.count,
            r.rate_hz,
            r.p50_us,
            r.p99_us,
            r.p999_us,
            r.max_us
        );
    }
    let p99 = |t: &str, b: usize, pacing: &str| {
        rows.iter()
            .find(|r| r.transport == t && r.bytes == b && r.pacing == pacing)
            .map_or(f64::NAN, |r| r.p99_us)
    };
    let flatness = |pacing: &str| {
        let v: Vec<f64> = SIZES.iter().map(|&b| p99("iceoryx2", b, pacing)).collect();
        v.iter().cloned().fold(0.0, f64::max) / v.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let (flat_30, flat_max) = (flatness("30Hz"), flatness("max"));
    let big = *SIZES.last().expect("sizes");
    let speedup = p99("unix-socket", big, "30Hz") / p99("iceoryx2", big, "30Hz");
    let speedup_max = p99("unix-socket", big, "max") / p99("iceoryx2", big, "max");
    println!(
        "iceoryx2 p99 max/min across sizes: {flat_30:.2}x at 30 Hz, {flat_max:.2}x at max rate (target <= 1.5x)"
    );
    println!(
        "unix-socket/iceoryx2 p99 at {big} B: {speedup:.1}x at 30 Hz, {speedup_max:.1}x at max rate (target >= 20x)"
    );
    println!(
        "{}",
        serde_json::json!({
            "bench": "ipc",
            "iceoryx2_p99_flatness_30hz": flat_30,
            "iceoryx2_p99_flatness_max": flat_max,
            "socket_over_iceoryx2_p99_6mb_30hz": speedup,
            "socket_over_iceoryx2_p99_6mb_max": speedup_max,
            "rows": rows
        })
    );
}

/// The receiving process: iceoryx2 phase, then the socket phase; prints one JSON line of
/// `[count, p50, p99, p99.9, max]` (us) per case.
pub fn peer(args: PeerArgs) -> Result<ExitCode, String> {
    let (node, data_name, ack_name) = services(&args.domain)?;
    let data = data_service(&node, &data_name)?;
    let subscriber = data
        .subscriber_builder()
        .buffer_size(2)
        .create()
        .map_err(|e| format!("{e:?}"))?;
    let (_, data_listener) = event_ports(&node, &data_name)?;
    let (ack_notifier, _) = event_ports(&node, &ack_name)?;
    let mut stream = UnixStream::connect(&args.socket).map_err(|e| e.to_string())?;

    let n = cases().len();
    let mut hists: Vec<Histogram<u64>> = (0..2 * n).map(|_| hist()).collect();
    let mut bad = 0u64;
    'iox: loop {
        data_listener
            .timed_wait(|_| {}, Duration::from_secs(30))
            .map_err(|e| format!("{e:?}"))?;
        while let Some(sample) = subscriber.receive().map_err(|e| format!("{e:?}"))? {
            let now = monotonic_ns();
            let h = *sample.user_header();
            if h.case == DONE {
                break 'iox;
            }
            let p = sample.payload();
            let fill = (h.seq % 251) as u8;
            if p.first() != Some(&fill) || p.last() != Some(&fill) {
                bad += 1;
            }
            if h.case & WARMUP == 0 {
                let _ = hists[h.case as usize].record(now.saturating_sub(h.t_send_ns).max(1));
            }
            drop(sample);
            ack_notifier.notify().map_err(|e| format!("{e:?}"))?;
        }
    }
    let mut buf = vec![0u8; *SIZES.last().expect("sizes")];
    let mut head = [0u8; 24];
    while stream.read_exact(&mut head).is_ok() {
        let t_send = u64::from_le_bytes(head[..8].try_into().expect("8 bytes"));
        let seq = u64::from_le_bytes(head[8..16].try_into().expect("8 bytes"));
        let case = u32::from_le_bytes(head[16..20].try_into().expect("4 bytes"));
        let len = u32::from_le_bytes(head[20..24].try_into().expect("4 bytes")) as usize;
        stream
            .read_exact(&mut buf[..len])
            .map_err(|e| e.to_string())?;
        let now = monotonic_ns();
        let fill = (seq % 251) as u8;
        if buf[0] != fill || buf[len - 1] != fill {
            bad += 1;
        }
        if case & WARMUP == 0 {
            let _ = hists[n + case as usize].record(now.saturating_sub(t_send).max(1));
        }
        stream.write_all(&[1]).map_err(|e| e.to_string())?;
    }
    if bad > 0 {
        return Err(format!("{bad} messages arrived with wrong content"));
    }
    let rows: Vec<[f64; 5]> = hists
        .iter()
        .map(|h| {
            let q = |q: f64| h.value_at_quantile(q) as f64 / 1000.0;
            [
                h.len() as f64,
                q(0.5),
                q(0.99),
                q(0.999),
                h.max() as f64 / 1000.0,
            ]
        })
        .collect();
    println!(
        "{}",
        serde_json::to_string(&rows).map_err(|e| e.to_string())?
    );
    Ok(ExitCode::SUCCESS)
}

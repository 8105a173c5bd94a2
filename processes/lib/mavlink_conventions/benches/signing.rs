//! What MAVLink 2 signing costs per message: a setpoint serialised unsigned and signed, a
//! signed frame verified, and a datagram of garbage scanned for frames (what a flood costs
//! the receive thread per datagram).

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use mavlink::dialects::common::{MavMessage, SET_POSITION_TARGET_LOCAL_NED_DATA};
use mavlink::MavHeader;
use mavlink_conventions::signing::{encode, frames, SecretKey, Signer, Verifier};
use std::hint::black_box;

const NOW: u64 = 60_000_000_000;

fn setpoint() -> (MavHeader, MavMessage) {
    let header = MavHeader {
        system_id: 1,
        component_id: 191,
        sequence: 0,
    };
    let msg = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: 1.0,
        y: 2.0,
        z: -3.0,
        vx: 0.5,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    (header, msg)
}

fn bench(c: &mut Criterion) {
    let key = SecretKey::from_bytes([7; 32]);
    let (h, m) = setpoint();
    c.bench_function("encode setpoint unsigned", |b| {
        b.iter(|| black_box(encode(h, black_box(&m), None, NOW)))
    });
    let mut signer = Signer::new(key.clone(), 0, 0);
    c.bench_function("encode setpoint signed", |b| {
        b.iter(|| black_box(signer.encode(h, black_box(&m), NOW)))
    });
    // A fresh stream of signed frames, each verified once (a replay would be refused early).
    let mut signer = Signer::new(key.clone(), 0, 0);
    let mut verifier = Verifier::new(key);
    c.bench_function("verify signed setpoint", |b| {
        b.iter_batched(
            || {
                let raw = signer.encode(h, &m, NOW);
                let frame = frames::<MavMessage>(raw.raw_bytes()).next();
                frame.expect("frame")
            },
            |frame| black_box(verifier.check(&frame, NOW)),
            BatchSize::SmallInput,
        )
    });
    let garbage: Vec<u8> = (0..200u32).map(|i| (i * 37 % 251) as u8).collect();
    c.bench_function("scan 200-byte garbage datagram", |b| {
        b.iter(|| black_box(frames::<MavMessage>(black_box(&garbage)).count()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

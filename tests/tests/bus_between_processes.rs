//! Messages cross real process boundaries over iceoryx2 intact, and bad ones are dropped and
//! counted without stopping the receiver.

use harness::any::fnv1a;
use harness::Bus;
use shared_types::{Message, StageStats, VehicleState};
use std::collections::BTreeMap;
use std::time::Duration;
use system_tests::*;

fn probe_config(test: &str) -> TestConfig {
    TestConfig::new(
        test,
        "[external]\noutputs = [\"vehicle_state\"]\n\n[probe]\n[probe.params]\nrecord = \"{dir}/record.jsonl\"\n[probe.inputs.vehicle_state]\ndeadline_ms = 500\nqueue = 8\n",
    )
}

fn state(i: u64) -> VehicleState {
    let mut s = VehicleState::zeroed();
    s.pos_enu_m = [i as f64 * 0.25, -3.5, 10.0 + i as f64];
    s.vel_enu_m_s = [1.0, 2.0, -0.5];
    s.q_enu_flu = [1.0, 0.0, 0.0, 0.0];
    s.yaw_enu_rad = 0.1 * i as f64;
    s.armed = 1;
    s
}

fn bytes_of(v: &VehicleState) -> &[u8] {
    // SAFETY: VehicleState is repr(C) plain data; zeroed() initialised its padding.
    unsafe {
        std::slice::from_raw_parts(
            (v as *const VehicleState).cast::<u8>(),
            std::mem::size_of::<VehicleState>(),
        )
    }
}

#[test]
fn message_arrives_in_another_process_with_same_content_sequence_and_timestamps() {
    let cfg = probe_config("roundtrip");
    let record = cfg.file("record.jsonl");
    let _probe = Proc::spawn(
        &bin("cinepilot-probe"),
        &["--config", cfg.path.to_str().unwrap()],
    );
    let bus = Bus::open(&cfg.domain, "roundtrip_test").unwrap();
    let publisher = bus.publisher::<VehicleState>().unwrap();

    // Publish until the probe has recorded 20 messages; remember exactly what was sent.
    let mut sent = BTreeMap::new();
    let got = eventually(Duration::from_secs(10), || {
        let i = sent.len() as u64;
        let mut msg = state(i);
        let stamp = publisher.send(msg, 1_000_000 + i).unwrap();
        *msg.stamp_mut() = stamp;
        sent.insert(stamp.seq, msg);
        std::thread::sleep(Duration::from_millis(20));
        let r = read_records(&record);
        (r.len() >= 20).then_some(r)
    })
    .expect("the probe records messages from another process");
    for r in &got {
        let msg = sent
            .get(&r.seq)
            .unwrap_or_else(|| panic!("probe saw seq {} that was never sent", r.seq));
        assert_eq!(r.topic, "vehicle_state");
        assert_eq!(
            r.t_origin_ns, msg.stamp.t_origin_ns,
            "origin timestamp survives"
        );
        assert_eq!(
            r.t_publish_ns, msg.stamp.t_publish_ns,
            "publish timestamp survives"
        );
        assert_eq!(
            r.checksum,
            fnv1a(bytes_of(msg)),
            "content of seq {} survives byte for byte",
            r.seq
        );
        assert!(
            r.t_rx_ns >= r.t_publish_ns,
            "received after it was published"
        );
    }
    let seqs: Vec<u64> = got.iter().map(|r| r.seq).collect();
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "in order, none lost: {seqs:?}"
    );
}

#[test]
fn invalid_messages_are_dropped_and_counted_and_the_receiver_keeps_going() {
    let cfg = probe_config("invalid");
    let record = cfg.file("record.jsonl");
    let mut probe = Proc::spawn(
        &bin("cinepilot-probe"),
        &["--config", cfg.path.to_str().unwrap()],
    );
    let bus = Bus::open(&cfg.domain, "invalid_test").unwrap();
    let publisher = bus.publisher::<VehicleState>().unwrap();
    let stats = bus.subscriber::<StageStats>(64).unwrap();

    let mut bad_seqs = Vec::new();
    let mut good_seqs = Vec::new();
    let mut invalid_reported = 0;
    let ok = eventually(Duration::from_secs(10), || {
        let i = (good_seqs.len() + bad_seqs.len()) as u64;
        let mut msg = state(i);
        match i % 3 {
            1 => msg.pos_enu_m[1] = f64::NAN,
            2 => msg.vel_enu_m_s[0] = 1e9, // absurd speed
            _ => {}
        }
        let stamp = publisher.send(msg, 1).unwrap();
        if i.is_multiple_of(3) {
            good_seqs.push(stamp.seq);
        } else {
            bad_seqs.push(stamp.seq);
        }
        std::thread::sleep(Duration::from_millis(15));
        stats.take_each(|s| {
            if shared_types::stats::name_str(&s.process) == "probe" {
                for series in &s.series[..s.n_series as usize] {
                    if shared_types::stats::name_str(&series.name) == "e2e.vehicle_state" {
                        invalid_reported = series.invalid;
                    }
                }
            }
        });
        (invalid_reported >= 10 && read_records(&record).len() >= 10).then_some(())
    });
    assert!(
        ok.is_some(),
        "probe reported {invalid_reported} invalid messages"
    );
    let recorded: Vec<u64> = read_records(&record).iter().map(|r| r.seq).collect();
    for s in &recorded {
        assert!(
            good_seqs.contains(s),
            "seq {s} was invalid but was passed on"
        );
    }
    assert!(
        probe.child.try_wait().unwrap().is_none(),
        "the probe is still running"
    );
    assert!(
        probe
            .terminate(Duration::from_secs(5))
            .is_some_and(|s| s.success()),
        "and stops cleanly on SIGTERM"
    );
}

//! `cinepilot echo TOPIC`: print each message of a topic as it arrives (invalid ones are dropped
//! and counted, as in every process).

use harness::any::AnySubscriber;
use harness::Bus;
use iceoryx2::prelude::*;
use rt_config::SystemConfig;
use std::process::ExitCode;
use std::time::Duration;

pub fn run(
    cfg: &SystemConfig,
    topic: &str,
    count: Option<u64>,
    timeout_s: f64,
) -> Result<ExitCode, String> {
    let bus = Bus::open(&cfg.system.domain, "echo").map_err(|e| e.to_string())?;
    let spec = shared_types::topics::by_name(topic)
        .map(|t| t.max_queue)
        .unwrap_or(1);
    let sub = AnySubscriber::open(&bus, topic, spec).map_err(|e| e.to_string())?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<harness::bus::Svc>()
        .map_err(|e| format!("{e:?}"))?;
    let _guard = waitset
        .attach_notification(sub.waitable().listener())
        .map_err(|e| format!("{e:?}"))?;
    let mut seen = 0u64;
    let timeout = Duration::from_secs_f64(timeout_s.max(0.01));
    loop {
        let mut woke = false;
        let r = waitset.wait_and_process_once_with_timeout(
            |_| {
                woke = true;
                CallbackProgression::Continue
            },
            timeout,
        );
        if r.is_err() || !woke {
            // Interrupted, or nothing for `timeout`. Take anything already queued first.
            sub.take_all(true, |m| {
                seen += 1;
                println!(
                    "{} seq={} t_origin_ns={} {}",
                    m.topic, m.stamp.seq, m.stamp.t_origin_ns, m.text
                );
            });
            break;
        }
        sub.waitable().clear_events();
        let mut done = false;
        sub.take_all(true, |m| {
            if done {
                return;
            }
            seen += 1;
            println!(
                "{} seq={} t_origin_ns={} {}",
                m.topic, m.stamp.seq, m.stamp.t_origin_ns, m.text
            );
            done = count.is_some_and(|c| seen >= c);
        });
        if done {
            break;
        }
    }
    let invalid = sub.waitable().stats().borrow().e2e.invalid;
    if invalid > 0 {
        eprintln!("cinepilot echo: dropped {invalid} invalid messages on '{topic}'");
    }
    Ok(if seen > 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

//! `pump` ends on a stop request however it arrives, in a process of its own: the test signals
//! itself.

use std::time::Duration;

use harness::Bus;
use iceoryx2::prelude::SignalHandlingMode;
use nix::sys::pthread::{pthread_kill, pthread_self};
use nix::sys::signal::Signal;
use recorder::tap::{pump, Ended, Flow, Tap};

#[test]
fn a_sigterm_then_sigcont_while_the_tap_drains_ends_the_pump() {
    let domain = format!("cprec_term_{}", std::process::id());
    let bus = Bus::open(&domain, "pump_test").unwrap();
    let tap = Tap::open(&bus, &["gimbal_cmd"]).unwrap();
    let mut rounds = 0;
    let ended = pump(
        &tap,
        SignalHandlingMode::HandleTerminationRequests,
        Duration::from_millis(20),
        &mut |_| {},
        &mut || {
            rounds += 1;
            if rounds == 1 {
                // Between two waits, as systemd stops a process: SIGTERM, then SIGCONT. To
                // this thread, so that they are handled in this order before the next wait;
                // iceoryx2 alone keeps only the SIGCONT.
                pthread_kill(pthread_self(), Signal::SIGTERM).unwrap();
                pthread_kill(pthread_self(), Signal::SIGCONT).unwrap();
            }
            // A second of waits, then give up: the request was lost.
            if rounds > 50 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        },
    )
    .unwrap();
    assert_eq!(ended, Ended::Signal, "after {rounds} rounds");
    assert!(rounds <= 2, "the stop took {rounds} rounds");
}

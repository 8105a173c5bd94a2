//! The termination latch, in a process of its own: the test signals itself.

use std::time::{Duration, Instant};

use iceoryx2_bb_posix::signal::SignalHandler;
use nix::sys::pthread::{pthread_kill, pthread_self};
use nix::sys::signal::Signal;

#[test]
fn a_sigterm_followed_by_a_sigcont_is_still_a_termination_request() {
    harness::terminate::watch();
    assert!(!harness::terminate::requested());
    // As the launcher and systemd stop a process: SIGTERM, then SIGCONT in case it was stopped.
    // Sent to this thread, so each is handled before the next is sent, in this order (sent to
    // the process, either thread may take either signal, in any order: the loss is a race).
    pthread_kill(pthread_self(), Signal::SIGTERM).unwrap();
    pthread_kill(pthread_self(), Signal::SIGCONT).unwrap();
    let t0 = Instant::now();
    while !harness::terminate::requested() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(
        harness::terminate::requested(),
        "the latch lost the SIGTERM"
    );
    // iceoryx2 alone keeps only the last signal, the SIGCONT: it would have missed the request.
    assert!(!SignalHandler::termination_requested());
}

//! SIGTERM and SIGINT, seen however they arrive.
//!
//! iceoryx2 keeps only the last signal a process received, and clears it when it looks (and
//! before it pre-faults shared memory). Our launcher, like systemd, sends SIGCONT right after
//! SIGTERM so that a stopped process can terminate too; when both arrive while the process is
//! busy in a cycle rather than waiting, the SIGCONT replaces the SIGTERM, the loop never sees
//! the request, and the process is killed at the stop timeout without writing its histograms.
//! So the request is also latched here, in a flag that only termination signals set and
//! nothing clears.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use iceoryx2_bb_posix::signal::{NonFatalFetchableSignal, SignalHandler};

static REQUESTED: OnceLock<Arc<AtomicBool>> = OnceLock::new();

/// Starts latching SIGTERM and SIGINT (once per process; later calls do nothing).
///
/// iceoryx2's own handler is installed first, so this one is chained in front of it and
/// iceoryx2 never replaces it: both see every termination signal.
pub fn watch() {
    REQUESTED.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        // Installs iceoryx2's handler (it is created on first use); a request that came before
        // is taken over.
        if matches!(
            SignalHandler::last_signal(),
            Some(NonFatalFetchableSignal::Terminate | NonFatalFetchableSignal::Interrupt)
        ) {
            flag.store(true, Ordering::Relaxed);
        }
        for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&flag)) {
                tracing::warn!("cannot latch signal {sig}: {e}; relying on iceoryx2's");
            }
        }
        flag
    });
}

/// Whether SIGTERM or SIGINT has arrived since [`watch`].
pub fn requested() -> bool {
    REQUESTED.get().is_some_and(|f| f.load(Ordering::Relaxed))
}

//! systemd's service notification protocol (`sd_notify`), through the `sd-notify` crate: READY=1
//! once the stage's ports are up and its real-time settings applied, WATCHDOG=1 with the
//! stage's STATUS from the loop's stats tick (so only while the loop cycles: a hung or stopped
//! loop stops the pings and systemd's `WatchdogSec` restarts the process), STOPPING=1 when it
//! ends. Outside systemd (no `NOTIFY_SOCKET`: `cinepilot up`, tests) every call does nothing.

use sd_notify::NotifyState;

/// One line of status: the stage's own ("waiting for ATTITUDE: ..."), or "running".
fn status_line(status: &str) -> String {
    if status.is_empty() {
        "running".into()
    } else {
        status.replace(['\n', '\r'], " ")
    }
}

fn send(states: &[NotifyState<'_>]) {
    static WARNED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    if let Err(e) = sd_notify::notify(false, states) {
        // Once: a supervisor that went away (a killed launcher) would otherwise be reported
        // every stats period.
        if !WARNED.swap(true, std::sync::atomic::Ordering::Relaxed) {
            tracing::warn!("cannot notify the supervisor (systemd or cinepilot up): {e}");
        }
    }
}

/// The stage is up.
pub(crate) fn ready() {
    send(&[NotifyState::Ready, NotifyState::Status("running")]);
}

/// The loop is cycling; `status` is what the stage says about itself.
pub(crate) fn alive(status: &str) {
    send(&[
        NotifyState::Watchdog,
        NotifyState::Status(&status_line(status)),
    ]);
}

/// The stage is shutting down.
pub(crate) fn stopping() {
    send(&[NotifyState::Stopping]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::net::UnixDatagram;

    #[test]
    fn systemd_hears_ready_then_watchdog_pings_with_the_stage_status() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let socket = UnixDatagram::bind(&path).unwrap();
        // The only test in this binary that touches NOTIFY_SOCKET.
        std::env::set_var("NOTIFY_SOCKET", &path);
        ready();
        alive("waiting for ATTITUDE:\nnone yet");
        stopping();
        std::env::remove_var("NOTIFY_SOCKET");
        let mut buf = [0u8; 512];
        let mut got = Vec::new();
        for _ in 0..3 {
            let n = socket.recv(&mut buf).unwrap();
            got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
        assert_eq!(got[0], "READY=1\nSTATUS=running\n");
        assert_eq!(
            got[1],
            "WATCHDOG=1\nSTATUS=waiting for ATTITUDE: none yet\n"
        );
        assert_eq!(got[2], "STOPPING=1\n");
        // Without a socket nothing is sent and nothing fails.
        alive("");
    }
}

//! The launcher's end of systemd's notify protocol, so that `cinepilot up` and `cinepilot sim`
//! catch a hung process exactly as systemd's `WatchdogSec` does on the drone: each child gets a
//! `NOTIFY_SOCKET` of its own (a datagram socket in a private directory), the harness sends
//! READY=1 once the stage's ports are up and WATCHDOG=1 from the loop's stats tick, and a child
//! that said READY and then went quiet for longer than the watchdog (a loop stuck in a call, a
//! SIGSTOP held too long) is hung. A child that never says READY within the start timeout is
//! hung too (systemd's `TimeoutStartSec`).

use std::io;
use std::os::unix::fs::DirBuilderExt;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// [s] how long a child may take to say READY (as the units' `TimeoutStartSec`).
pub const START_TIMEOUT: Duration = Duration::from_secs(60);

/// One line of the protocol that the launcher acts on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Notice {
    Ready,
    Watchdog,
    Status(String),
    Stopping,
}

/// The notices in one datagram (`KEY=VALUE` lines; unknown keys are ignored, as systemd does).
pub fn parse(datagram: &[u8]) -> Vec<Notice> {
    String::from_utf8_lossy(datagram)
        .lines()
        .filter_map(|line| match line.split_once('=') {
            Some(("READY", "1")) => Some(Notice::Ready),
            Some(("WATCHDOG", "1")) => Some(Notice::Watchdog),
            Some(("STOPPING", "1")) => Some(Notice::Stopping),
            Some(("STATUS", s)) => Some(Notice::Status(s.to_string())),
            _ => None,
        })
        .collect()
}

/// The private directory the sockets live in, removed with everything in it when dropped.
pub struct SocketDir(PathBuf);

impl SocketDir {
    /// `<tmp>/cinepilot-<domain>`, mode 0700, emptied of a previous (dead) launcher's sockets.
    pub fn create(domain: &str) -> Result<Self, String> {
        let dir = std::env::temp_dir().join(format!("cinepilot-{domain}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::DirBuilder::new()
            .mode(0o700)
            .create(&dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        Ok(Self(dir))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for SocketDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One child's notify socket.
pub struct NotifySocket {
    socket: UnixDatagram,
    path: PathBuf,
}

impl NotifySocket {
    pub fn bind(dir: &SocketDir, name: &str) -> io::Result<Self> {
        let path = dir.path().join(format!("{name}.notify"));
        let _ = std::fs::remove_file(&path);
        let socket = UnixDatagram::bind(&path)?;
        socket.set_nonblocking(true)?;
        Ok(Self { socket, path })
    }

    /// What the child's `NOTIFY_SOCKET` is set to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every notice waiting on the socket, oldest first.
    pub fn drain(&self) -> Vec<Notice> {
        let mut buf = [0u8; 4096];
        let mut out = Vec::new();
        while let Ok(n) = self.socket.recv(&mut buf) {
            out.extend(parse(&buf[..n]));
        }
        out
    }
}

/// Why a child counts as hung.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hang {
    /// It said READY, then sent no WATCHDOG ping for this long.
    Silent(Duration),
    /// It did not say READY within [`START_TIMEOUT`].
    NeverReady(Duration),
}

impl std::fmt::Display for Hang {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Hang::Silent(d) => write!(f, "hung: no watchdog ping for {:.1} s", d.as_secs_f64()),
            Hang::NeverReady(d) => {
                write!(f, "hung: not ready after {:.0} s", d.as_secs_f64())
            }
        }
    }
}

/// What one run of a child has told the launcher.
#[derive(Debug, Clone)]
pub struct Liveness {
    started: Instant,
    last_ping: Option<Instant>,
    stopping: bool,
    /// The stage's own STATUS line.
    pub status: String,
}

impl Liveness {
    pub fn new(started: Instant) -> Self {
        Self {
            started,
            last_ping: None,
            stopping: false,
            status: String::new(),
        }
    }

    pub fn hear(&mut self, notice: Notice, now: Instant) {
        match notice {
            Notice::Ready | Notice::Watchdog => self.last_ping = Some(now),
            Notice::Status(s) => self.status = s,
            Notice::Stopping => self.stopping = true,
        }
    }

    pub fn ready(&self) -> bool {
        self.last_ping.is_some()
    }

    /// Whether the child is hung at `now` with watchdog `watchdog`. A child shutting down
    /// (STOPPING) is not: the stop timeout deals with it.
    pub fn hang(&self, now: Instant, watchdog: Duration) -> Option<Hang> {
        if self.stopping {
            return None;
        }
        match self.last_ping {
            Some(t) if now.duration_since(t) > watchdog => {
                Some(Hang::Silent(now.duration_since(t)))
            }
            Some(_) => None,
            None if now.duration_since(self.started) > START_TIMEOUT => {
                Some(Hang::NeverReady(now.duration_since(self.started)))
            }
            None => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datagrams_parse_like_systemd_reads_them() {
        assert_eq!(
            parse(b"READY=1\nSTATUS=running\n"),
            vec![Notice::Ready, Notice::Status("running".into())]
        );
        assert_eq!(
            parse(b"WATCHDOG=1\nSTATUS=waiting for ATTITUDE: a=b\nMAINPID=7\n"),
            vec![
                Notice::Watchdog,
                Notice::Status("waiting for ATTITUDE: a=b".into())
            ]
        );
        assert_eq!(parse(b"STOPPING=1"), vec![Notice::Stopping]);
        assert!(parse(b"READY=0\ngarbage\n\xff\xfe").is_empty());
    }

    #[test]
    fn a_child_is_hung_only_after_a_silence_longer_than_the_watchdog() {
        let t0 = Instant::now();
        let w = Duration::from_secs(3);
        let mut l = Liveness::new(t0);
        assert_eq!(l.hang(t0 + Duration::from_secs(59), w), None, "starting");
        assert!(matches!(
            l.hang(t0 + Duration::from_secs(61), w),
            Some(Hang::NeverReady(_))
        ));
        l.hear(Notice::Ready, t0 + Duration::from_secs(1));
        assert!(l.ready());
        assert_eq!(l.hang(t0 + Duration::from_secs(3), w), None);
        l.hear(Notice::Watchdog, t0 + Duration::from_secs(3));
        assert_eq!(l.hang(t0 + Duration::from_millis(5900), w), None);
        assert_eq!(
            l.hang(t0 + Duration::from_secs(7), w),
            Some(Hang::Silent(Duration::from_secs(4)))
        );
        l.hear(Notice::Stopping, t0 + Duration::from_secs(7));
        assert_eq!(l.hang(t0 + Duration::from_secs(30), w), None, "stopping");
    }

    #[test]
    fn a_child_reaches_its_socket_through_notify_socket() {
        let dir = SocketDir::create(&format!("wdtest_{}", std::process::id())).unwrap();
        let sock = NotifySocket::bind(&dir, "planner").unwrap();
        let tx = UnixDatagram::unbound().unwrap();
        tx.send_to(b"READY=1\nSTATUS=running\n", sock.path())
            .unwrap();
        tx.send_to(b"WATCHDOG=1\n", sock.path()).unwrap();
        assert_eq!(
            sock.drain(),
            vec![
                Notice::Ready,
                Notice::Status("running".into()),
                Notice::Watchdog
            ]
        );
        assert!(sock.drain().is_empty());
        let path = dir.path().to_path_buf();
        drop(sock);
        drop(dir);
        assert!(!path.exists(), "the directory goes with the launcher");
    }
}

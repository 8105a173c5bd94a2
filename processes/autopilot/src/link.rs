//! The link over a real MAVLink connection: [`AutopilotLink`] opens it, runs a receive thread
//! feeding a channel, and drives a [`Session`] (the protocol, free of I/O) with what arrives.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{ConnectionAddress, MavConnection, MavHeader};
use shared_types::{monotonic_ns, GimbalCmd, Trajectory};
use tracing::{info, warn};

use crate::params::{AutopilotParams, ParamsError};
use crate::session::{LinkCounters, LinkOutput, Session};

/// A MAVLink connection in the dialect the link speaks (ardupilotmega, a superset of common,
/// so that ArduPilot's own messages parse instead of counting as malformed).
pub type Connection = dyn MavConnection<MavMessage> + Send + Sync;

/// Why the link could not start.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("autopilot link: cannot open `connection` '{connection}': {source}")]
    Open {
        connection: String,
        source: std::io::Error,
    },
}

/// What the receive thread hands over.
enum Rx {
    Message(u64, MavHeader, Box<MavMessage>),
    Malformed,
    IoError,
}

/// How long a UDP read blocks, so the receive thread notices a stop request.
const UDP_READ_TIMEOUT: Duration = Duration::from_millis(100);

/// A [`Session`] over a real connection, with a receive thread feeding a channel.
///
/// `main.rs` calls [`AutopilotLink::tick`] every few milliseconds (10 ms is plenty: setpoints
/// keep their own cadence) and publishes what it returns.
pub struct AutopilotLink {
    session: Session,
    conn: Arc<Connection>,
    rx: Receiver<Rx>,
    stop: Arc<AtomicBool>,
}

impl AutopilotLink {
    /// Validates the parameters and opens `params.connection`.
    pub fn open(params: &AutopilotParams) -> Result<Self, LinkError> {
        params.validate()?;
        let open_err = |source| LinkError::Open {
            connection: params.connection.clone(),
            source,
        };
        let address =
            match ConnectionAddress::parse_address(&params.connection).map_err(open_err)? {
                ConnectionAddress::Udp(udp) => {
                    ConnectionAddress::Udp(udp.read_timeout(UDP_READ_TIMEOUT))
                }
                other => other,
            };
        let mut conn = mavlink::Connectable::connect::<MavMessage>(&address).map_err(open_err)?;
        conn.set_allow_recv_any_version(true);
        let conn: Arc<Connection> = Arc::new(conn);
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        {
            let (conn, stop) = (conn.clone(), stop.clone());
            std::thread::Builder::new()
                .name("mavlink-rx".into())
                .spawn(move || receive_loop(&*conn, &stop, &tx))
                .map_err(open_err)?;
        }
        info!(connection = %params.connection, "autopilot link open");
        Ok(Self {
            session: Session::new(params, monotonic_ns()),
            conn,
            rx,
            stop,
        })
    }

    /// Takes in what arrived, offers the latest trajectory and gimbal command (either may be
    /// `None`: the previous ones stay in force while valid), sends what is due at `now_ns`,
    /// and returns the bus messages to publish.
    pub fn tick(
        &mut self,
        now_ns: u64,
        trajectory: Option<&Trajectory>,
        gimbal_cmd: Option<&GimbalCmd>,
    ) -> LinkOutput {
        let mut out = LinkOutput::default();
        loop {
            match self.rx.try_recv() {
                Ok(Rx::Message(t, header, msg)) => self.session.receive(t, &header, &msg, &mut out),
                Ok(Rx::Malformed) => self.session.malformed(),
                Ok(Rx::IoError) => self.session.io_error(),
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    self.session.io_error();
                    break;
                }
            }
        }
        if let Some(t) = trajectory {
            self.session.set_trajectory(t);
        }
        if let Some(g) = gimbal_cmd {
            self.session.set_gimbal_cmd(g);
        }
        let header = self.session.header();
        for msg in self.session.tick(now_ns) {
            if let Err(e) = self.conn.send(&header, &msg) {
                let errors = self.session.send_failed();
                if errors.is_power_of_two() {
                    warn!(%e, errors, "MAVLink send failed");
                }
            }
        }
        out
    }

    pub fn counters(&self) -> LinkCounters {
        self.session.counters()
    }

    pub fn session(&self) -> &Session {
        &self.session
    }
}

impl Drop for AutopilotLink {
    fn drop(&mut self) {
        // UDP reads time out, so the receive thread ends within UDP_READ_TIMEOUT; a serial
        // read may block until the next byte, so the thread is not joined.
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn receive_loop(conn: &Connection, stop: &AtomicBool, tx: &mpsc::Sender<Rx>) {
    while !stop.load(Ordering::Relaxed) {
        let item = match conn.recv() {
            Ok((header, msg)) => Rx::Message(monotonic_ns(), header, Box::new(msg)),
            Err(MessageReadError::Parse(_)) => Rx::Malformed,
            Err(MessageReadError::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(MessageReadError::Io(_)) => {
                // For example ICMP "connection refused" on udpout before the peer listens.
                std::thread::sleep(Duration::from_millis(10));
                Rx::IoError
            }
        };
        if tx.send(item).is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_a_bad_connection_names_it() {
        let params = AutopilotParams {
            connection: "serial:/dev/does-not-exist:57600".into(),
            ..Default::default()
        };
        let e = AutopilotLink::open(&params)
            .err()
            .expect("fails")
            .to_string();
        assert!(e.contains("/dev/does-not-exist"), "{e}");
        assert!(e.contains("connection"), "{e}");
    }
}

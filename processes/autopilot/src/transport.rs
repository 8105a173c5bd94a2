//! The bytes under the link: a UDP socket, a TCP stream or a serial port, opened from the
//! `connection` string, split into a receiving half (owned by the receive thread) and a
//! sending half.
//!
//! The link owns its sockets instead of using the mavlink crate's connections because the
//! security rules need what those hide: the address each datagram came from (to lock onto the
//! flight controller and drop everyone else), the raw frame (to check its signature and say
//! why it was refused), and where replies go (only to the locked peer, never to "whoever sent
//! last").

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Where the flight controller is, parsed from `connection`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// Listen on this address; send to the peer the link locked onto.
    UdpIn(SocketAddr),
    /// Send to this address from an ephemeral port; accept only from it.
    UdpOut(SocketAddr),
    /// Connect to a TCP server (ArduPilot SITL's 5760).
    TcpOut(SocketAddr),
    /// A serial device at a baud rate.
    Serial { device: PathBuf, baud: u32 },
}

impl Endpoint {
    /// Parses `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT` or
    /// `serial:DEVICE:BAUD`; the error says what is wrong with `s`.
    pub fn parse(s: &str) -> Result<Self, String> {
        let (scheme, rest) = s.split_once(':').ok_or_else(|| {
            format!("'{s}' must be udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT or serial:DEVICE:BAUD")
        })?;
        let address = || -> Result<SocketAddr, String> {
            rest.to_socket_addrs()
                .map_err(|e| format!("'{s}': '{rest}' is not HOST:PORT ({e})"))?
                .next()
                .ok_or_else(|| format!("'{s}': '{rest}' resolves to no address"))
        };
        match scheme {
            "udpin" => Ok(Self::UdpIn(address()?)),
            "udpout" => Ok(Self::UdpOut(address()?)),
            "tcpout" => Ok(Self::TcpOut(address()?)),
            "serial" => {
                let (device, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| format!("'{s}' must be serial:DEVICE:BAUD"))?;
                let baud: u32 =
                    baud.parse().ok().filter(|&b| b > 0).ok_or_else(|| {
                        format!("'{s}': baud rate '{baud}' is not a positive number")
                    })?;
                if device.is_empty() {
                    return Err(format!("'{s}': no device"));
                }
                Ok(Self::Serial {
                    device: device.into(),
                    baud,
                })
            }
            other => Err(format!(
                "'{s}': unknown transport '{other}' (udpin, udpout, tcpout or serial)"
            )),
        }
    }

    /// Whether the peer's address is learned from what arrives (and must be locked).
    pub fn learns_peer(&self) -> bool {
        matches!(self, Self::UdpIn(_))
    }
}

/// How long a read blocks, so that the receive thread notices a stop request.
pub const READ_TIMEOUT: Duration = Duration::from_millis(100);

/// The receiving half.
pub enum RxHalf {
    /// Datagrams with their sender.
    Udp(UdpSocket),
    /// A byte stream without addresses (TCP, serial): the far end is the only peer.
    Stream(Box<dyn Read + Send>),
}

/// The sending half. On UDP the destination is the locked peer (shared with the receive
/// thread, which locks it) or the fixed `udpout` address.
pub enum TxHalf {
    Udp {
        socket: UdpSocket,
        peer: Arc<Mutex<Option<SocketAddr>>>,
    },
    Stream(Box<dyn Write + Send>),
}

/// Why the transport could not open; names the endpoint.
#[derive(Debug, thiserror::Error)]
#[error("autopilot link: cannot open `connection` '{connection}': {source}")]
pub struct OpenError {
    pub connection: String,
    pub source: io::Error,
}

/// Opens `endpoint`. `peer` is where UDP replies go: set here for `udpout`, by the receive
/// thread for `udpin`.
pub fn open(
    connection: &str,
    endpoint: &Endpoint,
    peer: Arc<Mutex<Option<SocketAddr>>>,
) -> Result<(RxHalf, TxHalf), OpenError> {
    let err = |source| OpenError {
        connection: connection.to_string(),
        source,
    };
    match endpoint {
        Endpoint::UdpIn(bind) | Endpoint::UdpOut(bind) => {
            let (local, fixed) = match endpoint {
                Endpoint::UdpIn(_) => (*bind, None),
                _ => (unspecified_like(bind), Some(*bind)),
            };
            let socket = UdpSocket::bind(local).map_err(err)?;
            socket.set_read_timeout(Some(READ_TIMEOUT)).map_err(err)?;
            if let Some(fixed) = fixed {
                *peer.lock().unwrap_or_else(|p| p.into_inner()) = Some(fixed);
            }
            let rx = socket.try_clone().map_err(err)?;
            Ok((RxHalf::Udp(rx), TxHalf::Udp { socket, peer }))
        }
        Endpoint::TcpOut(addr) => {
            let stream = TcpStream::connect_timeout(addr, Duration::from_secs(3)).map_err(err)?;
            stream.set_read_timeout(Some(READ_TIMEOUT)).map_err(err)?;
            stream.set_nodelay(true).map_err(err)?;
            let tx = stream.try_clone().map_err(err)?;
            Ok((
                RxHalf::Stream(Box::new(stream)),
                TxHalf::Stream(Box::new(tx)),
            ))
        }
        Endpoint::Serial { device, baud } => {
            let port = serialport::new(device.to_string_lossy(), *baud)
                .timeout(READ_TIMEOUT)
                .open()
                .map_err(|e| {
                    err(io::Error::other(format!(
                        "serial device '{}': {}",
                        device.display(),
                        e.description
                    )))
                })?;
            let tx = port.try_clone().map_err(|e| err(io::Error::other(e)))?;
            Ok((RxHalf::Stream(Box::new(port)), TxHalf::Stream(Box::new(tx))))
        }
    }
}

/// The wildcard address of the same family as `addr`, port 0 (for `udpout`'s own socket).
fn unspecified_like(addr: &SocketAddr) -> SocketAddr {
    match addr {
        SocketAddr::V4(a) if a.ip().is_loopback() => "127.0.0.1:0".parse().expect("literal"),
        SocketAddr::V4(_) => "0.0.0.0:0".parse().expect("literal"),
        SocketAddr::V6(_) => "[::]:0".parse().expect("literal"),
    }
}

impl TxHalf {
    /// Sends one frame; `Ok(false)` when there is nobody to send to yet (a `udpin` link that
    /// has not locked onto its flight controller).
    pub fn send(&mut self, bytes: &[u8]) -> io::Result<bool> {
        match self {
            TxHalf::Udp { socket, peer } => {
                let dest = *peer.lock().unwrap_or_else(|p| p.into_inner());
                match dest {
                    Some(d) => socket.send_to(bytes, d).map(|_| true),
                    None => Ok(false),
                }
            }
            TxHalf::Stream(w) => w.write_all(bytes).map(|()| true),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn connection_strings_parse_or_say_what_is_wrong() {
        assert_eq!(
            Endpoint::parse("udpin:127.0.0.1:14540").unwrap(),
            Endpoint::UdpIn("127.0.0.1:14540".parse().unwrap())
        );
        assert_eq!(
            Endpoint::parse("serial:/dev/ttyTHS1:921600").unwrap(),
            Endpoint::Serial {
                device: "/dev/ttyTHS1".into(),
                baud: 921_600
            }
        );
        assert!(Endpoint::parse("udpin:0.0.0.0:14540")
            .unwrap()
            .learns_peer());
        assert!(!Endpoint::parse("udpout:127.0.0.1:14540")
            .unwrap()
            .learns_peer());
        for (bad, says) in [
            ("udp://:14540", "unknown transport 'udp'"),
            ("udpin:14540", "not HOST:PORT"),
            ("serial:/dev/ttyUSB0", "serial:DEVICE:BAUD"),
            ("serial:/dev/ttyUSB0:fast", "'fast'"),
            ("tcpin:0.0.0.0:5760", "unknown transport 'tcpin'"),
            ("nothing", "must be"),
        ] {
            let e = Endpoint::parse(bad).unwrap_err();
            assert!(e.contains(says) && e.contains(bad), "{bad}: {e}");
        }
    }

    #[test]
    fn a_missing_serial_device_is_named() {
        let ep = Endpoint::parse("serial:/dev/does-not-exist:57600").unwrap();
        let e = open("serial:/dev/does-not-exist:57600", &ep, Default::default())
            .err()
            .expect("fails")
            .to_string();
        assert!(e.contains("serial device '/dev/does-not-exist'"), "{e}");
    }

    #[test]
    fn udpin_sends_nothing_until_a_peer_is_locked() {
        let ep = Endpoint::parse("udpin:127.0.0.1:0").unwrap();
        let peer = Arc::new(Mutex::new(None));
        let (_rx, mut tx) = open("udpin:127.0.0.1:0", &ep, peer.clone()).unwrap();
        assert!(!tx.send(b"x").unwrap());
        let listener = UdpSocket::bind("127.0.0.1:0").unwrap();
        *peer.lock().unwrap() = Some(listener.local_addr().unwrap());
        assert!(tx.send(b"x").unwrap());
        let mut buf = [0u8; 4];
        listener.set_read_timeout(Some(READ_TIMEOUT)).unwrap();
        assert_eq!(listener.recv(&mut buf).unwrap(), 1);
    }
}

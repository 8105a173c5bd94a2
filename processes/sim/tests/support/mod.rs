//! Shared by the tests that fly the simulator's MAVLink server over loopback UDP (MAVSDK's here,
//! the autopilot link's in `processes/autopilot/tests`, included there with `#[path]`): a free
//! port for the client to listen on, and the server running on its own thread, sending to it.

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use sim::mavlink_server::{MavlinkServer, ServerConfig};
use sim::SimConfig;

/// A UDP port free right now on loopback.
pub fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The simulator's MAVLink server on its own thread, on flat ground at the default config,
/// sending from the start (udpout) to the client listening on loopback `client_port`.
pub struct RunningServer {
    stop: Arc<AtomicBool>,
    runner: JoinHandle<MavlinkServer>,
}

impl RunningServer {
    pub fn start(client_port: u16) -> Self {
        let config = ServerConfig {
            bind: "127.0.0.1:0".parse().unwrap(),
            udpout: Some(format!("127.0.0.1:{client_port}").parse().unwrap()),
            ..ServerConfig::default()
        };
        let mut server = MavlinkServer::new(config, &SimConfig::default(), Box::new(|_, _| 0.0))
            .expect("server starts");
        let stop = Arc::new(AtomicBool::new(false));
        let runner = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                server.run(&stop);
                server
            })
        };
        Self { stop, runner }
    }

    /// Stops the server's loop and hands back the server, for its counters and its simulator.
    pub fn stop(self) -> MavlinkServer {
        self.stop.store(true, Ordering::Relaxed);
        self.runner.join().unwrap()
    }
}

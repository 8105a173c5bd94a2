//! The live Foxglove bridge: the `foxglove` crate's WebSocket server on the same channels as a
//! recording, and the one thing a client may publish, a `shot_request` (JSON).
//!
//! A client's message is untrusted: it is decoded with the field-naming decoder of `json.rs`,
//! marked as coming from the bridge (`ShotSource::Bridge`), validated, and only then handed to
//! the bus loop (the server's threads never touch the bus); anything else is refused with a
//! logged reason and counted. The director decides whether the request is flown.

use crate::json::{decode, DecodeError};
use foxglove::websocket::{Capability, Client, ClientChannel, ServerListener};
use foxglove::{Context, WebSocketServer, WebSocketServerHandle};
use serde_json::Value;
use shared_types::{ShotRequest, ShotSource};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};

/// Topics a client may advertise for a shot request.
pub const SHOT_REQUEST_TOPICS: [&str; 2] = ["shot_request", "/cinepilot/shot_request"];

/// Turns a client's JSON into a shot request from the bridge: `source` is set to the bridge
/// whatever the client wrote, `request_id` is optional (then `default_id`).
pub fn request_from_client(payload: &[u8], default_id: u64) -> Result<ShotRequest, DecodeError> {
    let mut v: Value = serde_json::from_slice(payload)?;
    let Value::Object(map) = &mut v else {
        return Err(DecodeError::NotAnObject);
    };
    map.insert("source".into(), Value::from(ShotSource::Bridge as u8));
    map.entry("request_id").or_insert(Value::from(default_id));
    decode(&v)
}

/// What the server's listener counted.
#[derive(Debug, Default)]
pub struct BridgeCounts {
    pub accepted: AtomicU64,
    pub refused: AtomicU64,
}

struct Listener {
    inbox: Mutex<Sender<ShotRequest>>,
    counts: Arc<BridgeCounts>,
}

impl Listener {
    fn refuse(&self, client: &Client, why: &str) {
        let n = self.counts.refused.fetch_add(1, Ordering::Relaxed) + 1;
        tracing::warn!(client = ?client.id(), refused = n, "bridge: refused a client message: {why}");
    }
}

impl ServerListener for Listener {
    fn on_client_advertise(&self, client: Client, ch: &ClientChannel) {
        if !SHOT_REQUEST_TOPICS.contains(&ch.topic.as_str()) || ch.encoding != "json" {
            self.refuse(
                &client,
                &format!(
                    "advertised '{}' ({}); only 'shot_request' in JSON is taken",
                    ch.topic, ch.encoding
                ),
            );
        }
    }

    fn on_message_data(&self, client: Client, ch: &ClientChannel, payload: &[u8]) {
        if !SHOT_REQUEST_TOPICS.contains(&ch.topic.as_str()) || ch.encoding != "json" {
            return self.refuse(&client, &format!("a message on '{}'", ch.topic));
        }
        let id = self.counts.accepted.load(Ordering::Relaxed) + 1;
        match request_from_client(payload, id) {
            Ok(r) => {
                let sent = self.inbox.lock().map(|tx| tx.send(r).is_ok());
                if sent.unwrap_or(false) {
                    self.counts.accepted.fetch_add(1, Ordering::Relaxed);
                    tracing::info!(
                        request_id = r.request_id,
                        "bridge: shot request from a client"
                    );
                } else {
                    self.refuse(&client, "the bridge is shutting down");
                }
            }
            Err(e) => self.refuse(&client, &format!("shot_request: {e}")),
        }
    }
}

/// A running bridge: the server, and the requests its clients sent, waiting for the bus loop.
pub struct Bridge {
    server: Option<WebSocketServerHandle>,
    pub inbox: Receiver<ShotRequest>,
    pub counts: Arc<BridgeCounts>,
    pub port: u16,
}

impl Bridge {
    /// Serves `ctx`'s channels on `host:port` (port 0: any free one).
    pub fn start(ctx: &Arc<Context>, host: &str, port: u16) -> Result<Self, String> {
        let (tx, rx) = channel();
        let counts = Arc::new(BridgeCounts::default());
        let listener = Arc::new(Listener {
            inbox: Mutex::new(tx),
            counts: counts.clone(),
        });
        let server = WebSocketServer::new()
            .name("cinepilot")
            .context(ctx)
            .bind(host, port)
            .capabilities([Capability::ClientPublish])
            .supported_encodings(["json"])
            .listener(listener)
            .start_blocking()
            .map_err(|e| format!("Foxglove bridge on {host}:{port}: {e}"))?;
        let port = server.port();
        Ok(Self {
            server: Some(server),
            inbox: rx,
            counts,
            port,
        })
    }

    /// Stops the server (its clients are disconnected).
    pub fn stop(&mut self) {
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_client_request_is_marked_as_the_bridges_and_bad_ones_name_the_field() {
        let ok = br#"{"shot": {"distance_m": 8, "phi_rel_rad": 1.0, "theta_rel_rad": 0.3,
            "sp_x": 0.5, "sp_y": 0.5, "rate": 0, "transition_s": 2, "motion": 0, "actor_kind": 0},
            "source": 0}"#;
        let r = request_from_client(ok, 7).unwrap();
        assert_eq!(r.source, ShotSource::Bridge as u8);
        assert_eq!(r.request_id, 7);
        let far = String::from_utf8_lossy(ok).replace("\"distance_m\": 8", "\"distance_m\": 9000");
        assert_eq!(
            request_from_client(far.as_bytes(), 1)
                .unwrap_err()
                .to_string(),
            "invalid message: field 'distance_m': out of range"
        );
        let missing = String::from_utf8_lossy(ok).replace("\"sp_y\": 0.5,", "");
        assert_eq!(
            request_from_client(missing.as_bytes(), 1)
                .unwrap_err()
                .to_string(),
            "field 'shot.sp_y': missing"
        );
        assert!(request_from_client(b"[1]", 1).is_err());
        assert!(request_from_client(b"{", 1).is_err());
    }
}

//! `cinepilot keys`: a new key is private and never overwrites; `provision` gives it to a
//! flight controller (a pymavlink one, `provision_peer.py`) and confirms it from a HEARTBEAT
//! signed with it; the key is refused on a network link unless the user says it is trusted.

use std::os::unix::fs::PermissionsExt;
use std::process::Command;
use system_tests::*;

/// `cinepilot keys provision --key KEY --connection CONNECTION` with `extra` arguments.
fn provision(key: &str, connection: &str, extra: &[&str]) -> (bool, String) {
    let args = [
        "keys",
        "provision",
        "--key",
        key,
        "--connection",
        connection,
    ];
    cinepilot(&[&args[..], extra].concat())
}

fn cinepilot(args: &[&str]) -> (bool, String) {
    let out = Command::new(bin("cinepilot")).args(args).output().unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

#[test]
fn keys_new_writes_a_private_key_and_provision_hands_it_to_a_flight_controller() {
    require_python_module("pymavlink");
    let dir = tempfile::tempdir().unwrap();
    let key = dir.path().join("fc.key");
    let key_s = key.display().to_string();
    let (ok, text) = cinepilot(&["keys", "new", "--out", &key_s]);
    assert!(ok, "{text}");
    let mode = std::fs::metadata(&key).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    let hex = std::fs::read_to_string(&key).unwrap().trim().to_string();
    assert_eq!(hex.len(), 64);
    let (ok, text) = cinepilot(&["keys", "new", "--out", &key_s]);
    assert!(!ok && text.contains("fc.key"), "never overwrites: {text}");

    let port = free_udp_port();
    let connection = format!("udpout:127.0.0.1:{port}");
    let (ok, text) = provision(&key_s, &connection, &[]);
    assert!(
        !ok && text.contains("--allow-network"),
        "a network link is refused: {text}"
    );

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/provision_peer.py");
    let port_arg = port.to_string();
    let mut fc = PythonPeer::spawn(script, &["--port", &port_arg, "--duration", "5"]);
    std::thread::sleep(std::time::Duration::from_millis(500));
    let (ok, text) = provision(&key_s, &connection, &["--allow-network"]);
    assert!(ok, "provisioning failed: {text}");
    assert!(text.contains("provisioned"), "{text}");
    fc.child.wait().unwrap();
    assert_eq!(
        fc.output().trim(),
        hex,
        "the flight controller took our key"
    );

    // Against a flight controller that does not take it: a clear failure.
    let port = free_udp_port();
    let silent = format!("udpout:127.0.0.1:{port}");
    let (ok, text) = provision(&key_s, &silent, &["--allow-network", "--timeout", "1"]);
    assert!(!ok && text.contains("no HEARTBEAT signed"), "{text}");
}

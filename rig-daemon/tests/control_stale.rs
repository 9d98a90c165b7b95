//! The control socket's path at start: a stale socket left by a crashed run is replaced; a live one
//! (another daemon answering on it) is not stolen: the second daemon refuses to start (exit 2).

mod common;

use std::os::unix::net::UnixListener;
use std::process::Command;

use common::{ask, temp_dir};

#[test]
fn a_stale_socket_is_replaced_and_a_live_one_is_not_stolen() {
    let dir = temp_dir("stale");
    let (cfg, sock) = common::config(&dir, 0.0, "");
    // What a crashed daemon leaves: the socket file, nobody listening.
    drop(UnixListener::bind(&sock).unwrap());
    assert!(sock.exists());
    let first = common::start(&cfg, &sock, &[]);
    assert_eq!(ask(&sock, r#"{"cmd":"status"}"#)["ok"], true, "the stale socket was replaced");

    // A second daemon on the same socket (its own log directory).
    let other = dir.join("other");
    std::fs::create_dir_all(&other).unwrap();
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace(&dir.join("logs").display().to_string(), &other.join("logs").display().to_string());
    let cfg2 = other.join("rig.toml");
    std::fs::write(&cfg2, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rig")).args(["run", "--config", cfg2.to_str().unwrap()]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("another daemon is listening on it"), "{err}");
    // Refused before it opened anything: no log directory, no log file of the refused run.
    assert!(!other.join("logs").exists(), "the refused daemon wrote {:?}", std::fs::read_dir(other.join("logs")).ok());
    assert_eq!(ask(&sock, r#"{"cmd":"status"}"#)["ok"], true, "the first daemon still has its socket");

    assert_eq!(ask(&sock, r#"{"cmd":"shutdown"}"#)["ok"], true);
    common::finish(first);
    assert!(!sock.exists(), "removed on stop");
}

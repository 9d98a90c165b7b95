//! Who may use the control socket: its mode (0660) and group decide. As root, a client running as
//! `nobody` (setpriv) without the socket's group is refused by the kernel; with the group it is let
//! in, and its requests are logged with its uid. Not root, or without setpriv: one line, no checks.

mod common;

use std::process::Command;

use common::{ask, temp_dir};
use rig_daemon::log::read_states;

const GROUP: &str = "rigctl-test";

fn have(tool: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {tool}")]).output().is_ok_and(|o| o.status.success())
}

#[test]
fn another_uid_needs_the_sockets_group() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 || !have("setpriv") || !have("groupadd") {
        println!("skipped: needs root, setpriv and groupadd to run a client as another uid");
        return;
    }
    let g = Command::new("groupadd").args(["-f", GROUP]).output().unwrap();
    assert!(g.status.success(), "groupadd: {}", String::from_utf8_lossy(&g.stderr));
    let dir = temp_dir("perm");
    let (cfg, sock) = common::config(&dir, 0.0, &format!("group = \"{GROUP}\"\nmode = \"0660\""));
    let child = common::start(&cfg, &sock, &[]);
    let as_nobody = |groups: &[&str], args: &[&str]| {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=nobody", "--regid=nogroup"]);
        match groups {
            [] => c.arg("--clear-groups"),
            g => c.arg(format!("--groups={}", g.join(","))),
        };
        c.arg(env!("CARGO_BIN_EXE_rig")).args(["ctl", "--socket", sock.to_str().unwrap()]).args(args).output().unwrap()
    };

    let o = as_nobody(&[], &["fail-safe"]);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "refused by the socket's mode: {err}");
    assert!(err.contains("Permission denied") || err.contains("permission denied"), "{err}");
    assert_eq!(ask(&sock, r#"{"cmd":"status"}"#)["operator_fail_safe"], false, "nothing happened");

    let o = as_nobody(&[GROUP], &["fail-safe"]);
    assert!(o.status.success(), "with the group: {o:?}");
    assert_eq!(ask(&sock, r#"{"cmd":"status"}"#)["operator_fail_safe"], true);
    let o = as_nobody(&[GROUP], &["clear-fail-safe"]);
    assert!(o.status.success(), "{o:?}");
    assert_eq!(ask(&sock, r#"{"cmd":"shutdown"}"#)["ok"], true);
    common::finish(child);

    let file = std::fs::read_dir(dir.join("logs")).unwrap().next().unwrap().unwrap().path();
    let log = read_states(&file).unwrap();
    let nobody = log.events.iter().filter(|e| e.text.starts_with("operator uid 65534: fail-safe accepted")).count();
    assert_eq!(nobody, 1, "the request is logged with the client's uid: {:?}", log.events);
    assert!(log.events.iter().any(|e| e.text.starts_with("operator uid 0: shutdown")), "{:?}", log.events);
}

//! Helpers of the tests that drive the real `rig` binary: running it, temp dirs, and for the
//! control-socket tests a `rig run` with the socket on, and clients. Each test binary uses a part.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// A fresh directory under the system temp dir (per test process: the name carries the pid).
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `rig ARGS...`, waited for.
pub fn rig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().unwrap()
}

/// stdout then stderr of `o`, as text.
pub fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// One request on a fresh connection; the reply.
pub fn ask(sock: &Path, line: &str) -> serde_json::Value {
    let mut s = UnixStream::connect(sock).unwrap();
    writeln!(s, "{line}").unwrap();
    let mut reply = String::new();
    BufReader::new(&s).read_line(&mut reply).unwrap();
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{reply:?}: {e}"))
}

/// `rig ctl --socket SOCK ARGS...`.
pub fn ctl(sock: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["ctl", "--socket", sock.to_str().unwrap()])
        .args(args)
        .output()
        .unwrap()
}

/// config/default.toml with logs in `dir`, R-S as the law, no time limit (`duration_s`, 0 = until
/// stopped) and the control socket at `dir/control.sock`, plus `extra` TOML. Returns (config, socket).
pub fn config(dir: &Path, duration_s: f64, control_extra: &str) -> (PathBuf, PathBuf) {
    let sock = dir.join("control.sock");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/default.toml")).unwrap();
    let text = text
        .replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()))
        .replace("law = \"nrs\"\nbeta = 0.0\ngamma = 0.7", "law = \"rakheja-sankar\"\nbeta = 0.0")
        .replace("duration_s = 30.0\nstack", &format!("duration_s = {duration_s:?}\nstack"));
    assert!(
        text.contains("rakheja-sankar") && text.contains(&format!("duration_s = {duration_s:?}")),
        "config/default.toml changed"
    );
    let cfg = dir.join("rig.toml");
    std::fs::write(
        &cfg,
        format!("{text}\n[control]\nenabled = true\nsocket = \"{}\"\n{control_extra}\n", sock.display()),
    )
    .unwrap();
    (cfg, sock)
}

/// Start `rig run --config CFG ARGS...` and wait until its socket answers (or it exits).
pub fn start(cfg: &Path, sock: &Path, args: &[&str]) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "--config", cfg.to_str().unwrap()])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !(sock.exists() && UnixStream::connect(sock).is_ok()) {
        if let Ok(Some(s)) = child.try_wait() {
            panic!("the daemon exited ({s}) before its socket answered");
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "no control socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    child
}

/// Wait for the daemon to exit; its stdout and stderr, asserting exit 0.
pub fn finish(child: Child) -> String {
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    text
}

/// Poll `status` until `pred` holds (at most `secs`); the last status.
pub fn wait_status(sock: &Path, secs: f64, pred: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let t0 = Instant::now();
    loop {
        let st = ask(sock, r#"{"cmd":"status"}"#);
        if pred(&st) {
            return st;
        }
        assert!(t0.elapsed().as_secs_f64() < secs, "status never matched: {st}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

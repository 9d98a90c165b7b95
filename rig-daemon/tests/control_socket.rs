//! The control socket on a real `rig run` (sim backend, real time): law switches while running apply
//! at one cycle boundary with the estimator continuous and replay reproducing them bit for bit; bad,
//! oversize and silent clients and a burst of 10 000 requests are answered or refused clearly; the
//! operator's fail-safe latch holds the fail-safe current; `rig ctl` talks to it; shutdown stops it.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rig_daemon::log::read_states;
use rig_daemon::safety::FailCause;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-ctl-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ask(sock: &Path, line: &str) -> serde_json::Value {
    let mut s = UnixStream::connect(sock).unwrap();
    writeln!(s, "{line}").unwrap();
    let mut reply = String::new();
    BufReader::new(&s).read_line(&mut reply).unwrap();
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{reply:?}: {e}"))
}

fn ctl(sock: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["ctl", "--socket", sock.to_str().unwrap()])
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn operator_switches_laws_safely_while_the_rig_runs() {
    let dir = temp_dir("run");
    let sock = dir.join("control.sock");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/default.toml")).unwrap();
    let text = text
        .replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()))
        .replace("law = \"nrs\"\nbeta = 0.0\ngamma = 0.7", "law = \"rakheja-sankar\"\nbeta = 0.0")
        .replace("duration_s = 30.0\nstack", "duration_s = 0.0\nstack");
    assert!(text.contains("rakheja-sankar") && text.contains("duration_s = 0.0"), "config/default.toml changed");
    let cfg = dir.join("rig.toml");
    std::fs::write(&cfg, format!("{text}\n[control]\nenabled = true\nsocket = \"{}\"\n", sock.display())).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "--config", cfg.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !(sock.exists() && UnixStream::connect(&sock).is_ok()) {
        assert!(t0.elapsed() < Duration::from_secs(20), "no control socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = ask(&sock, "{\"cmd\":\"status\"}");
    assert_eq!((status["v"].as_u64(), status["ok"].as_bool()), (Some(1), Some(true)), "{status}");
    std::thread::sleep(Duration::from_millis(1500));
    // A silent client holds a connection open throughout; it must cost the others nothing.
    let _silent = UnixStream::connect(&sock).unwrap();

    let r = ask(&sock, r#"{"cmd":"set-law","law":{"law":"nrs","beta":0.0,"gamma":0.6}}"#);
    assert_eq!(r["ok"], true, "{r}");
    std::thread::sleep(Duration::from_millis(800));
    let o = ctl(&sock, &["set-param", "gamma=0.8"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    std::thread::sleep(Duration::from_millis(800));
    let o = ctl(&sock, &["set-law", "passive", "fraction=0.5"]);
    assert!(o.status.success() && String::from_utf8_lossy(&o.stdout).starts_with("ok"), "{o:?}");

    // Refusals, each with a reason.
    for (bad, want) in [
        ("not json", "bad request"),
        (r#"{"cmd":"set-law","law":{"law":"warp"}}"#, "warp"),
        (r#"{"cmd":"set-param","name":"fraction","value":1.5}"#, "fraction"),
        (r#"{"cmd":"set-param","name":"gamma","value":0.5}"#, "not a parameter of passive"),
        (r#"{"cmd":"format-disk"}"#, "format-disk"),
    ] {
        let r = ask(&sock, bad);
        assert_eq!(r["ok"], false, "{bad}: {r}");
        assert!(r["error"].as_str().unwrap().contains(want), "{bad}: {r}");
    }
    let mut big = UnixStream::connect(&sock).unwrap();
    big.write_all(&vec![b'x'; 100_000]).unwrap();
    big.write_all(b"\n").unwrap();
    let mut reply = String::new();
    BufReader::new(&big).read_line(&mut reply).unwrap();
    assert!(reply.contains("longer than"), "{reply}");
    let o = ctl(&sock, &["set-law", "passive", "fraction=2"]);
    assert_eq!(o.status.code(), Some(1), "a refused request exits 1");

    // A burst of 10 000 requests on one connection: every one answered.
    let s = UnixStream::connect(&sock).unwrap();
    let mut reader = BufReader::new(s.try_clone().unwrap());
    let burst = Instant::now();
    // Written from another thread: the replies must be read while the requests go out, or both
    // sides' socket buffers fill.
    let mut w = s.try_clone().unwrap();
    let writer = std::thread::spawn(move || {
        for _ in 0..10_000 {
            writeln!(w, "{{\"cmd\":\"status\"}}").unwrap();
        }
    });
    let mut answered = 0;
    let mut line = String::new();
    while answered < 10_000 {
        line.clear();
        reader.read_line(&mut line).unwrap();
        assert!(line.contains("\"ok\":true"), "{line}");
        answered += 1;
    }
    writer.join().unwrap();
    println!("10 000 status requests answered in {:.3} s", burst.elapsed().as_secs_f64());

    // The operator's fail-safe latch.
    assert_eq!(ask(&sock, r#"{"cmd":"fail-safe"}"#)["ok"], true);
    std::thread::sleep(Duration::from_millis(300));
    let st = ask(&sock, r#"{"cmd":"status"}"#);
    assert_eq!((st["operator_fail_safe"].as_bool(), st["fail_safe"].as_str()), (Some(true), Some("operator")), "{st}");
    assert_eq!(st["current_a"].as_f64(), Some(0.0), "the fail-safe current");
    assert_eq!(ask(&sock, r#"{"cmd":"clear-fail-safe"}"#)["ok"], true);
    std::thread::sleep(Duration::from_millis(300));
    let o = ctl(&sock, &["status"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("running"), "{o:?}");
    assert_eq!(ask(&sock, r#"{"cmd":"shutdown"}"#)["ok"], true);
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(!sock.exists(), "the socket is removed on stop");
    println!("{text}");

    let file = std::fs::read_dir(dir.join("logs")).unwrap().next().unwrap().unwrap().path();
    let log = read_states(&file).unwrap();
    let laws: Vec<_> = log.params.iter().map(|p| p.law).collect();
    assert_eq!(laws.len(), 4, "start + three changes: {laws:?}");
    // Each switch at one cycle boundary: the law id changes between two consecutive records, once.
    let switches: Vec<_> = log.records.windows(2).filter(|w| w[0].law_id != w[1].law_id).collect();
    assert_eq!(switches.len(), 2, "R-S -> N-R-S -> (N-R-S gamma 0.8) -> passive changes the id twice");
    for w in &switches {
        assert!(w[1].states.valid && w[0].states.valid, "the estimator keeps its state across a switch");
        assert!((w[1].states.x_rel - w[0].states.x_rel).abs() < 1e-3, "continuous x_r");
    }
    assert!(log.records.iter().any(|r| r.external_fault == Some(FailCause::Operator) && r.current_a == 0.0));
    assert!(log.records.iter().all(|r| r.current_a <= 0.4));
    let ops = log.events.iter().filter(|e| e.text.starts_with("operator uid")).count();
    assert!(ops >= 10, "every request is an event with its uid: {ops}");
    let o = Command::new(env!("CARGO_BIN_EXE_rig")).args(["replay", file.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    assert!(String::from_utf8_lossy(&o.stdout).contains("bit-identical"));
}

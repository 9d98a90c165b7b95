//! The control socket on a real `rig run` (sim backend, real time): law switches while running apply
//! at one cycle boundary with the estimator continuous and replay reproducing them bit for bit; bad,
//! oversize and silent clients and a burst of 10 000 requests are answered or refused clearly; the
//! operator's fail-safe latch holds the fail-safe current; `rig ctl` talks to it; shutdown stops it.

mod common;

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{ask, ctl, temp_dir};

use rig_daemon::log::read_states;
use rig_daemon::safety::FailCause;

#[test]
fn operator_switches_laws_safely_while_the_rig_runs() {
    let dir = temp_dir("run");
    let (cfg, sock) = common::config(&dir, 0.0, "");
    let child = common::start(&cfg, &sock, &[]);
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
    // The cause shown is the first that holds: an overrun fail-safe (a loaded machine) outranks the
    // operator's until it clears.
    let st = common::wait_status(&sock, 10.0, |s| s["fail_safe"] == "operator");
    assert_eq!(st["operator_fail_safe"].as_bool(), Some(true), "{st}");
    assert_eq!(st["current_a"].as_f64(), Some(0.0), "the fail-safe current");
    assert_eq!(ask(&sock, r#"{"cmd":"clear-fail-safe"}"#)["ok"], true);
    std::thread::sleep(Duration::from_millis(300));
    let o = ctl(&sock, &["status"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("running"), "{o:?}");
    assert_eq!(ask(&sock, r#"{"cmd":"shutdown"}"#)["ok"], true);
    let text = common::finish(child);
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

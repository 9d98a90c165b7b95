//! Experiments and recording started and stopped from the control socket while `rig run` runs (sim
//! backend, real time): stop-recording closes the file complete and counts what was not written;
//! start-recording opens a new one; start-experiment checks the plan, gives it a file of its own with
//! the plan's metadata and step markers, refuses law changes while it runs, and at its end (or on
//! stop-experiment) the rig returns to the law it had, in a new file; `rig analyze` reads the
//! experiment's file as a plan.

mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::{ask, ctl, temp_dir, wait_status};
use rig_daemon::log::{read_states, ReadLog, StepPhase};

const PLAN: &str = r#"
name = "socket-test"
[[block]]
kind = "step"
name = "6 Hz"
excitation = { kind = "sine", amplitude_m = 0.002, freq_hz = 6.0 }
laws = [{ law = "passive", fraction = 0.5 }, { law = "nrs", beta = 0.0, gamma = 0.6 }]
duration_s = 1.0
settle_s = 0.5
"#;

fn logs(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<_> = std::fs::read_dir(dir.join("logs")).unwrap().map(|e| e.unwrap().path()).collect();
    v.sort();
    v
}

fn path_of(v: &serde_json::Value) -> PathBuf {
    PathBuf::from(v.as_str().unwrap_or_else(|| panic!("no file in {v}")))
}

fn read(p: &Path) -> ReadLog {
    read_states(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn operator_runs_experiments_and_switches_recording() {
    let dir = temp_dir("exp");
    let (cfg, sock) = common::config(&dir, 0.0, "");
    let plan = dir.join("socket-test.toml");
    std::fs::write(&plan, PLAN).unwrap();
    let child = common::start(&cfg, &sock, &[]);
    let st = wait_status(&sock, 10.0, |s| s["state"] == "running" && s["recording"] == true);
    let first = path_of(&st["log_file"]);

    // Recording off: the file is closed (complete, readable) and the loop goes on unrecorded.
    std::thread::sleep(Duration::from_millis(500));
    let r = ask(&sock, r#"{"cmd":"stop-recording"}"#);
    assert_eq!((r["ok"].as_bool(), r["recording"].as_bool()), (Some(true), Some(false)), "{r}");
    let off = wait_status(&sock, 5.0, |s| s["log_unrecorded"].as_u64() > Some(200));
    assert_eq!((off["recording"].as_bool(), off["log_file"].as_str()), (Some(false), None), "{off}");
    let o = ctl(&sock, &["start-recording"]);
    assert!(o.status.success(), "{o:?}");
    let second = path_of(&wait_status(&sock, 5.0, |s| s["recording"] == true)["log_file"]);
    assert_ne!(first, second, "a new file");

    // Bad plans are refused with the reason; nothing starts.
    for (bad, want) in [
        ("name = \"x\"\n[[block]]\nkind = \"warp\"\n", "warp"),
        (&PLAN.replace("amplitude_m = 0.002", "amplitude_m = -1.0") as &str, "amplitude"),
        (&PLAN.replace("fraction = 0.5", "fraction = 0.5, i_max_a = 9.0") as &str, "i_max"),
    ] {
        let req = serde_json::json!({ "cmd": "start-experiment", "plan_toml": bad, "name": "bad.toml" });
        let r = ask(&sock, &req.to_string());
        assert_eq!(r["ok"], false, "{r}");
        let e = r["error"].as_str().unwrap();
        assert!(e.contains("bad.toml") && e.to_lowercase().contains(want), "{want}: {e}");
    }
    assert!(ask(&sock, r#"{"cmd":"status"}"#)["experiment"].is_null());

    // The plan from the file, through rig ctl: two steps of 1 s.
    let o = ctl(&sock, &["--json", "start-experiment", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{o:?}");
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!((r["steps"].as_u64(), r["duration_s"].as_f64()), (Some(2), Some(2.0)), "{r}");
    let exp_file = path_of(&r["log_file"]);
    let st = wait_status(&sock, 5.0, |s| s["experiment"]["step"].as_u64() >= Some(1));
    assert_eq!(
        (st["experiment"]["name"].as_str(), st["experiment"]["steps"].as_u64(), st["log_file"].as_str()),
        (Some("socket-test.toml"), Some(2), exp_file.to_str()),
        "{st}"
    );
    let r = ask(&sock, r#"{"cmd":"set-law","law":{"law":"passive","fraction":1.0}}"#);
    assert!(r["ok"] == false && r["error"].as_str().unwrap().contains("experiment is running"), "{r}");
    let r = ask(&sock, &serde_json::json!({ "cmd": "start-experiment", "plan_toml": PLAN }).to_string());
    assert!(r["ok"] == false && r["error"].as_str().unwrap().contains("already running"), "{r}");
    // The loop ends the plan; the logger then closes its file (a few ms later) and opens the next.
    let exp_name = exp_file.to_str().unwrap().to_string();
    let st =
        wait_status(&sock, 8.0, |s| s["experiment"].is_null() && s["log_file"].as_str().is_some_and(|f| f != exp_name));
    let after = path_of(&st["log_file"]);

    // Again, stopped half-way.
    let o = ctl(&sock, &["start-experiment", plan.to_str().unwrap()]);
    assert!(o.status.success(), "{o:?}");
    wait_status(&sock, 5.0, |s| s["experiment"]["step"].as_u64() >= Some(1));
    std::thread::sleep(Duration::from_millis(300));
    let o = ctl(&sock, &["stop-experiment"]);
    assert!(o.status.success(), "{o:?}");
    wait_status(&sock, 5.0, |s| s["experiment"].is_null());
    let r = ask(&sock, r#"{"cmd":"stop-experiment"}"#);
    assert!(r["ok"] == false && r["error"].as_str().unwrap().contains("no experiment"), "{r}");
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(ask(&sock, r#"{"cmd":"shutdown"}"#)["ok"], true);
    let text = common::finish(child);

    // The files: start, after start-recording, experiment, after it, aborted experiment, after it.
    let files = logs(&dir);
    assert_eq!(files.len(), 6, "{files:?}\n{text}");
    assert_eq!((&files[0], &files[1], &files[2], &files[3]), (&first, &second, &exp_file, &after));
    let l: Vec<ReadLog> = files.iter().map(|f| read(f)).collect();
    for (f, log) in files.iter().zip(&l) {
        assert!(!log.truncated, "{} is complete", f.display());
        assert!(!log.records.is_empty(), "{}", f.display());
    }
    // Nothing recorded while recording was off; every cycle in the files after that, in order.
    let gap = l[1].records[0].cycle - l[0].records.last().unwrap().cycle - 1;
    assert!(gap >= 200, "{gap} cycles unrecorded");
    for w in l[1..].windows(2) {
        assert_eq!(w[1].records[0].cycle, w[0].records.last().unwrap().cycle + 1, "no cycle lost at a switch");
    }
    assert!(text.contains("unrecorded") || text.contains("not recorded"), "the summary counts it:\n{text}");

    // The experiment's file: the plan's metadata, two step starts and the end; laws as planned.
    let exp = &l[2];
    let starts: Vec<_> = exp.steps.iter().filter(|s| s.phase == StepPhase::Start).collect();
    assert_eq!(starts.len(), 2, "{:?}", exp.steps);
    assert!(exp.steps.iter().any(|s| s.phase == StepPhase::End), "the plan ran to its end");
    let c0 = starts[0].cycle;
    // 1 s steps at 2 kHz: step 2 starts in the first executed cycle at or after c0 + 2000 (an
    // overrun's skipped deadlines can move it later, never earlier).
    let c1 = starts[1].cycle;
    let before = exp.records.iter().rev().find(|r| r.cycle < c1).map(|r| r.cycle).unwrap();
    assert!(c1 >= c0 + 2000 && before < c0 + 2000, "step 2 at {c1}, previous executed cycle {before}, plan from {c0}");
    let step_law = |c: u64| exp.records.iter().find(|r| r.cycle == c).map(|r| r.law_id);
    assert_eq!((step_law(c0), step_law(starts[1].cycle)), (Some(0), Some(2)), "passive, then N-R-S");
    // After it: back to R-S.
    assert!(l[3].records.iter().all(|r| r.law_id == 1), "R-S again after the plan");
    // The aborted one: stopped, then R-S.
    assert!(l[4].steps.iter().any(|s| s.phase == StepPhase::Aborted), "{:?}", l[4].steps);
    assert!(l[5].records.iter().all(|r| r.law_id == 1));
    // Every request is an event.
    let ops: Vec<_> = l.iter().flat_map(|x| &x.events).filter(|e| e.text.starts_with("operator uid")).collect();
    for op in ["stop-recording", "start-recording", "start-experiment", "stop-experiment"] {
        assert!(ops.iter().any(|e| e.text.contains(op)), "{op}: {ops:?}");
    }

    // The analyst's view of the experiment's file: two steps, as planned.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["analyze", exp_file.to_str().unwrap(), "--json", dir.join("a.json").to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let a: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("a.json")).unwrap()).unwrap();
    assert_eq!(a["steps"].as_array().map(Vec::len), Some(2), "{a}");
    println!("files: {files:?}; unrecorded gap {gap} cycles");
}

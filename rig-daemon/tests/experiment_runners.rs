//! Experiments through the real binary: the lockstep runner (`rig sim`) and the real-time runner
//! (`rig run --experiment`) on the sim rig give the same records bit for bit where the RT run did not
//! skip deadlines; `rig replay` reproduces both logs' commands bit for bit, overruns and fail-safe
//! included; another law replays into a new log; bad logs give clear errors.

use std::path::{Path, PathBuf};
use std::process::Output;

use rig_daemon::log::{read_states, ReadLog, StepPhase};
use rig_daemon::safety::FailCause;

mod common;
use common::{rig, root, temp_dir, text};

/// The shipped default config (MR bed, realistic sensors) logging into `dir/logs`, plus `extra` TOML.
fn config(dir: &Path, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/default.toml")).unwrap();
    let text = text.replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()));
    let path = dir.join("rig.toml");
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

fn the_log(dir: &Path) -> PathBuf {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    v.sort();
    assert_eq!(v.len(), 1, "{v:?}");
    v.remove(0)
}

/// Two sine steps and a law change: 1.5 s.
const PLAN: &str = r#"
name = "runners"
[[block]]
kind = "step"
name = "warm"
excitation = { kind = "sine", amplitude_m = 0.002, freq_hz = 9.0 }
law = { law = "passive", fraction = 0.5 }
duration_s = 0.9
[[block]]
kind = "step"
name = "switching"
laws = [{ law = "rakheja-sankar", beta = 0.0 }, { law = "nrs", beta = 0.0, gamma = 0.6 }]
i_max_a = 0.3
duration_s = 0.3
"#;

fn plan(dir: &Path) -> PathBuf {
    let p = dir.join("plan.toml");
    std::fs::write(&p, PLAN).unwrap();
    p
}

fn replay(log: &Path, extra: &[&str]) -> (Output, serde_json::Value) {
    let json = log.with_extension("replay.json");
    let mut args = vec!["replay", log.to_str().unwrap(), "--json", json.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = rig(&args);
    let v = std::fs::read_to_string(&json).map(|t| serde_json::from_str(&t).unwrap()).unwrap_or_default();
    (o, v)
}

fn starts(log: &ReadLog) -> Vec<(usize, u64)> {
    log.steps.iter().filter(|s| s.phase == StepPhase::Start).map(|s| (s.index, s.cycle)).collect()
}

#[test]
fn lockstep_and_realtime_agree_and_replay_reproduces_both() {
    let d1 = temp_dir("lockstep");
    let d2 = temp_dir("realtime");
    // 500 Hz: on a loaded 2-core machine a 2 kHz RT run may overrun before there is much to compare.
    let slow = |dir: &Path| {
        let path = config(dir, "");
        let text = std::fs::read_to_string(&path).unwrap();
        let text = text
            .replace("period_ns = 500000", "period_ns = 2000000")
            .replace("physics_step_ns = 50000", "physics_step_ns = 100000");
        std::fs::write(&path, text).unwrap();
        path
    };
    let o = rig(&["sim", "--experiment", plan(&d1).to_str().unwrap(), "--config", slow(&d1).to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("3 steps, 750 cycles"), "{}", text(&o));
    let lock = read_states(the_log(&d1)).unwrap();
    let o = rig(&["run", "--experiment", plan(&d2).to_str().unwrap(), "--config", slow(&d2).to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let rt = read_states(the_log(&d2)).unwrap();

    // The plan ran to its end in both, with the steps at the same cycles.
    for log in [&lock, &rt] {
        assert_eq!(log.steps.last().unwrap().phase, StepPhase::End, "{:?}", log.steps);
        assert!(log.metadata("experiment").is_some_and(|m| m.contains_key("plan_json")));
    }
    assert_eq!(starts(&lock), vec![(0, 0), (1, 450), (2, 600)]);
    assert_eq!(lock.records.len(), 750);
    assert!(lock.timings.is_empty(), "lockstep runs log no timing");
    let first_gap =
        rt.records.windows(2).position(|w| w[1].cycle != w[0].cycle + 1).map_or(rt.records.len(), |i| i + 1);
    assert!(first_gap >= 250, "the RT run overran too early to compare ({first_gap} cycles)");
    for r in &rt.records[..first_gap] {
        let l = &lock.records[r.cycle as usize];
        assert_eq!(format!("{r:?}"), format!("{l:?}"), "cycle {} differs between the runners", r.cycle);
    }
    if first_gap == rt.records.len() {
        assert_eq!(starts(&rt), starts(&lock));
    }
    println!("runners compared over {first_gap} of {} cycles", rt.records.len());
    let laws: Vec<u8> = [0usize, 475, 625].iter().map(|&k| lock.records[k].law_id).collect();
    assert_eq!(laws, vec![0, 1, 2], "the law id follows the steps");
    assert!(lock.records[625].current_a <= 0.3, "the step's current map");

    for log in [&lock, &rt] {
        let (o, v) = replay(&log.path, &[]);
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("every current command is bit-identical"), "{}", text(&o));
        assert_eq!(v["cycles"].as_u64().unwrap(), log.records.len() as u64);
        assert_eq!(v["identical_decisions"], v["cycles"]);
        assert_eq!(v["steps_applied"].as_u64().unwrap(), 3);
    }
}

#[test]
fn replay_is_exact_through_overruns_and_fail_safe() {
    let dir = temp_dir("overruns");
    // Stalls after the start-up window: a single long one (deadlines skipped) and three in a row
    // (the overrun policy's fail-safe), plus the estimator's own settling fail-safe at the start.
    let extra = "[test]\nstalls = [{ at_cycle = 2300, periods = 7 }, { at_cycle = 2600, periods = 2 }, \
                 { at_cycle = 2603, periods = 2 }, { at_cycle = 2606, periods = 2 }, { at_cycle = 2609, periods = 2 }]\n";
    let cfg = config(&dir, extra);
    let plan = dir.join("plan.toml");
    std::fs::write(&plan, PLAN.replace("duration_s = 0.9", "duration_s = 1.5")).unwrap();
    let o = rig(&["run", "--experiment", plan.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let log = read_states(the_log(&dir)).unwrap();
    let skipped = log.records.windows(2).filter(|w| w[1].cycle != w[0].cycle + 1).count();
    assert!(skipped >= 2, "the stalls must skip deadlines");
    assert!(log.records.iter().any(|r| r.external_fault == Some(FailCause::Overrun)), "overrun fail-safe");
    assert!(log.records.iter().any(|r| r.fail_safe == Some(FailCause::EstimatorSettling)));
    let (o, v) = replay(&log.path, &[]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(v["identical"], v["cycles"]);
    assert_eq!(v["unexplained_gaps"].as_u64().unwrap(), 0, "{}", text(&o));
    assert!(v["skipped_cycles"].as_u64().unwrap() >= 7);
}

#[test]
fn replay_with_another_law_writes_what_it_would_have_done() {
    let dir = temp_dir("otherlaw");
    let o = rig(&["sim", "--experiment", plan(&dir).to_str().unwrap(), "--config", config(&dir, "").to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let log = the_log(&dir);
    let out = dir.join("what-if.mcap");
    let (o, v) = replay(&log, &["--law", "passive", "--set", "fraction=0.25", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(v["law"], "passive fraction 0.25");
    assert!(v["identical"].as_u64().unwrap() < v["cycles"].as_u64().unwrap());
    let new = read_states(&out).unwrap();
    // The output is built once: no stray partial files beside it.
    let stray: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
    let old = read_states(&log).unwrap();
    assert_eq!(new.records.len(), old.records.len());
    for (n, o) in new.records.iter().zip(&old.records) {
        assert_eq!((n.cycle, n.a_mass.to_bits(), n.x_rel.to_bits()), (o.cycle, o.a_mass.to_bits(), o.x_rel.to_bits()));
        if n.fail_safe.is_none() {
            // 0.25 of the map in force: 0.4 A before the "switching" block, 0.3 A in it.
            let i_max = if n.cycle < 1800 { 0.4 } else { 0.3 };
            assert!((n.current_a - 0.25 * i_max).abs() < 1e-12, "cycle {}: {}", n.cycle, n.current_a);
        }
    }
    assert_eq!(starts(&new), starts(&old));
    // Replaying the what-if log with the same override reproduces it.
    let (o, v) = replay(&out, &["--law", "passive", "--set", "fraction=0.25"]);
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(v["identical"], v["cycles"], "{}", text(&o));
    let bad = rig(&["replay", log.to_str().unwrap(), "--set", "gamma"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(text(&bad).contains("KEY=VALUE"), "{}", text(&bad));
    let bad = rig(&["replay", log.to_str().unwrap(), "--law", "passive", "--set", "gamma=0.5"]);
    assert!(text(&bad).contains("not a parameter of passive"), "{}", text(&bad));
}

#[test]
fn replay_refuses_bad_logs_clearly() {
    let dir = temp_dir("badlogs");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"this is not an MCAP file at all").unwrap();
    // A valid MCAP written by another program.
    let foreign = dir.join("foreign.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap())).unwrap();
        let ch = w.add_channel(0, "/camera/image", "raw", &Default::default()).unwrap();
        let header = mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 1, publish_time: 1 };
        w.write_to_known_channel(&header, b"pixels").unwrap();
        w.finish().unwrap();
    }
    for (f, want) in [
        (&empty, "empty"),
        (&junk, "not an MCAP"),
        (&foreign, "/camera/image"),
        (&dir.join("missing.mcap"), "missing.mcap"),
    ] {
        let o = rig(&["replay", f.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(text(&o).contains(want), "{}: {}", f.display(), text(&o));
        assert!(!text(&o).contains("panicked"), "{}", text(&o));
    }
    // A plan with an unknown key is refused before anything runs.
    let plan = dir.join("plan.toml");
    std::fs::write(&plan, PLAN.replace("duration_s = 0.3", "duration_s = 0.3\ncolour = \"red\"")).unwrap();
    let o = rig(&["sim", "--experiment", plan.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("colour") && text(&o).contains("plan.toml"), "{}", text(&o));
}

#[test]
fn check_config_checks_a_plan_against_the_config() {
    let dir = temp_dir("check");
    let cfg = config(&dir, "");
    let o = rig(&["check-config", cfg.to_str().unwrap(), "--experiment", plan(&dir).to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("experiment runners: 3 steps, 1.5 s (3000 cycles)"), "{}", text(&o));
    let hot = dir.join("hot.toml");
    std::fs::write(&hot, PLAN.replace("i_max_a = 0.3", "i_max_a = 0.5")).unwrap();
    let o = rig(&["check-config", cfg.to_str().unwrap(), "--experiment", hot.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("step 1") && text(&o).contains("limits.i_max_a"), "{}", text(&o));
    // rig run refuses it before any cycle runs.
    let o = rig(&["run", "--config", cfg.to_str().unwrap(), "--experiment", hot.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.join("logs").exists(), "no log for a refused plan");
}

//! The overrun policy on the real binary, with stalls injected into the sim backend's `read`
//! (`[test] stalls`): exact counts of overruns and missed deadlines, the fail-safe after N consecutive
//! overruns and its recovery, the stop after M in total (exit code 3), the start-up window.
//!
//! Counting rule (docs/config.md, `[overrun]`): a stall of p periods at cycle k makes cycle k end
//! between D_{k+p} and D_{k+p+1}, so it misses exactly p deadlines and the next cycle is k + p + 1, as
//! long as its wake latency plus execution time stays under one period. The tests run at 50 Hz so
//! that this margin (20 ms) holds on a loaded VM (where bursts of 5 to 10 ms wake latencies were seen
//! at SCHED_FIFO 80); a run in which the machine itself made a cycle late (an overrun at a cycle without
//! a stall, or a stall that missed more than p deadlines) is detected and repeated, at most six times.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

const PERIOD_NS: u64 = 20_000_000;

struct Policy {
    window_s: f64,
    n: u64,
    m: u64,
    recover_s: f64,
    duration_s: f64,
    stalls: &'static [(u64, u64)],
}

fn config(dir: &Path, p: &Policy) -> PathBuf {
    let stalls: Vec<String> = p.stalls.iter().map(|(k, n)| format!("{{ at_cycle = {k}, periods = {n} }}")).collect();
    let text = format!(
        r#"
[sim]
period_ns = {PERIOD_NS}
physics_step_ns = 200000
[sim.excitation]
kind = "sine"
amplitude_m = 0.002
freq_hz = 4.0
[cycle.estimator]
crossover_hz = 2.5
max_gap_s = 0.5
[cycle.law]
law = "nrs"
[cycle.limits]
i_max_a = 0.4
fail_safe_a = 0.05
[rt]
duration_s = {}
[overrun]
startup_window_s = {}
failsafe_after_consecutive = {}
stop_after_total = {}
recover_after_s = {}
[log]
dir = "{}"
[test]
stalls = [{}]
"#,
        p.duration_s,
        p.window_s,
        p.n,
        p.m,
        p.recover_s,
        dir.join("logs").display(),
        stalls.join(", ")
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Run until the only overruns are the injected ones, each missing exactly its stall's periods.
fn run_clean(name: &str, p: &Policy) -> (i32, Value) {
    let dir = std::env::temp_dir().join(format!("rig-overrun-{name}-{}", std::process::id()));
    for attempt in 1..=6 {
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let cfg = config(&dir, p);
        let summary = dir.join("summary.json");
        let out = Command::new(env!("CARGO_BIN_EXE_rig"))
            .args(["run", "--config", cfg.to_str().unwrap(), "--summary-json", summary.to_str().unwrap()])
            .output()
            .unwrap();
        let code = out.status.code().expect("exited");
        let text = std::fs::read_to_string(&summary).unwrap_or_else(|_| {
            panic!("no summary (exit {code}): {}", String::from_utf8_lossy(&out.stderr));
        });
        let v: Value = serde_json::from_str(&text).unwrap();
        let noise: Vec<String> = v["overrun_list"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|o| {
                let cycle = o["cycle"].as_u64().unwrap();
                let missed = o["missed"].as_u64().unwrap();
                !p.stalls.iter().any(|&(k, n)| k == cycle && n == missed)
            })
            .map(|o| o.to_string())
            .collect();
        if noise.is_empty() {
            print!("{}", String::from_utf8_lossy(&out.stdout));
            std::fs::remove_dir_all(&dir).ok();
            return (code, v);
        }
        println!("attempt {attempt}: the machine made cycles late by itself ({}); running again", noise.join(", "));
        std::thread::sleep(std::time::Duration::from_secs(2));
    }
    panic!("six runs in a row had overruns not injected by the test: this machine is too loaded for exact counts");
}

#[test]
fn a_stall_of_k_periods_misses_exactly_k_deadlines() {
    let p = Policy { window_s: 0.2, n: 3, m: 0, recover_s: 0.1, duration_s: 1.5, stalls: &[(50, 3)] };
    let (code, v) = run_clean("single", &p);
    assert_eq!(code, 0);
    assert_eq!(v["overruns"], 1);
    assert_eq!(v["missed_deadlines"], 3);
    assert_eq!(v["overrun_list"][0]["cycle"], 50);
    assert_eq!(v["overrun_list"][0]["missed"], 3);
    assert!(v["overrun_list"][0]["exec_us"].as_f64().unwrap() >= 60_000.0, "the stall is in the execution time");
    assert_eq!(v["deadlines"], 75, "1.5 s at 50 Hz");
    assert_eq!(v["cycles"], 72, "three deadlines skipped");
    assert_eq!(v["simulated_s"], 1.5, "the sim was advanced over the skipped periods");
    assert_eq!(v["overrun_fail_safe_entries"], 0);
    assert_eq!(v["events"]["overrun"], 1);
    assert_eq!(v["events"]["overrun_fail_safe"], 0);
    assert!(v["fail_safe_transitions"].get("overrun").is_none());
}

#[test]
fn n_consecutive_overruns_enter_fail_safe_and_recovery_leaves_it() {
    // Cycles 50, 52 and 54 (1 s in, the estimator settled) each stall one period: three consecutive
    // executed cycles overrun.
    let stalls = &[(50, 1), (52, 1), (54, 1)];
    let p = Policy { window_s: 0.2, n: 3, m: 0, recover_s: 0.2, duration_s: 1.5, stalls };
    let (code, v) = run_clean("consecutive", &p);
    assert_eq!(code, 0);
    assert_eq!(v["overruns"], 3);
    assert_eq!(v["missed_deadlines"], 3);
    assert_eq!(v["max_consecutive_overruns"], 3);
    assert_eq!(v["overrun_fail_safe_entries"], 1);
    assert_eq!(v["events"]["overrun"], 3);
    assert_eq!(v["events"]["overrun_fail_safe"], 1);
    assert_eq!(v["fail_safe_transitions"]["overrun"], 1);
    // Held from cycle 56 (the first after the third overrun) until 0.2 s after it: cycles 56..=64.
    let held = v["fail_safe_time_s"]["overrun"].as_f64().unwrap();
    assert!((held - 9.0 * 0.02).abs() < 1e-9, "overrun fail-safe held {held} s");
    assert_eq!(v["fail_safe_leaves"], 2, "left after settling and after the overrun fail-safe");
    assert_eq!(v["stopped_by"], "duration");
}

#[test]
fn m_overruns_in_total_stop_the_run_with_exit_code_3() {
    let p = Policy { window_s: 0.2, n: 0, m: 2, recover_s: 0.1, duration_s: 3.0, stalls: &[(40, 2), (60, 1)] };
    let (code, v) = run_clean("stop", &p);
    assert_eq!(code, 3, "the overrun policy's exit code");
    assert_eq!(v["exit_code"], 3);
    assert_eq!(v["stopped_by"], "overrun policy");
    assert_eq!(v["overruns"], 2);
    assert_eq!(v["missed_deadlines"], 3);
    assert_eq!(v["deadlines"], 62, "stopped right after cycle 60, which skipped 61");
    assert_eq!(v["events"]["overrun_stop"], 1);
    assert_eq!(v["events"]["overrun_fail_safe"], 0, "N = 0 never enters the overrun fail-safe");
    assert_eq!(v["events"]["stopping"], 1);
    assert_eq!(v["last_command_a"], 0.05, "the fail-safe current is still written last");
}

#[test]
fn overruns_in_the_startup_window_are_counted_but_ignored() {
    // N = 1 and M = 1: any overrun outside the window (0.5 s = 25 cycles) trips both at once.
    let p = Policy { window_s: 0.5, n: 1, m: 1, recover_s: 0.1, duration_s: 3.0, stalls: &[(10, 2), (60, 1)] };
    let (code, v) = run_clean("window", &p);
    assert_eq!(code, 3);
    assert_eq!(v["overruns"], 2);
    assert_eq!(v["overruns_in_startup_window"], 1);
    assert_eq!(v["overrun_list"][0]["in_startup_window"], true);
    assert_eq!(v["overrun_list"][1]["in_startup_window"], false);
    assert_eq!(v["overrun_fail_safe_entries"], 1);
    assert_eq!(v["events"]["overrun_fail_safe"], 1);
    assert_eq!(v["events"]["overrun_stop"], 1);
    assert_eq!(v["deadlines"], 62);
}

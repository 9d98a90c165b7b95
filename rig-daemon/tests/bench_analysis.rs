//! `rig bench --analysis-only --analysis-cycles N` on a small log: the harness runs end to end (log
//! written, analysed, read by our reader and by the Python baseline when installed). No timing bar:
//! the figures are for docs/performance.md, measured at 7.2 M cycles.

use std::path::Path;
use std::process::Command;

use rig_daemon::log::{read_states, synthetic};

#[test]
fn analysis_bench_runs_end_to_end() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../bench/py_mcap_read.py");
    let o = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["bench", "--analysis-only", "--analysis-cycles", "5000", "--py-mcap-script"])
        .arg(&script)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    for line in ["rig analyze_path", "5000 records analysed", "rig LogReader, every message", "one hour at 2 kHz"] {
        assert!(out.contains(line), "no {line:?} in\n{out}");
    }
    let python = out.contains("python mcap iter_decoded_messages") && out.contains("analysis / python reader");
    assert!(python || out.contains("python baseline skipped"), "{out}");
    if !python {
        println!("the Python mcap reader is not installed: its baseline was skipped");
    }
}

#[test]
fn the_benchmark_log_is_a_complete_stepped_sine_run() {
    let dir = synthetic::scratch_dir("bench-sine-log");
    let n = 30_000; // 2.5 steps of 6 s
    let path = rig_daemon::bench::write_sine_log(&dir, n).unwrap();
    let log = read_states(&path).unwrap();
    assert!(!log.truncated && log.records.len() as u64 == n && log.timings.len() as u64 == n);
    let plan = synthetic::sine_plan(n);
    assert_eq!(plan.steps.len(), 3);
    assert_eq!(log.steps.len(), 4, "three step starts and the plan's end");
    assert!(log.metadata("experiment").is_some_and(|m| m.contains_key("plan_json")));
    for (k, r) in log.records.iter().enumerate() {
        assert_eq!(format!("{r:?}"), format!("{:?}", synthetic::sine_record(&plan, k as u64)));
    }
    // A sine at the step's frequency: x'' of the base crosses zero twice per period.
    let crossings =
        log.records[..12_000].windows(2).filter(|w| (w[0].states.v_base > 0.0) != (w[1].states.v_base > 0.0)).count();
    assert!((59..=61).contains(&crossings), "{crossings} zero crossings of y' in 6 s at 5 Hz");
    std::fs::remove_dir_all(&dir).ok();
}

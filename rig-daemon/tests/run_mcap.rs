//! The MCAP file of a real `rig run` on the sim backend, read back by the mcap crate and by the official
//! Python reader: one `/rig/state` per cycle with contiguous sequence numbers (except counted drops), and
//! after SIGKILL everything but at most the last second.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rig_daemon::log::read_states;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-mcap-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The shipped default config with the log directory moved into `dir`.
fn config(dir: &Path) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("config/default.toml")).unwrap();
    assert!(text.contains("dir = \"out/logs\""), "config/default.toml changed its log dir");
    let text = text.replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()));
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn mcap_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("logs"))
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|e| e == "mcap")).collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn python_ready() -> bool {
    let ok =
        Command::new("python3").args(["-c", "import mcap, mcap_protobuf"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "the Python MCAP reader is missing: .ci/run must `python3 -m pip install mcap mcap-protobuf-support protobuf`"
        );
        println!("skipped the Python half: python mcap reader not installed (pip install mcap mcap-protobuf-support protobuf)");
    }
    ok
}

fn python_check(file: &Path, truncated: bool) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/check_mcap.py");
    let mut cmd = Command::new("python3");
    cmd.arg(&script).arg(file);
    if truncated {
        cmd.arg("--expect-truncated");
    }
    let o = cmd.output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    println!("python: {}", text.trim());
    assert!(o.status.success(), "check_mcap.py failed on {}:\n{text}", file.display());
}

#[test]
fn realtime_run_log_reads_in_rust_and_python() {
    let dir = temp_dir("run");
    let summary = dir.join("summary.json");
    let o = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "--config", config(&dir).to_str().unwrap(), "--duration", "3"])
        .args(["--summary-json", summary.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "rig run failed: {}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    let files = mcap_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let log = read_states(&files[0]).unwrap();
    assert!(!log.truncated, "a clean stop must close the file: {:?}", log.truncation);
    let cycles = s["cycles"].as_u64().unwrap();
    let dropped = s["log"]["dropped"].as_u64().unwrap();
    assert_eq!(log.records.len() as u64 + dropped, cycles, "one /rig/state per cycle, except drops");
    assert_eq!(log.timings.len(), log.records.len());
    // Cycle numbers contiguous except deadlines skipped after an overrun (the running count in a
    // cycle's timing includes the skip right after it) and drops; timestamps increase.
    let missed = s["missed_deadlines"].as_u64().unwrap();
    let mut unexplained = 0;
    for i in 1..log.records.len() {
        let gap = log.records[i].cycle - log.records[i - 1].cycle - 1;
        let before = if i >= 2 { log.timings[i - 2].missed } else { 0 };
        let skipped = log.timings[i - 1].missed - before;
        assert!(
            gap >= skipped,
            "cycle {}: gap {gap} smaller than the {skipped} deadlines skipped",
            log.records[i].cycle
        );
        unexplained += gap - skipped;
    }
    assert_eq!(unexplained, dropped, "gaps not explained by skipped deadlines must be counted drops");
    assert_eq!(log.timings.last().unwrap().missed, missed);
    assert!(log.records.windows(2).all(|w| w[1].t_ns > w[0].t_ns && w[1].cycle > w[0].cycle));
    assert!(log.config.is_some(), "config metadata record missing");
    println!("{cycles} cycles, {} records, {dropped} dropped, {missed} missed", log.records.len());
    if python_ready() {
        python_check(&files[0], false);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigkill_leaves_a_readable_log_missing_at_most_a_second() {
    let dir = temp_dir("kill");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "--config", config(&dir).to_str().unwrap(), "--duration", "30"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for the file to appear, then let the loop run a while.
    let t = Instant::now();
    while mcap_files(&dir).is_empty() && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let started = Instant::now();
    std::thread::sleep(Duration::from_secs(3));
    let alive = started.elapsed().as_secs_f64();
    child.kill().unwrap(); // SIGKILL: no destructor, no summary
    child.wait().unwrap();
    let files = mcap_files(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let log = read_states(&files[0]).unwrap();
    assert!(log.truncated, "a killed daemon cannot have written the summary");
    let last = log.records.last().expect("no records survived SIGKILL");
    let logged_s = (last.t_ns - log.records[0].t_ns) as f64 * 1e-9;
    println!(
        "alive {alive:.2} s after the file appeared; {:.2} s of records survived ({} records)",
        logged_s,
        log.records.len()
    );
    // The loop ran at least `alive` seconds (it starts before the file is written); at most one second
    // (two flush intervals of 500 ms) may be lost.
    assert!(logged_s >= alive - 1.0, "only {logged_s:.2} s of {alive:.2} s survived");
    if python_ready() {
        python_check(&files[0], true);
    }
    std::fs::remove_dir_all(&dir).ok();
}

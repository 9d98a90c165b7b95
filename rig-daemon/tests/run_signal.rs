//! `rig run` on the sim backend stops cleanly: on SIGTERM and SIGINT (exit 0, the fail-safe current
//! written last, a summary and an MCAP file) and after `--duration` by itself.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-run-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A daemon config: the sim at 2 kHz, the passive law at full current (0.4 A) so that the fail-safe
/// current (0.123 A) can only be the last command if the final write happened.
fn config(dir: &Path) -> PathBuf {
    let text = format!(
        r#"
[sim]
period_ns = 500000
[sim.damper]
model = "mr"
[cycle.law]
law = "passive"
fraction = 1.0
[cycle.limits]
i_max_a = 0.4
fail_safe_a = 0.123
[rt]
duration_s = 0
[log]
dir = "{}"
"#,
        dir.join("logs").display()
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn spawn(config: &Path, summary: &Path, extra: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "--config", config.to_str().unwrap(), "--summary-json", summary.to_str().unwrap()])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start rig run")
}

/// Wait for the child with a timeout; kill it (and fail) if it hangs.
fn wait(mut child: Child, timeout: Duration) -> std::process::Output {
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > timeout {
            child.kill().ok();
            let out = child.wait_with_output().unwrap();
            panic!("rig run did not stop within {timeout:?}; stderr: {}", String::from_utf8_lossy(&out.stderr));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("summary JSON written")).unwrap()
}

fn stop_with(signal: i32, name: &str) {
    let dir = temp_dir(name);
    let cfg = config(&dir);
    let summary = dir.join("summary.json");
    let child = spawn(&cfg, &summary, &[]);
    std::thread::sleep(Duration::from_secs(2));
    // SAFETY: kill(2) on the child's pid, which is alive (it has not been waited for).
    assert_eq!(unsafe { libc::kill(child.id() as i32, signal) }, 0);
    let out = wait(child, Duration::from_secs(10));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stdout: {stdout}\nstderr: {stderr}");
    assert!(stdout.contains(&format!("stopped by signal {signal}")), "{stdout}");
    assert!(stdout.contains("latency") && stdout.contains("MCAP"), "{stdout}");
    let v = json(&summary);
    assert_eq!(v["stopped_by"], format!("signal {signal}"));
    assert_eq!(v["exit_code"], 0);
    assert_eq!(v["last_command_a"], 0.123, "the fail-safe current is the last command");
    assert_eq!(v["fail_safe_a"], 0.123);
    assert_eq!(v["final_write_ok"], true);
    assert_eq!(v["events"]["stopping"], 1);
    assert_eq!(v["events"]["started"], 1);
    let cycles = v["cycles"].as_u64().unwrap();
    assert!(cycles > 2000, "about 2 s at 2 kHz ran: {cycles}");
    assert_eq!(cycles + v["missed_deadlines"].as_u64().unwrap(), v["deadlines"].as_u64().unwrap());
    // The estimator settled (0.75 s of fail-safe) and the law then ran.
    let settling = v["fail_safe_time_s"]["estimator-settling"].as_f64().unwrap();
    assert!((0.745..1.0).contains(&settling), "{settling}");
    assert!(v["law_time_s"]["passive"].as_f64().unwrap() > 1.5);
    let mcap = PathBuf::from(v["log"]["mcap"].as_str().expect("an MCAP file is named"));
    assert!(mcap.starts_with(dir.join("logs")) && mcap.extension().unwrap() == "mcap", "{mcap:?}");
    assert!(std::fs::metadata(&mcap).unwrap().len() > 1000, "the MCAP file has content");
    println!("{stdout}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigterm_stops_cleanly_with_the_fail_safe_written_last() {
    stop_with(libc::SIGTERM, "sigterm");
}

#[test]
fn sigint_stops_cleanly_too() {
    stop_with(libc::SIGINT, "sigint");
}

#[test]
fn the_default_config_runs_for_its_duration_and_stops_by_itself() {
    let dir = temp_dir("duration");
    let default = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/default.toml")).unwrap();
    assert!(default.contains("dir = \"out/logs\""));
    let text = default.replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()));
    let cfg = dir.join("default.toml");
    std::fs::write(&cfg, text).unwrap();
    let summary = dir.join("summary.json");
    let out = wait(spawn(&cfg, &summary, &["--duration", "2"]), Duration::from_secs(15));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let v = json(&summary);
    assert_eq!(v["stopped_by"], "duration");
    // 2 s at 2 kHz: the loop stops at the first cycle boundary at or after deadline 4000 (a late last
    // cycle may have skipped a few past it), and simulated time stays on the grid whatever was missed.
    let deadlines = v["deadlines"].as_u64().unwrap();
    assert!((4000..4100).contains(&deadlines), "{deadlines}");
    assert_eq!(v["simulated_s"].as_f64().unwrap(), deadlines as f64 * 0.0005);
    assert_eq!(v["law"], "nrs");
    assert_eq!(v["backend"], "sim");
    assert_eq!(v["last_command_a"], 0.0);
    let real = v["real_s"].as_f64().unwrap();
    assert!((1.99..2.5).contains(&real), "real time {real}");
    let mcap = PathBuf::from(v["log"]["mcap"].as_str().unwrap());
    assert!(mcap.exists(), "{mcap:?}");
    assert!(v["log"]["messages_written"].as_u64().unwrap() > 4000);
    std::fs::remove_dir_all(&dir).ok();
}

//! `rig run` as a plain user: real-time scheduling and memory locking are refused, the daemon says so
//! in exactly one line and runs best-effort (exit 0, an MCAP file written), or stops with exit 4 before
//! writing anything when `rt.on_refused = "fail"`.
//!
//! As root the run drops to `nobody` with setpriv (or runuser); without either tool, or as a user that
//! does hold CAP_SYS_NICE, the test says so in one line and checks nothing.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn have(tool: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {tool}")]).output().is_ok_and(|o| o.status.success())
}

/// A command that runs `rig` without privileges, or None (with the reason printed).
fn unprivileged() -> Option<Command> {
    let rig = env!("CARGO_BIN_EXE_rig");
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let caps = status
            .lines()
            .find_map(|l| l.strip_prefix("CapEff:"))
            .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
            .unwrap_or(0);
        if caps & (1 << 23) != 0 {
            println!("skipped: this user holds CAP_SYS_NICE, so nothing would be refused");
            return None;
        }
        return Some(Command::new(rig));
    }
    if have("setpriv") {
        let mut c = Command::new("setpriv");
        c.args(["--reuid=nobody", "--regid=nogroup", "--clear-groups", "--inh-caps=-all", rig]);
        return Some(c);
    }
    if have("runuser") {
        let mut c = Command::new("runuser");
        c.args(["-u", "nobody", "--", rig]);
        return Some(c);
    }
    println!("skipped: running as root and neither setpriv nor runuser is installed to drop to nobody");
    None
}

/// A directory anyone can write, with a config for a 2 s run on the default config's sim.
fn setup(name: &str, on_refused: &str) -> (PathBuf, PathBuf) {
    let dir = std::env::temp_dir().join(format!("rig-nonroot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o777)).unwrap();
    let default = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/default.toml")).unwrap();
    let text = default
        .replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()))
        .replace("on_refused = \"best-effort\"", &format!("on_refused = \"{on_refused}\""));
    let cfg = dir.join("rig.toml");
    std::fs::write(&cfg, text).unwrap();
    std::fs::set_permissions(&cfg, std::fs::Permissions::from_mode(0o644)).unwrap();
    (dir, cfg)
}

fn run(mut cmd: Command, dir: &Path, cfg: &Path) -> Output {
    cmd.current_dir(dir)
        .args(["run", "--config", cfg.to_str().unwrap(), "--duration", "2"])
        .args(["--summary-json", dir.join("summary.json").to_str().unwrap()])
        .output()
        .expect("run rig unprivileged")
}

fn refusal_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.contains("refused")).collect()
}

#[test]
fn a_plain_user_runs_best_effort_with_one_warning_line() {
    let Some(cmd) = unprivileged() else { return };
    let (dir, cfg) = setup("best-effort", "best-effort");
    let o = run(cmd, &dir, &cfg);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "stderr: {stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "exactly one line on stderr: {stderr}");
    let line = lines[0];
    println!("{line}");
    assert!(line.starts_with("rig: real-time scheduling refused (EPERM: needs CAP_SYS_NICE or RLIMIT_RTPRIO >= 80"));
    assert!(line.ends_with("running best-effort as rt.on_refused = \"best-effort\" says"), "{line}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(v["realtime"]["sched_fifo"], false);
    assert_eq!(v["stopped_by"], "duration");
    let deadlines = v["deadlines"].as_u64().unwrap();
    assert!((4000..4200).contains(&deadlines), "2 s at 2 kHz: {deadlines}");
    let mcap = PathBuf::from(v["log"]["mcap"].as_str().unwrap());
    assert!(mcap.exists() && mcap.starts_with(dir.join("logs")), "{mcap:?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn on_refused_fail_stops_with_exit_4_before_anything_is_written() {
    let Some(cmd) = unprivileged() else { return };
    let (dir, cfg) = setup("fail", "fail");
    let o = run(cmd, &dir, &cfg);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(4), "stderr: {stderr}");
    let lines = refusal_lines(&stderr);
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].ends_with("stopping as rt.on_refused = \"fail\" says"), "{stderr}");
    assert!(o.stdout.is_empty(), "no summary: the loop never ran");
    assert!(!dir.join("logs").exists(), "no log is started when the run is refused");
    std::fs::remove_dir_all(&dir).ok();
}

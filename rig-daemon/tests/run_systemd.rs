//! The service files in systemd/: `systemd-analyze verify` accepts the unit (with ExecStart pointed at
//! the built binary, since verify checks that it exists), sysusers and tmpfiles create the user and the
//! directories in a scratch root, and the unit says what docs/deploy.md promises.
//!
//! Without systemd-analyze the test installs the `systemd` package when it runs as root with apt-get,
//! and otherwise says so in one line and checks only the text of the unit.

use std::path::{Path, PathBuf};
use std::process::Command;

use rig_daemon::rt::daemon::exit;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn have(tool: &str) -> bool {
    Command::new("sh").args(["-c", &format!("command -v {tool}")]).output().is_ok_and(|o| o.status.success())
}

fn ensure_systemd_tools() -> bool {
    if have("systemd-analyze") {
        return true;
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 && have("apt-get") {
        println!("systemd-analyze missing: installing the systemd package");
        let _ = Command::new("apt-get")
            .args(["install", "-y", "-q", "--no-install-recommends", "systemd"])
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status();
    }
    have("systemd-analyze")
}

fn unit() -> String {
    std::fs::read_to_string(repo().join("systemd/rig.service")).unwrap()
}

fn directive<'a>(unit: &'a str, key: &str) -> Vec<&'a str> {
    unit.lines().filter_map(|l| l.strip_prefix(&format!("{key}="))).collect()
}

#[test]
fn the_unit_says_what_deploy_md_promises() {
    let u = unit();
    let one = |k: &str| -> String {
        let v = directive(&u, k);
        assert_eq!(v.len(), 1, "{k} once: {v:?}");
        v[0].to_string()
    };
    assert_eq!(one("Type"), "notify");
    assert!(one("WatchdogSec").ends_with('s'));
    assert_eq!(one("ExecStart"), "/usr/local/bin/rig run --config /etc/rig/rig.toml");
    assert_eq!(one("User"), "rig");
    assert_eq!(one("AmbientCapabilities"), "CAP_SYS_NICE CAP_IPC_LOCK");
    assert_eq!(one("CapabilityBoundingSet"), "CAP_SYS_NICE CAP_IPC_LOCK");
    assert_eq!(one("LimitMEMLOCK"), "infinity");
    assert_eq!(one("ProtectSystem"), "strict");
    assert_eq!(one("Restart"), "on-failure");
    assert!(!one("CPUAffinity").is_empty());
    let rtprio: i64 = one("LimitRTPRIO").parse().unwrap();
    let prevent: Vec<i32> = one("RestartPreventExitStatus").split(' ').map(|s| s.parse().unwrap()).collect();
    assert_eq!(prevent, vec![exit::CONFIG, exit::OVERRUN_STOP, exit::RT_REFUSED]);
    // The shipped rig-PC config fits the unit: its log dir is writable, its priority allowed.
    let cfg = rig_daemon::config::DaemonConfig::load(&repo().join("config/rig-pc.toml")).unwrap();
    let rw = one("ReadWritePaths");
    assert!(rw.split(' ').any(|p| Path::new(p) == cfg.log.dir), "{rw} vs {:?}", cfg.log.dir);
    assert!(cfg.rt.priority <= rtprio);
    if rig_daemon::config::allowed_cpus().contains(&cfg.rt.cpu.unwrap_or(0)) {
        cfg.validate().unwrap();
    } else {
        println!("config/rig-pc.toml pins CPU {:?}, which this machine does not have: not built", cfg.rt.cpu);
    }
}

#[test]
fn systemd_analyze_verify_accepts_the_unit() {
    if !ensure_systemd_tools() {
        println!("skipped: systemd-analyze is not installed (package systemd) and cannot be installed here");
        return;
    }
    let dir = std::env::temp_dir().join(format!("rig-systemd-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = repo().join("config/default.toml");
    let text = unit()
        .replace("/usr/local/bin/rig", env!("CARGO_BIN_EXE_rig"))
        .replace("/etc/rig/rig.toml", config.to_str().unwrap());
    let path = dir.join("rig.service");
    std::fs::write(&path, text).unwrap();
    let o = Command::new("systemd-analyze").arg("verify").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    let about_unit: Vec<&str> = stderr.lines().filter(|l| l.contains("rig.service")).collect();
    assert!(o.status.success(), "systemd-analyze verify failed: {stderr}");
    assert!(about_unit.is_empty(), "systemd-analyze verify warned about the unit: {about_unit:#?}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sysusers_and_tmpfiles_create_the_user_and_directories() {
    if !ensure_systemd_tools() || !have("systemd-sysusers") || !have("systemd-tmpfiles") {
        println!("skipped: systemd-sysusers / systemd-tmpfiles are not installed");
        return;
    }
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        println!("skipped: systemd-tmpfiles --root needs root to chown");
        return;
    }
    let root = std::env::temp_dir().join(format!("rig-sysroot-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("etc")).unwrap();
    let root_arg = format!("--root={}", root.display());
    let o = Command::new("systemd-sysusers").arg(&root_arg).arg(repo().join("systemd/rig.sysusers")).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let passwd = std::fs::read_to_string(root.join("etc/passwd")).unwrap();
    assert!(passwd.lines().any(|l| l.starts_with("rig:") && l.ends_with(":/usr/sbin/nologin")), "{passwd}");
    let o = Command::new("systemd-tmpfiles")
        .arg(&root_arg)
        .arg("--create")
        .arg(repo().join("systemd/rig.tmpfiles"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for d in ["var/log/rig", "run/rig"] {
        assert!(root.join(d).is_dir(), "{d} created");
    }
    std::fs::remove_dir_all(&root).ok();
}

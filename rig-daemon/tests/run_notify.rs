//! The sd_notify protocol as systemd sees it (Type=notify, WatchdogSec): READY=1 once the loop runs,
//! WATCHDOG=1 only while cycles advance (a stalled loop stops feeding it), STOPPING=1 on stop. The test
//! plays systemd: a datagram socket in NOTIFY_SOCKET, WATCHDOG_USEC and WATCHDOG_PID in the environment.

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn ready_watchdog_while_healthy_and_stopping() {
    let dir = std::env::temp_dir().join(format!("rig-notify-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let sock_path = dir.join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    // 2 kHz; cycle 2000 (1 s in) stalls for 1 s, during which no cycle completes.
    let cfg = dir.join("rig.toml");
    std::fs::write(
        &cfg,
        format!(
            "[rt]\nduration_s = 3\n[log]\ndir = \"{}\"\n[test]\nstalls = [{{ at_cycle = 2000, periods = 2000 }}]\n",
            dir.join("logs").display()
        ),
    )
    .unwrap();
    let start = Instant::now();
    // WATCHDOG_PID must be the daemon's own pid: the shell execs rig, keeping its pid.
    let mut child = Command::new("sh")
        .args(["-c", "WATCHDOG_PID=$$ exec \"$0\" \"$@\"", env!("CARGO_BIN_EXE_rig")])
        .args(["run", "--config", cfg.to_str().unwrap()])
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "200000")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut got: Vec<(f64, String)> = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        if let Ok(n) = sock.recv(&mut buf) {
            for line in String::from_utf8_lossy(&buf[..n]).lines() {
                got.push((start.elapsed().as_secs_f64(), line.to_string()));
            }
        }
        if child.try_wait().unwrap().is_some() {
            while let Ok(n) = sock.recv(&mut buf) {
                for line in String::from_utf8_lossy(&buf[..n]).lines() {
                    got.push((start.elapsed().as_secs_f64(), line.to_string()));
                }
            }
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "rig did not stop");
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}");
    let times = |what: &str| -> Vec<f64> { got.iter().filter(|(_, l)| l == what).map(|(t, _)| *t).collect() };
    let ready = times("READY=1");
    let pings = times("WATCHDOG=1");
    let stopping = times("STOPPING=1");
    assert_eq!(ready.len(), 1, "{got:?}");
    assert!(!stopping.is_empty(), "{got:?}");
    assert!(pings.len() >= 8, "about every 100 ms while healthy: {got:?}");
    assert!(pings[0] > ready[0] && *pings.last().unwrap() < stopping[0], "{got:?}");
    assert!(got.iter().any(|(_, l)| l.starts_with("STATUS=cycle ")), "{got:?}");
    // The 1 s stall: no ping for most of it.
    let gap = pings.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max);
    assert!(gap > 0.7, "the watchdog was fed while the loop was stalled (longest gap {gap} s): {got:?}");
    let normal = pings.windows(2).filter(|w| w[1] - w[0] < 0.3).count();
    assert!(normal >= 6, "fed regularly otherwise: {got:?}");
    std::fs::remove_dir_all(&dir).ok();
}

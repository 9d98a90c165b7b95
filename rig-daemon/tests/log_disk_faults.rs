//! The logger against a slow disk and a deleted log directory (the rows of docs/faults.md after the
//! full disk of log_write_errors.rs): the push side never blocks, every record is in a file or
//! counted as dropped or lost, and logging resumes by itself.

use std::path::Path;
use std::process::Command;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rig_daemon::events::LogMsg;
use rig_daemon::log::{read_states, synthetic, DiskFault, LogConfig, Logger, RunInfo};

#[test]
fn a_slow_disk_drops_counted_records_and_never_blocks_the_pusher() {
    let dir = synthetic::scratch_dir("slow-disk");
    // A small channel, so that a stalled writer fills it within the slow phase.
    let cfg = LogConfig { dir: dir.clone(), flush_interval_ms: 100, channel_capacity: 512, ..LogConfig::default() };
    let fault = Arc::new(DiskFault::default());
    let info =
        RunInfo { config_toml: "# test\n".into(), period_ns: 500_000, backend: "sim".into(), ..Default::default() };
    let (logger, sink) = Logger::start_with_fault(&cfg, info, Some(fault.clone())).unwrap();
    // 2 kHz for 3 s: 1 s normal, 1 s on a disk that takes 0.4 s per write, 1 s normal again.
    let t0 = Instant::now();
    let (mut refused, mut slow_push_ns) = (0u64, Vec::new());
    let cycles = 6000u64;
    for k in 0..cycles {
        let due = t0 + Duration::from_micros(500 * k);
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
        match k {
            2000 => fault.write_delay_us.store(400_000, Ordering::Relaxed),
            4000 => fault.write_delay_us.store(0, Ordering::Relaxed),
            _ => {}
        }
        let t = Instant::now();
        if !sink.push(LogMsg::Cycle(synthetic::record(k), synthetic::timing(k, 1_000))) {
            refused += 1;
        }
        if (2000..4000).contains(&k) {
            slow_push_ns.push(t.elapsed().as_nanos() as u64);
        }
    }
    let stats = logger.finish();
    slow_push_ns.sort_unstable();
    let n = slow_push_ns.len();
    let (p99, max) = (slow_push_ns[n * 99 / 100], slow_push_ns[n - 1]);
    println!(
        "slow disk: {refused} of {cycles} records refused (channel full); push p99 {:.1} us, max {:.1} us; {:?}",
        p99 as f64 / 1e3,
        max as f64 / 1e3,
        stats
    );
    assert!(refused > 100, "the stalled writer filled the channel: {refused} refused");
    assert_eq!(stats.dropped, refused, "every refused push is counted");
    assert_eq!((stats.write_errors, stats.lost_after_error), (0, 0), "slow is not failed");
    // A blocked push would have waited for the 0.4 s writes.
    assert!(max < 100_000_000, "a push took {max} ns");

    assert_eq!(stats.files.len(), 1);
    let log = read_states(&stats.files[0]).unwrap();
    assert!(!log.truncated, "closed cleanly after the disk recovered");
    assert_eq!(log.records.len() as u64 + stats.dropped, cycles, "every record is in the file or counted");
    // In order, with gaps only where records were dropped, and the last second all there.
    assert!(log.records.windows(2).all(|w| w[0].cycle < w[1].cycle));
    let tail = log.records.iter().filter(|r| r.cycle >= 5000).count();
    assert_eq!(tail, 1000, "logging kept up again once the disk did");
    let drops: u64 =
        log.events.iter().filter_map(|e| e.text.strip_prefix("dropped ")?.split(' ').next()?.parse::<u64>().ok()).sum();
    assert_eq!(drops, refused, "the drops are reported in the file: {:?}", log.events);
}

#[test]
fn a_deleted_log_directory_is_recreated_and_the_loss_reported() {
    let dir = synthetic::scratch_dir("rm-logdir");
    let logs = dir.join("logs");
    let text = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/default.toml")).unwrap();
    let text = text
        .replace("dir = \"out/logs\"", &format!("dir = \"{}\"", logs.display()))
        .replace("duration_s = 30.0\nstack", "duration_s = 4.0\nstack");
    assert!(text.contains("duration_s = 4.0"), "config/default.toml changed");
    let cfg = dir.join("rig.toml");
    std::fs::write(&cfg, text).unwrap();
    let summary = dir.join("summary.json");
    let child = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "--config", cfg.to_str().unwrap(), "--summary-json", summary.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while std::fs::read_dir(&logs).map_or(0, |d| d.count()) == 0 {
        assert!(t0.elapsed() < Duration::from_secs(20), "no log file");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(1500));
    std::fs::remove_dir_all(&logs).unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("was deleted while being written"), "one line says so: {stderr}");

    let files: Vec<_> = std::fs::read_dir(&logs).expect("the directory is back").map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let log = read_states(&files[0]).unwrap();
    assert!(!log.truncated);
    let first = log.records[0].cycle;
    assert!(first > 2000, "the new file starts after the deletion (cycle {first})");
    // From there on every executed cycle is in it (gaps only where a deadline was skipped).
    assert_eq!(log.records.len(), log.timings.len());
    // A cycle's `missed` counts the deadlines its own overrun skipped: the gap after it.
    let t = &log.timings;
    for i in 1..t.len() - 1 {
        assert_eq!(t[i + 1].cycle - t[i].cycle - 1, t[i].missed - t[i - 1].missed, "a gap at cycle {}", t[i].cycle);
    }
    let note = log.events.iter().find(|e| e.text.starts_with("log write error: lost ")).expect("the loss is reported");
    println!("{}", note.text);
    assert!(note.text.contains("was deleted"), "{}", note.text);
    let lost: u64 = note.text["log write error: lost ".len()..].split(' ').next().unwrap().parse().unwrap();
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["log"]["write_errors"].as_u64(), Some(1), "{}", s["log"]);
    assert_eq!(s["log"]["lost_after_error"].as_u64(), Some(lost), "{}", s["log"]);
    // Every cycle before the new file's first record went with the deleted one (the loop never
    // waited): the cycles executed before it are the deadlines less those skipped by overruns.
    let skipped_before = t[0].missed - (t[1].cycle - t[0].cycle - 1);
    assert!(lost >= first - skipped_before, "{lost} messages lost, new file from cycle {first}");
}

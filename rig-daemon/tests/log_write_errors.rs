//! Write errors (a full disk): the push side never blocks, the logger counts what it loses, never
//! panics, retries a new file every 2 s, and once space is back says in the new file how much was lost.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rig_daemon::events::LogMsg;
use rig_daemon::log::{read_states, synthetic, DiskFault, LogConfig, LogStats, Logger, RunInfo};

fn info() -> RunInfo {
    RunInfo {
        config_toml: "# test\n".into(),
        period_ns: synthetic::PERIOD_NS,
        backend: "sim".into(),
        started_unix_ns: 0,
        ..Default::default()
    }
}

/// How the disk gets full and free again.
trait Disk {
    fn fill(&mut self);
    /// Called once the logger has seen the error: take back whatever it freed by cutting its file.
    fn refill(&mut self) {}
    fn free(&mut self);
}

struct Outcome {
    stats: LogStats,
    pushed: u64,
    /// Push durations while the disk was full, ns, sorted.
    full_push_ns: Vec<u64>,
}

/// Push records at 1 kHz: 0.3 s with space, full until the logger has failed and retried once (about
/// 2.5 s), then free until it resumes in a new file, then 0.3 s more.
fn scenario(cfg: &LogConfig, fault: Option<Arc<DiskFault>>, disk: &mut dyn Disk) -> Outcome {
    let (logger, sink) = Logger::start_with_fault(cfg, info(), fault).unwrap();
    let t0 = Instant::now();
    let mut k = 0u64;
    let mut full_push_ns = Vec::new();
    let mut push_for = |logger: &Logger, until: &mut dyn FnMut(&LogStats) -> bool, timed: bool| {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let due = t0 + Duration::from_millis(k);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            for _ in 0..5 {
                let msg = LogMsg::Cycle(synthetic::record(k), synthetic::timing(k, 1_000));
                let t = Instant::now();
                assert!(sink.push(msg), "channel full at cycle {k}");
                if timed {
                    full_push_ns.push(t.elapsed().as_nanos() as u64);
                }
                k += 1;
            }
            if until(&logger.stats()) {
                break;
            }
            assert!(Instant::now() < deadline, "timed out: {:?}", logger.stats());
        }
    };
    let elapsed = |d: u64| {
        let end = Instant::now() + Duration::from_millis(d);
        move |_: &LogStats| Instant::now() >= end
    };
    push_for(&logger, &mut elapsed(300), false);
    disk.fill();
    push_for(&logger, &mut |s| s.write_errors >= 1, true);
    disk.refill();
    // Long enough for at least one retry, which must fail (the disk is still full).
    push_for(&logger, &mut |s| s.write_errors >= 2, true);
    push_for(&logger, &mut elapsed(300), true);
    assert_eq!(logger.stats().files.len(), 1, "a file was opened on a full disk");
    disk.free();
    push_for(&logger, &mut |s| s.files.len() >= 2, false);
    push_for(&logger, &mut elapsed(300), false);
    let stats = logger.finish();
    full_push_ns.sort_unstable();
    Outcome { stats, pushed: k, full_push_ns }
}

fn check(o: &Outcome) {
    let s = &o.stats;
    assert!(s.write_errors >= 2, "{s:?}");
    assert!(s.lost_after_error > 0, "{s:?}");
    assert_eq!(s.files.len(), 2, "{s:?}");
    assert_eq!(s.dropped, 0);
    // Pushing stayed a matter of microseconds while the disk was full (a blocked push would take as long
    // as the logger's 2 s retry).
    let n = o.full_push_ns.len();
    assert!(n > 1000, "{n} pushes timed");
    let (p99, max) = (o.full_push_ns[n * 99 / 100], o.full_push_ns[n - 1]);
    println!(
        "push while the disk was full: p99 {:.1} us, max {:.1} us ({n} pushes)",
        p99 as f64 / 1e3,
        max as f64 / 1e3
    );
    // Gross bounds (a shared machine): a blocked push would take the logger's 2 s retry.
    assert!(p99 < 1_000_000, "p99 push {p99} ns");
    assert!(max < 100_000_000, "a push took {max} ns");

    let first = read_states(&s.files[0]).unwrap();
    assert!(first.truncated, "the failed file cannot have a summary");
    let second = read_states(&s.files[1]).unwrap();
    assert!(!second.truncated && second.summary.is_some());
    for (i, r) in first.records.iter().enumerate() {
        assert_eq!(r.cycle, i as u64, "the failed file is readable up to its last flush");
    }
    let resumed = second.records[0].cycle;
    for (i, r) in second.records.iter().enumerate() {
        assert_eq!(r.cycle, resumed + i as u64);
    }
    // Every record is on disk or counted as lost, exactly once.
    let on_disk = (first.records.len() + second.records.len()) as u64;
    assert_eq!(on_disk + s.lost_after_error, o.pushed, "{s:?}");
    assert_eq!(resumed, first.records.len() as u64 + s.lost_after_error);
    let resumed_lost_from = first.records.len();
    let note = format!("log write error: lost {} messages (cycles {resumed_lost_from}..=", s.lost_after_error);
    let event = second.events.iter().find(|e| e.text.starts_with(&note));
    assert!(event.is_some(), "no {note:?} in {:?}", second.events);
    let text = &event.unwrap().text;
    assert!(text.contains(&*s.files[0].file_name().unwrap().to_string_lossy()), "{text}");
    println!("{text}");
    assert!(second.config.is_some(), "the new file has its config metadata");
}

struct Injected(Arc<DiskFault>);

impl Disk for Injected {
    fn fill(&mut self) {
        self.0.full.store(true, Ordering::Relaxed);
    }
    fn free(&mut self) {
        self.0.full.store(false, Ordering::Relaxed);
    }
}

#[test]
fn injected_write_failure_is_survived_and_reported() {
    let dir = synthetic::scratch_dir("inject");
    let flag = Arc::new(DiskFault::default());
    let cfg = LogConfig { dir: dir.clone(), flush_interval_ms: 100, ..LogConfig::default() };
    let outcome = scenario(&cfg, Some(flag.clone()), &mut Injected(flag));
    check(&outcome);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A tmpfs of 256 KiB filled by a filler file.
struct Tmpfs {
    mnt: PathBuf,
    filler: PathBuf,
}

impl Tmpfs {
    fn fill_up(&self) {
        let mut f = OpenOptions::new().create(true).append(true).open(&self.filler).unwrap();
        let block = [0xa5u8; 4096];
        while f.write_all(&block).is_ok() {}
        while f.write_all(&block[..1]).is_ok() {}
        let _ = f.sync_all();
    }
}

impl Disk for Tmpfs {
    fn fill(&mut self) {
        self.fill_up();
    }
    fn refill(&mut self) {
        self.fill_up();
    }
    fn free(&mut self) {
        std::fs::remove_file(&self.filler).unwrap();
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.mnt).status();
    }
}

fn mount_tmpfs(dir: &Path) -> Option<Tmpfs> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return None;
    }
    let mnt = dir.join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let ok = Command::new("mount").args(["-t", "tmpfs", "-o", "size=256k", "tmpfs"]).arg(&mnt).status();
    if !ok.is_ok_and(|s| s.success()) {
        return None;
    }
    Some(Tmpfs { filler: mnt.join("filler"), mnt })
}

#[test]
fn full_tmpfs_is_survived_and_reported() {
    let dir = synthetic::scratch_dir("tmpfs");
    let Some(mut disk) = mount_tmpfs(&dir) else {
        println!("skipped: needs root for tmpfs");
        return;
    };
    let logs = disk.mnt.join("logs");
    let cfg = LogConfig { dir: logs, flush_interval_ms: 100, ..LogConfig::default() };
    let outcome = scenario(&cfg, None, &mut disk);
    check(&outcome);
    drop(disk);
    let _ = std::fs::remove_dir_all(&dir);
}

//! Records, timings, events and law changes go through the logger and come back from `read_states`
//! unchanged; rotation by size and by time makes several complete files and never overwrites one.

use std::path::{Path, PathBuf};
use std::time::Duration;

use controllers::LawKind;
use rig_daemon::events::{Event, EventKind, Level, LogMsg};
use rig_daemon::log::{naming, read_states, synthetic, LogConfig, Logger, ReadLog, RunInfo};
use rig_daemon::record::Record;
use rig_daemon::safety::{FailCause, SafetyEvent};

/// 2023-11-14T22:13:20Z.
const STARTED: u64 = 1_700_000_000_000_000_000;

fn info() -> RunInfo {
    RunInfo {
        config_toml: "[log]\ndir = \"x\"\n# a comment with \"quotes\" and unicode: ζ\n".into(),
        period_ns: synthetic::PERIOD_NS,
        backend: "sim".into(),
        started_unix_ns: STARTED,
        ..Default::default()
    }
}

fn cfg(dir: &Path) -> LogConfig {
    LogConfig { dir: dir.to_path_buf(), ..LogConfig::default() }
}

/// Records compare by their Debug text, so NaN forces compare equal to NaN.
fn same(a: &Record, b: &Record) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

const NRS: LawKind = LawKind::Nrs { beta: 0.0, gamma: 0.7 };
const SKY: LawKind = LawKind::Skyhook { beta: 0.1 };

/// The messages of a run of `n` cycles: the law at start, a law change at n/2, fail-safe and overrun
/// events; returns them with the event texts expected back.
fn run(n: u64) -> (Vec<LogMsg>, Vec<(u64, Level, String)>) {
    let mut msgs = vec![LogMsg::Params { cycle: 0, t_ns: 0, law: NRS }];
    let mut texts = Vec::new();
    let mut event = |msgs: &mut Vec<LogMsg>, k: u64, kind: EventKind, text: &str| {
        msgs.push(LogMsg::Event(Event { cycle: k, t_ns: synthetic::record(k).t_ns, kind }));
        texts.push((k, kind.level(), text.to_string()));
    };
    for k in 0..n {
        msgs.push(LogMsg::Cycle(synthetic::record(k), synthetic::timing(k, 5_000_000_000)));
        if k == 10 {
            event(&mut msgs, k, EventKind::Started { realtime: true }, "started with real-time scheduling");
        }
        if k % 997 == 3 {
            event(&mut msgs, k, EventKind::Safety(SafetyEvent::Enter(FailCause::BadSample)), "fail-safe: bad-sample");
        }
        if k % 997 == 9 {
            event(
                &mut msgs,
                k,
                EventKind::Overrun { missed: 3, exec_ns: 812_000 },
                "overrun: 3 deadlines missed (exec 812 us)",
            );
        }
        if k == n / 2 {
            event(&mut msgs, k, EventKind::LawChanged(SKY), "law changed: skyhook beta=0.1");
            msgs.push(LogMsg::Params { cycle: k, t_ns: synthetic::record(k).t_ns, law: SKY });
        }
    }
    (msgs, texts)
}

fn check_records(log: &ReadLog, from: u64, to: u64) {
    assert_eq!(log.records.len() as u64, to - from, "{}: records", log.path.display());
    for (i, r) in log.records.iter().enumerate() {
        let want = synthetic::record(from + i as u64);
        assert!(same(r, &want), "{}: record {i} differs:\n{r:?}\n{want:?}", log.path.display());
    }
    for w in log.records.windows(2) {
        assert_eq!(w[1].cycle, w[0].cycle + 1, "sequences not contiguous");
        assert!(w[1].t_ns > w[0].t_ns, "timestamps not increasing");
    }
    for (i, t) in log.timings.iter().enumerate() {
        assert_eq!(*t, synthetic::timing(from + i as u64, 5_000_000_000));
    }
    assert_eq!(log.timings.len(), log.records.len());
}

#[test]
fn every_field_comes_back_and_no_file_is_overwritten() {
    let dir = synthetic::scratch_dir("roundtrip");
    // The name the logger would pick first is taken: it must move on, not overwrite.
    let taken = naming::file_path(&dir, "rig", STARTED, 0);
    assert!(taken.ends_with("rig-20231114T221320Z-000.mcap"), "{}", taken.display());
    std::fs::write(&taken, "somebody else's file").unwrap();

    let n = 20_000;
    let (msgs, texts) = run(n);
    let (logger, sink) = Logger::start(&cfg(&dir), info()).unwrap();
    for m in msgs {
        assert!(sink.push(m), "channel of 65536 overflowed with {n} records");
    }
    let stats = logger.finish();
    assert_eq!(std::fs::read_to_string(&taken).unwrap(), "somebody else's file");
    assert_eq!(stats.files, vec![naming::file_path(&dir, "rig", STARTED, 1)]);
    assert_eq!((stats.dropped, stats.write_errors, stats.lost_after_error, stats.rotations), (0, 0, 0, 0));
    let mcap_messages = 2 * n + texts.len() as u64 + 2;
    assert_eq!(stats.messages_written, mcap_messages);
    assert_eq!(stats.bytes_written, std::fs::metadata(&stats.files[0]).unwrap().len());
    assert_eq!(stats.latency.as_ref().map(|h| h.count()), Some(n));
    assert_eq!(stats.exec.as_ref().map(|h| h.count()), Some(n));

    let log = read_states(&stats.files[0]).unwrap();
    assert!(!log.truncated, "{:?}", log.truncation);
    check_records(&log, 0, n);
    let got: Vec<_> = log.events.iter().map(|e| (e.cycle, e.level, e.text.clone())).collect();
    assert_eq!(got, texts);
    for e in &log.events {
        assert_eq!(e.t_ns, synthetic::record(e.cycle).t_ns);
    }
    let params: Vec<_> = log.params.iter().map(|p| (p.cycle, p.law)).collect();
    assert_eq!(params, vec![(0, NRS), (n / 2, SKY)]);
    assert_eq!(log.config.as_ref(), Some(&info()));
    let config = log.metadata("config").unwrap();
    assert_eq!(config["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(config["period_ns"], "500000");
    assert_eq!(config["backend"], "sim");
    let summary = log.summary.as_ref().expect("a cleanly closed file has a summary");
    assert_eq!(summary.message_count, mcap_messages);
    assert_eq!(summary.per_topic["/rig/state"], n);
    assert_eq!(summary.per_topic["/rig/timing"], n);
    assert!(summary.chunk_count >= 2, "{} chunks", summary.chunk_count);
    let hist = log.metadata("timing_histograms").expect("histograms at close");
    assert_eq!(hist["latency_ns.count"], n.to_string());
    assert_eq!(hist["latency_ns.below_zero"], n.div_ceil(1009).to_string());
    let total: u64 =
        hist.iter().filter(|(k, _)| k.starts_with("exec_ns/")).map(|(_, v)| v.parse::<u64>().unwrap()).sum();
    assert_eq!(total, n);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Files of a rotated run, each complete, together holding every record once.
fn check_rotated(files: &[PathBuf], n: u64) {
    let mut next = 0;
    for (i, f) in files.iter().enumerate() {
        let log = read_states(f).unwrap();
        assert!(!log.truncated, "{}: {:?}", f.display(), log.truncation);
        assert!(log.summary.is_some(), "{}: no summary", f.display());
        assert_eq!(log.config.as_ref(), Some(&info()), "{}: config metadata", f.display());
        assert!(log.metadata("timing_histograms").is_some());
        let first = log.records.first().map_or(next, |r| r.cycle);
        assert_eq!(first, next, "{}: starts at cycle {first}, expected {next}", f.display());
        check_records(&log, next, next + log.records.len() as u64);
        next += log.records.len() as u64;
        // Each file says which law is in force from its first message on.
        assert!(!log.params.is_empty(), "{}: no /rig/params", f.display());
        if i > 0 {
            let rotated = log.events.iter().filter(|e| e.text.starts_with("log rotated (")).count();
            assert_eq!(rotated, 1, "{}: rotation event {:?}", f.display(), log.events);
            let prev = files[i - 1].file_name().unwrap().to_string_lossy().into_owned();
            assert!(log.events[0].text.ends_with(&prev), "{:?}", log.events[0]);
        }
    }
    assert_eq!(next, n);
}

#[test]
fn rotation_by_size_makes_complete_files() {
    let dir = synthetic::scratch_dir("rotate-size");
    let cfg = LogConfig { rotate_bytes: 100_000, ..cfg(&dir) };
    let n = 60_000;
    let (logger, sink) = Logger::start(&cfg, info()).unwrap();
    for m in run(n).0 {
        while !sink.push(m) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let stats = logger.finish();
    let sizes: Vec<_> = stats.files.iter().map(|f| std::fs::metadata(f).unwrap().len()).collect();
    assert!(stats.files.len() >= 3, "{} files: {sizes:?} bytes", stats.files.len());
    assert_eq!(stats.rotations, stats.files.len() as u64 - 1);
    let mut names: Vec<_> = stats.files.iter().map(|f| f.file_name().unwrap().to_owned()).collect();
    names.dedup();
    assert_eq!(names.len(), stats.files.len(), "a name repeats: {names:?}");
    for f in &stats.files {
        let len = std::fs::metadata(f).unwrap().len();
        assert!(len < 2 * cfg.rotate_bytes, "{}: {len} bytes", f.display());
    }
    let on_disk = std::fs::read_dir(&dir).unwrap().count();
    assert_eq!(on_disk, stats.files.len());
    check_rotated(&stats.files, n);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn rotation_by_time() {
    let dir = synthetic::scratch_dir("rotate-time");
    let cfg = LogConfig { rotate_s: 0.3, flush_interval_ms: 50, ..cfg(&dir) };
    let n = 2_600;
    let (logger, sink) = Logger::start(&cfg, info()).unwrap();
    for (i, m) in run(n).0.into_iter().enumerate() {
        assert!(sink.push(m));
        if i % 20 == 19 {
            std::thread::sleep(Duration::from_millis(10)); // 2000 records/s: 1.3 s in all
        }
    }
    let stats = logger.finish();
    assert!((3..=7).contains(&stats.files.len()), "{} files for 1.3 s at 0.3 s each", stats.files.len());
    check_rotated(&stats.files, n);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn finish_drains_after_the_rt_side_stopped() {
    let dir = synthetic::scratch_dir("drain");
    let (logger, sink) = Logger::start(&cfg(&dir), info()).unwrap();
    let rt = std::thread::spawn(move || {
        for k in 0..5_000 {
            assert!(sink.push(LogMsg::Cycle(synthetic::record(k), synthetic::timing(k, 5_000_000_000))));
        }
        sink // the RT thread keeps its sink: the channel never disconnects
    });
    let sink = rt.join().unwrap();
    let stats = logger.finish();
    let log = read_states(&stats.files[0]).unwrap();
    check_records(&log, 0, 5_000);
    assert!(!log.truncated);
    // After finish the sink counts drops and never blocks.
    assert!(!sink.push(LogMsg::Cycle(synthetic::record(0), Default::default())));
    assert_eq!(sink.dropped(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn drops_are_counted_and_reported_in_the_log() {
    let dir = synthetic::scratch_dir("drops");
    let cfg = LogConfig { channel_capacity: 16, ..cfg(&dir) };
    let (logger, sink) = Logger::start(&cfg, info()).unwrap();
    let mut pushed = 0;
    for k in 0..50_000 {
        pushed += u64::from(sink.push(LogMsg::Cycle(synthetic::record(k), Default::default())));
    }
    let dropped = sink.dropped();
    assert!(dropped > 0, "a 16-message channel kept up with a tight loop");
    assert_eq!(pushed + dropped, 50_000);
    let stats = logger.finish();
    assert_eq!(stats.dropped, dropped);
    assert!(stats.latency.is_none(), "zero timing (lockstep) makes no histogram");
    let log = read_states(&stats.files[0]).unwrap();
    assert_eq!(log.records.len() as u64, pushed);
    let reported: u64 = log
        .events
        .iter()
        .filter_map(|e| e.text.strip_prefix("dropped ")?.strip_suffix(" records (channel full)")?.parse::<u64>().ok())
        .sum();
    assert_eq!(reported, dropped, "{:?}", log.events);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn disabled_sink_discards() {
    let sink = rig_daemon::log::LogSink::disabled();
    assert!(sink.push(LogMsg::Cycle(synthetic::record(0), Default::default())));
    assert_eq!(sink.dropped(), 0);
}

#[test]
fn bad_settings_and_unwritable_dirs_are_named() {
    let dir = synthetic::scratch_dir("bad-settings");
    let e = Logger::start(&LogConfig { zstd_level: 40, ..cfg(&dir) }, info()).err().unwrap().to_string();
    assert!(e.contains("zstd_level = 40") && e.contains("0..=22"), "{e}");
    let e = Logger::start(&LogConfig { channel_capacity: 0, ..cfg(&dir) }, info()).err().unwrap().to_string();
    assert!(e.contains("channel_capacity"), "{e}");
    let file = dir.join("a-file");
    std::fs::write(&file, "").unwrap();
    let e = Logger::start(&cfg(&file.join("sub")), info()).err().unwrap().to_string();
    assert!(e.contains("cannot create the log directory") && e.contains("a-file/sub"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

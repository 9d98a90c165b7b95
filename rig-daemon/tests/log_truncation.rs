//! Truncated logs (a killed daemon, a full disk, a copy cut short) read up to their last complete chunk,
//! with `truncated` set, never a panic; and a daemon killed with SIGKILL loses at most one flush interval.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use controllers::LawKind;
use rig_daemon::events::LogMsg;
use rig_daemon::log::{read_states, synthetic, LogConfig, LogError, Logger, RunInfo};

fn info() -> RunInfo {
    RunInfo {
        config_toml: "# test\n".into(),
        period_ns: synthetic::PERIOD_NS,
        backend: "sim".into(),
        started_unix_ns: 0,
        ..Default::default()
    }
}

/// A finished log of `n` cycles (chunks of 1 MiB uncompressed: about 4000 cycles each).
fn finished_log(dir: &Path, n: u64) -> PathBuf {
    let cfg = LogConfig { dir: dir.to_path_buf(), ..LogConfig::default() };
    let (logger, sink) = Logger::start(&cfg, info()).unwrap();
    sink.push(LogMsg::Params { cycle: 0, t_ns: 0, law: LawKind::Nrs { beta: 0.0, gamma: 0.7 } });
    for k in 0..n {
        while !sink.push(LogMsg::Cycle(synthetic::record(k), synthetic::timing(k, 1_000))) {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let stats = logger.finish();
    assert_eq!(stats.files.len(), 1);
    stats.files[0].clone()
}

/// (end offset, /rig/state messages) of every chunk of a finished file, from its summary.
fn chunks(bytes: &[u8]) -> Vec<(u64, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("finished file has a summary");
    let states = |c| {
        let msgs = summary.stream_chunk(bytes, c).unwrap();
        msgs.filter(|m| m.as_ref().unwrap().channel.topic == "/rig/state").count()
    };
    summary.chunk_indexes.iter().map(|c| (c.chunk_start_offset + c.chunk_length, states(c))).collect()
}

#[test]
fn truncated_anywhere_reads_up_to_the_last_complete_chunk() {
    let dir = synthetic::scratch_dir("truncate");
    let path = finished_log(&dir, 30_000);
    let bytes = std::fs::read(&path).unwrap();
    let full = read_states(&path).unwrap();
    assert!(!full.truncated && full.records.len() == 30_000);
    let chunks = chunks(&bytes);
    assert!(chunks.len() >= 5, "only {} chunks", chunks.len());
    let (last_start, last_end) = (chunks[chunks.len() - 2].0, chunks[chunks.len() - 1].0);

    let len = bytes.len() as u64;
    let mut cuts: Vec<u64> = (1..10).map(|i| len * i / 10).collect();
    cuts.extend([9, 30, 200, last_start, last_start + 1, (last_start + last_end) / 2, last_end - 1, last_end]);
    cuts.extend([last_end + 1, len - 1, len - 9, (last_end + len) / 2]);
    cuts.extend((0..len).step_by(len as usize / 97)); // and about 100 more, everywhere
    let cut_path = dir.join("cut.mcap");
    for cut in cuts {
        let cut = cut.clamp(1, len - 1);
        std::fs::write(&cut_path, &bytes[..cut as usize]).unwrap();
        let log = match read_states(&cut_path) {
            Ok(log) => log,
            Err(e) => panic!("cut at {cut} of {len}: {e}"),
        };
        assert!(log.truncated, "cut at {cut} of {len} not flagged");
        assert!(log.summary.is_none() || cut > last_end, "cut at {cut}: a summary from nowhere");
        // Exactly the records of the chunks that are wholly before the cut.
        let want: usize = chunks.iter().filter(|(end, _)| *end <= cut).map(|(_, n)| n).sum();
        assert_eq!(log.records.len(), want, "cut at {cut} of {len}");
        for (a, b) in log.records.iter().zip(&full.records) {
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
        if cut > 200 {
            assert_eq!(log.config, full.config, "cut at {cut}: config metadata is at the start");
        }
        // The mcap crate's own streaming reader yields messages, then an error, and does not panic.
        let mut ok = 0;
        if let Ok(stream) = mcap::MessageStream::new(&bytes[..cut as usize]) {
            for m in stream {
                match m {
                    Ok(_) => ok += 1,
                    Err(_) => break,
                }
            }
        }
        assert!(ok >= 2 * want, "cut at {cut}: mcap::MessageStream read {ok} messages, we {want} records");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn empty_and_foreign_files_are_clear_errors() {
    let dir = synthetic::scratch_dir("foreign");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, "").unwrap();
    let e = read_states(&empty).unwrap_err();
    assert!(matches!(e, LogError::Empty { .. }), "{e}");
    assert!(e.to_string().contains("empty.mcap"), "{e}");

    let text = dir.join("notes.txt");
    std::fs::write(&text, "[log]\ndir = 'out'\n").unwrap();
    let e = read_states(&text).unwrap_err().to_string();
    assert!(e.contains("notes.txt") && e.contains("not an MCAP file"), "{e}");

    let garbage = dir.join("garbage.mcap");
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.extend((0..4000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
    std::fs::write(&garbage, &bytes).unwrap();
    let e = read_states(&garbage).unwrap_err().to_string();
    assert!(e.contains("garbage.mcap") && e.contains("corrupt") && e.contains("mcap recover"), "{e}");

    let missing = dir.join("missing.mcap");
    let e = read_states(&missing).unwrap_err().to_string();
    assert!(e.contains("missing.mcap"), "{e}");

    // Only the magic, or part of it: a log cut before its first record.
    let stub = dir.join("stub.mcap");
    std::fs::write(&stub, &mcap::MAGIC[..5]).unwrap();
    let log = read_states(&stub).unwrap();
    assert!(log.truncated && log.records.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_damaged_chunk_ends_the_read_there() {
    let dir = synthetic::scratch_dir("damaged");
    let path = finished_log(&dir, 20_000);
    let mut bytes = std::fs::read(&path).unwrap();
    let chunks = chunks(&bytes);
    let full = read_states(&path).unwrap();
    // Flip a byte in the middle of the third chunk: its CRC fails, the first two chunks survive.
    let at = ((chunks[1].0 + chunks[2].0) / 2) as usize;
    bytes[at] ^= 0x55;
    std::fs::write(&path, &bytes).unwrap();
    let log = read_states(&path).unwrap();
    assert!(log.truncated, "a damaged chunk was not noticed");
    assert_eq!(log.records.len(), chunks[0].1 + chunks[1].1);
    assert!(log.records.len() < full.records.len());
    assert!(log.truncation.unwrap().contains("damaged"));
    let _ = std::fs::remove_dir_all(&dir);
}

const CHILD_ENV: &str = "RIG_LOG_SIGKILL_CHILD_DIR";

/// Run as a child process by `sigkill_loses_at_most_one_flush_interval`: log at 2 kHz until killed,
/// printing how many records have been pushed after every batch. Does nothing as an ordinary test.
#[test]
fn sigkill_child() {
    let Some(dir) = std::env::var_os(CHILD_ENV) else { return };
    let cfg = LogConfig { dir: dir.into(), flush_interval_ms: 500, ..LogConfig::default() };
    let (_logger, sink) = Logger::start(&cfg, info()).unwrap();
    let t0 = Instant::now();
    let mut k = 0u64;
    loop {
        // Absolute schedule: record k is due at k * 0.5 ms.
        let due = t0 + Duration::from_nanos(k * synthetic::PERIOD_NS);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        for _ in 0..10 {
            assert!(sink.push(LogMsg::Cycle(synthetic::record(k), synthetic::timing(k, 1_000))));
            k += 1;
        }
        println!("pushed {k}");
    }
}

#[test]
fn sigkill_loses_at_most_one_flush_interval() {
    let dir = synthetic::scratch_dir("sigkill");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["sigkill_child", "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, &dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            if let Some(n) = line.strip_prefix("pushed ").and_then(|n| n.parse::<u64>().ok()) {
                if tx.send(n).is_err() {
                    break;
                }
            }
        }
    });
    let start = Instant::now();
    let mut pushed = 0;
    while start.elapsed() < Duration::from_millis(3_000) {
        if let Ok(n) = rx.recv_timeout(Duration::from_millis(100)) {
            pushed = n;
        }
    }
    child.kill().unwrap(); // SIGKILL: no destructor, no summary
    child.wait().unwrap();
    while let Ok(n) = rx.try_recv() {
        pushed = pushed.max(n);
    }
    assert!(pushed > 4_000, "the child pushed only {pushed} records in 3 s");
    let files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let log = read_states(&files[0]).unwrap();
    assert!(log.truncated && log.summary.is_none());
    let got = log.records.len() as u64;
    // One flush interval at 2 kHz is 1000 records; allow 100 ms for the poll and for scheduling.
    assert!(got <= pushed + 20, "{got} records on disk, {pushed} pushed");
    assert!(pushed - got.min(pushed) <= 1_200, "lost {} of {pushed} records (flush every 500 ms)", pushed - got);
    for (i, r) in log.records.iter().enumerate() {
        assert_eq!(r.cycle, i as u64);
    }
    println!("SIGKILL after {pushed} records: {got} on disk, {} lost", pushed.saturating_sub(got));
    let _ = std::fs::remove_dir_all(&dir);
}

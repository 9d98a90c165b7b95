//! Logger headroom: how many records per second go from `push` to a file.

use std::path::Path;
use std::time::Instant;

use controllers::LawKind;

use super::{synthetic, LogConfig, Logger, RunInfo};
use crate::events::{Event, EventKind, LogMsg};
use crate::safety::{FailCause, SafetyEvent};

/// Push `records` synthetic cycles (with an event every 1000) through a logger writing into a scratch
/// directory under `dir` as fast as the logger takes them (the producer waits while the channel is
/// full, so nothing is dropped), and return records per second from the first push until `finish`
/// returned (summary written, file closed). The files are deleted afterwards. 0 if the logger could not
/// start (the reason goes to stderr).
pub fn bench_throughput(dir: &Path, records: u64) -> f64 {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let sub = dir.join(format!("rig-log-bench-{}-{nanos}", std::process::id()));
    let cfg = LogConfig { dir: sub.clone(), prefix: "bench".into(), ..LogConfig::default() };
    let info = RunInfo {
        config_toml: "# rig log benchmark\n".into(),
        period_ns: synthetic::PERIOD_NS,
        backend: "bench".into(),
        started_unix_ns: nanos as u64,
        ..Default::default()
    };
    let (logger, sink) = match Logger::start(&cfg, info) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("log benchmark: {e}");
            return 0.0;
        }
    };
    let t0 = Instant::now();
    sink.push_waiting(LogMsg::Params { cycle: 0, t_ns: 0, law: LawKind::Nrs { beta: 0.0, gamma: 0.7 } });
    for k in 0..records {
        let r = synthetic::record(k);
        sink.push_waiting(LogMsg::Cycle(r, synthetic::timing(k, 1_000_000_000)));
        if k % 1000 == 999 {
            let kind = EventKind::Safety(SafetyEvent::Enter(FailCause::BadSample));
            sink.push_waiting(LogMsg::Event(Event { cycle: k, t_ns: r.t_ns, kind }));
        }
    }
    let stats = logger.finish();
    let secs = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&sub);
    if stats.dropped != 0 || stats.write_errors != 0 {
        eprintln!("log benchmark: {} dropped, {} write errors", stats.dropped, stats.write_errors);
    }
    records as f64 / secs
}

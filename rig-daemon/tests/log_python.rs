//! The official Python reader (mcap + mcap-protobuf-support) decodes the logs: tests/python/check_mcap.py
//! passes on complete, truncated and lossy logs, and fails on a log with an unexplained gap.

use std::path::{Path, PathBuf};
use std::process::Command;

use controllers::LawKind;
use rig_daemon::events::{Event, EventKind, LogMsg};
use rig_daemon::log::{synthetic, LogConfig, Logger, RunInfo};
use rig_daemon::safety::{FailCause, SafetyEvent};

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/python/check_mcap.py")
}

/// True when the Python reader is importable; otherwise skip (or fail on CI).
fn python_ready() -> bool {
    let ok =
        Command::new("python3").args(["-c", "import mcap, mcap_protobuf"]).output().is_ok_and(|o| o.status.success());
    if !ok {
        if std::env::var_os("CI").is_some() {
            panic!(
                "the Python MCAP reader is not installed: .ci/run must run \
                 `python3 -m pip install mcap mcap-protobuf-support protobuf` before the tests"
            );
        }
        println!("skipped: python mcap reader not installed (pip install mcap mcap-protobuf-support protobuf)");
    }
    ok
}

/// Run the checker; (exit code, stdout + stderr).
fn check(file: &Path, expect_truncated: bool) -> (i32, String) {
    let mut cmd = Command::new("python3");
    cmd.arg(script()).arg(file);
    if expect_truncated {
        cmd.arg("--expect-truncated");
    }
    let out = cmd.output().expect("running python3");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.code().unwrap_or(-1), text)
}

fn info() -> RunInfo {
    RunInfo {
        config_toml: "[log]\n".into(),
        period_ns: synthetic::PERIOD_NS,
        backend: "sim".into(),
        started_unix_ns: 0,
        ..Default::default()
    }
}

/// A log of the cycles `cycles` with a law change and some events; returns the file and the drops.
fn write_log(dir: &Path, capacity: usize, cycles: impl Iterator<Item = u64>) -> (PathBuf, u64) {
    let cfg = LogConfig { dir: dir.to_path_buf(), channel_capacity: capacity, ..LogConfig::default() };
    let (logger, sink) = Logger::start(&cfg, info()).unwrap();
    sink.push(LogMsg::Params { cycle: 0, t_ns: 0, law: LawKind::Nrs { beta: 0.0, gamma: 0.7 } });
    for k in cycles {
        let r = synthetic::record(k);
        sink.push(LogMsg::Cycle(r, synthetic::timing(k, 1_000_000)));
        if k % 1000 == 7 {
            let kind = EventKind::Safety(SafetyEvent::Enter(FailCause::BadSample));
            sink.push(LogMsg::Event(Event { cycle: k, t_ns: r.t_ns, kind }));
        }
        if k == 5000 {
            let law = LawKind::Lrd { delta_m: 2e-3, beta: 0.1 };
            sink.push(LogMsg::Event(Event { cycle: k, t_ns: r.t_ns, kind: EventKind::LawChanged(law) }));
            sink.push(LogMsg::Params { cycle: k, t_ns: r.t_ns, law });
        }
    }
    let stats = logger.finish();
    (stats.files[0].clone(), stats.dropped)
}

#[test]
fn official_python_reader_decodes_every_channel() {
    if !python_ready() {
        return;
    }
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("log_python");
    let _ = std::fs::remove_dir_all(&dir);

    // Complete.
    let (file, _) = write_log(&dir.join("complete"), 65_536, 0..12_000);
    let (code, out) = check(&file, false);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("12000 states") && out.contains("summary present: OK"), "{out}");
    let (code, out) = check(&file, true);
    assert_ne!(code, 0, "a complete file passed as truncated: {out}");

    // Truncated at 60 %: the linear reader still decodes the complete chunks.
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let (code, out) = check(&cut, true);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("truncated: OK"), "{out}");
    let (code, out) = check(&cut, false);
    assert_ne!(code, 0, "a truncated file passed as complete: {out}");

    // Drops (a 32-message channel and a producer in a tight loop): gaps are allowed, as reported.
    let (lossy, dropped) = write_log(&dir.join("lossy"), 32, 0..40_000);
    assert!(dropped > 0, "nothing dropped");
    let (code, out) = check(&lossy, false);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains(&format!("({dropped} reported dropped/lost)")), "{out}");

    // A gap nobody reported must fail.
    let (gappy, dropped) = write_log(&dir.join("gappy"), 65_536, (0..3_000).chain(3_100..6_000));
    assert_eq!(dropped, 0);
    let (code, out) = check(&gappy, false);
    assert_ne!(code, 0, "an unexplained gap passed: {out}");
    assert!(out.contains("100 cycles missing, but the log reports only 0"), "{out}");
    println!("{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

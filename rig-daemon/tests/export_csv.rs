//! `rig export LOG --csv OUT`: a real log written by the real logger, exported by the real binary, parsed
//! back: every value equals the logged record bit for bit (NaN and statuses included), every row is
//! there, truncated logs export up to their end, and every bad input is an error naming the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use controllers::{Branch, LawKind, States};
use hal::SignalStatus;
use rig_daemon::events::{Event, EventKind, LogMsg};
use rig_daemon::log::{read_states, synthetic, LogConfig, Logger, RunInfo};
use rig_daemon::record::{Record, Timing};
use rig_daemon::safety::{FailCause, SafetyEvent};

const T0: u64 = 1_000_000_000;

fn rig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().expect("run rig")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A finished log of `n` synthetic cycles with a law change, an event every 1000 cycles and an
/// experiment's step marks (chunks of 1 MiB uncompressed: about 4000 cycles each).
fn write_log(dir: &Path, n: u64) -> PathBuf {
    write_log_from(dir, 0, n)
}

/// [`write_log`] of cycles `first..n` (the law and the plan's start still at t_ns = 0, as the runners
/// log them before their first sample).
fn write_log_from(dir: &Path, first: u64, n: u64) -> PathBuf {
    let cfg = LogConfig { dir: dir.to_path_buf(), ..LogConfig::default() };
    let info = RunInfo {
        config_toml: "# export test\n".into(),
        period_ns: synthetic::PERIOD_NS,
        backend: "sim".into(),
        ..Default::default()
    };
    let (logger, sink) = Logger::start(&cfg, info).unwrap();
    let push = |m: LogMsg| {
        while !sink.push(m) {
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    push(LogMsg::Params { cycle: 0, t_ns: 0, law: LawKind::Nrs { beta: 0.0, gamma: 0.7 } });
    push(LogMsg::Step { index: 0, cycle: 0, t_ns: 0 });
    for k in first..n {
        let r = synthetic::record(k);
        push(LogMsg::Cycle(r, synthetic::timing(k, T0)));
        if k == n / 2 {
            push(LogMsg::Params { cycle: k, t_ns: r.t_ns, law: LawKind::Lrd { delta_m: 1.5e-3, beta: 0.1 } });
        }
        if k % 1000 == 999 {
            let kind = EventKind::Safety(SafetyEvent::Enter(FailCause::BadSample));
            push(LogMsg::Event(Event { cycle: k, t_ns: r.t_ns, kind }));
        }
    }
    let end = synthetic::record(n);
    push(LogMsg::PlanEnd { index: 1, cycle: n, t_ns: end.t_ns, completed: true });
    // (`dropped` counts the retries above, and the logger notes them in /rig/events: no record is lost.)
    let stats = logger.finish();
    assert_eq!(stats.files.len(), 1);
    stats.files[0].clone()
}

/// RFC 4180 fields of one line (quoted fields with doubled quotes; no line breaks inside fields).
fn fields(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            (c, _) => cur.push(c),
        }
    }
    out.push(cur);
    out
}

/// Header and rows of a CSV file, each row as column name -> text.
fn read_csv(path: &Path) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let body = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(body.ends_with('\n'), "{}: last line unterminated", path.display());
    let mut lines = body.lines();
    let header = fields(lines.next().expect("a header row"));
    let rows = lines
        .map(|l| {
            let f = fields(l);
            assert_eq!(f.len(), header.len(), "{}: ragged row {l}", path.display());
            header.iter().cloned().zip(f).collect()
        })
        .collect();
    (header, rows)
}

fn num<T: std::str::FromStr>(row: &BTreeMap<String, String>, col: &str) -> T
where
    T::Err: std::fmt::Debug,
{
    let v = &row[col];
    v.parse().unwrap_or_else(|e| panic!("{col} = {v:?}: {e:?}"))
}

/// A float as MATLAB/pandas would read it (NaN, Inf spelled MATLAB's way).
fn float(row: &BTreeMap<String, String>, col: &str) -> f64 {
    match row[col].as_str() {
        "NaN" => f64::NAN,
        "Inf" => f64::INFINITY,
        "-Inf" => f64::NEG_INFINITY,
        _ => num(row, col),
    }
}

fn status(w: &str) -> SignalStatus {
    match w {
        "fresh" => SignalStatus::Fresh,
        "stale" => SignalStatus::Stale,
        "out-of-range" => SignalStatus::OutOfRange,
        "missing" => SignalStatus::Missing,
        other => panic!("status {other:?}"),
    }
}

fn cause(w: &str) -> Option<FailCause> {
    let all = [
        FailCause::BadSample,
        FailCause::EstimatorSettling,
        FailCause::HalError,
        FailCause::Overrun,
        FailCause::Operator,
        FailCause::BadDemand,
    ];
    match w {
        "none" => None,
        w => Some(*all.iter().find(|c| c.name() == w).unwrap_or_else(|| panic!("cause {w:?}"))),
    }
}

fn branch(w: &str) -> Branch {
    let all = [Branch::Constant, Branch::Max, Branch::High, Branch::Low, Branch::VeryLow, Branch::Fuzzy];
    *all.iter().find(|b| b.name() == w).unwrap_or_else(|| panic!("branch {w:?}"))
}

fn flag(row: &BTreeMap<String, String>, col: &str) -> bool {
    match row[col].as_str() {
        "0" => false,
        "1" => true,
        v => panic!("{col} = {v:?}"),
    }
}

/// The record a state row describes.
fn record(row: &BTreeMap<String, String>) -> Record {
    Record {
        cycle: num(row, "cycle"),
        t_ns: num(row, "t_ns"),
        a_base: float(row, "a_base_mps2"),
        a_mass: float(row, "a_mass_mps2"),
        x_rel: float(row, "x_rel_m"),
        force: float(row, "force_n"),
        status: ["a_base_status", "a_mass_status", "x_rel_status", "force_status"].map(|c| status(&row[c])),
        a_unsprung: float(row, "a_unsprung_mps2"),
        a_unsprung_status: status(&row["a_unsprung_status"]),
        states: States {
            t_ns: num(row, "est_t_ns"),
            x_rel: float(row, "est_x_rel_m"),
            v_rel: float(row, "est_v_rel_mps"),
            v_mass: float(row, "est_v_mass_mps"),
            v_base: float(row, "est_v_base_mps"),
            a_mass: float(row, "est_a_mass_mps2"),
            sx: num(row, "est_sx"),
            sv: num(row, "est_sv"),
            s_vmass: num(row, "est_s_vmass"),
            s_vbase: num(row, "est_s_vbase"),
            valid: flag(row, "est_valid"),
        },
        law_id: num(row, "law_id"),
        branch: branch(&row["branch"]),
        fraction: float(row, "fraction"),
        requested_a: float(row, "requested_a"),
        current_a: float(row, "current_a"),
        fail_safe: cause(&row["fail_safe"]),
        read_failed: flag(row, "read_failed"),
        external_fault: cause(&row["external_fault"]),
        write_failed: flag(row, "write_failed"),
        frame_counter: (!row["frame_counter"].is_empty()).then(|| num(row, "frame_counter")),
        sync_latency_ns: (!row["sync_latency_ns"].is_empty()).then(|| num(row, "sync_latency_ns")),
    }
}

/// Debug output tells every f64 apart (shortest round-trip digits, -0.0, NaN), so equal Debug strings
/// mean the same bits (NaN aside, whose payload no CSV keeps).
fn same(a: &Record, b: &Record) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

const STATE_COLUMNS: &str = "t_s,t_ns,cycle,a_base_mps2,a_mass_mps2,x_rel_m,force_n,a_base_status,a_mass_status,\
x_rel_status,force_status,est_t_ns,est_x_rel_m,est_v_rel_mps,est_v_mass_mps,est_v_base_mps,est_a_mass_mps2,est_sx,est_sv,\
est_s_vmass,est_s_vbase,est_valid,law_id,law,branch,fraction,requested_a,current_a,fail_safe,read_failed,\
external_fault,write_failed,a_unsprung_mps2,a_unsprung_status,frame_counter,sync_latency_ns";

/// Every state row is the logged record, in order, with t_s counted from the first record.
fn check_states(csv: &Path, logged: &[Record]) {
    let (header, rows) = read_csv(csv);
    assert_eq!(header.join(","), STATE_COLUMNS);
    assert_eq!(rows.len(), logged.len(), "one row per logged cycle");
    let t0 = logged[0].t_ns;
    for (row, want) in rows.iter().zip(logged) {
        let got = record(row);
        assert!(same(&got, want), "cycle {}:\n csv    {got:?}\n logged {want:?}", want.cycle);
        assert!(same(&got, &synthetic::record(want.cycle)), "cycle {}: not what was pushed", want.cycle);
        let t_s = (want.t_ns - t0) as f64 / 1e9;
        assert_eq!(float(row, "t_s").to_bits(), t_s.to_bits(), "cycle {} t_s", want.cycle);
        assert_eq!(row["law"], controllers::laws::LAW_NAMES[usize::from(want.law_id)]);
    }
}

#[test]
fn state_rows_are_the_logged_records_exactly() {
    let dir = synthetic::scratch_dir("export-state");
    let n = 12_000;
    let log = write_log(&dir, n);
    let out = dir.join("run.csv");
    let o = rig(&["export", log.to_str().unwrap(), "--csv", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains(&format!("{}: {n} rows (state)", out.display())), "{}", text(&o.stdout));
    assert!(o.stderr.is_empty(), "no warning for a complete log: {}", text(&o.stderr));
    let logged = read_states(&log).unwrap().records;
    assert_eq!(logged.len() as u64, n);
    check_states(&out, &logged);
    // The synthetic run has every status, NaN forces, every fail-safe cause: they really are in the file.
    let body = std::fs::read_to_string(&out).unwrap();
    for w in [",NaN,", ",stale,", ",out-of-range,", ",missing,", ",bad-demand,", ",very-low,"] {
        assert!(body.contains(w), "no {w} in the CSV");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_topic_gets_its_own_file() {
    let dir = synthetic::scratch_dir("export-topics");
    let n = 6_000;
    let log = write_log(&dir, n);
    let full = read_states(&log).unwrap();
    let out = dir.join("run.csv");
    let o = rig(&["export", log.to_str().unwrap(), "--csv", out.to_str().unwrap(), "--topics", "all"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(!out.exists(), "with several topics OUT itself is not written");
    let path = |t: &str| dir.join(format!("run.{t}.csv"));
    let stdout = text(&o.stdout);
    for t in ["state", "timing", "events", "params", "experiment"] {
        assert!(stdout.contains(&path(t).display().to_string()), "{t} not listed: {stdout}");
    }
    check_states(&path("state"), &full.records);

    let state_t_s: Vec<String> = read_csv(&path("state")).1.into_iter().map(|r| r["t_s"].clone()).collect();
    let (header, rows) = read_csv(&path("timing"));
    assert_eq!(header.join(","), "t_s,t_ns,cycle,deadline_ns,woke_ns,end_ns,latency_ns,exec_ns,overruns,missed");
    assert_eq!(rows.len() as u64, n);
    for (k, row) in rows.iter().enumerate() {
        let want = synthetic::timing(k as u64, T0);
        let got = Timing {
            cycle: num(row, "cycle"),
            deadline_ns: num(row, "deadline_ns"),
            woke_ns: num(row, "woke_ns"),
            end_ns: num(row, "end_ns"),
            overruns: num(row, "overruns"),
            missed: num(row, "missed"),
        };
        assert_eq!(got, want);
        assert_eq!(num::<i64>(row, "latency_ns"), want.latency_ns());
        assert_eq!(num::<u64>(row, "exec_ns"), want.exec_ns());
        assert_eq!(num::<u64>(row, "t_ns"), synthetic::record(k as u64).t_ns, "timing row joined to its state");
        assert_eq!(row["t_s"], state_t_s[k]);
    }

    let (header, rows) = read_csv(&path("events"));
    assert_eq!(header.join(","), "t_s,t_ns,cycle,level,text");
    assert_eq!(rows.len(), full.events.len());
    for (row, e) in rows.iter().zip(&full.events) {
        assert_eq!((num::<u64>(row, "cycle"), num::<u64>(row, "t_ns")), (e.cycle, e.t_ns));
        assert_eq!(row["text"], e.text);
        assert_eq!(row["level"], format!("{:?}", e.level).to_lowercase());
    }
    assert!(rows.iter().any(|r| r["text"] == "fail-safe: bad-sample" && r["level"] == "warning"));

    let (header, rows) = read_csv(&path("params"));
    assert_eq!(header.join(","), "t_s,t_ns,cycle,law,law_id,fraction,beta,gamma,delta_m");
    assert_eq!(rows.len(), 2);
    let cols = |r: &BTreeMap<String, String>| -> Vec<String> {
        ["cycle", "law", "law_id", "fraction", "beta", "gamma", "delta_m"].iter().map(|c| r[*c].clone()).collect()
    };
    assert_eq!(cols(&rows[0]), ["0", "nrs", "2", "", "0", "0.7", ""]);
    assert_eq!(cols(&rows[1]), [(n / 2).to_string().as_str(), "lrd", "5", "", "0.1", "", "0.0015"]);

    let (header, rows) = read_csv(&path("experiment"));
    assert_eq!(header.join(","), "t_s,t_ns,cycle,phase,index,steps,label");
    let phases: Vec<(&str, &str)> = rows.iter().map(|r| (r["phase"].as_str(), r["cycle"].as_str())).collect();
    assert_eq!(phases, [("start", "0"), ("end", n.to_string().as_str())]);
    assert_eq!(float(&rows[1], "t_s"), n as f64 * synthetic::PERIOD_NS as f64 / 1e9);

    // A subset keeps the requested order and names.
    let sub = dir.join("sub");
    let o = rig(&["export", log.to_str().unwrap(), "--csv", sub.to_str().unwrap(), "--topics", "events,params"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(dir.join("sub.events.csv").exists() && dir.join("sub.params.csv").exists());
    assert!(!dir.join("sub.state.csv").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn times_count_from_the_first_record() {
    let dir = synthetic::scratch_dir("export-origin");
    let log = write_log_from(&dir, 1000, 3000);
    let out = dir.join("o.csv");
    let o = rig(&["export", log.to_str().unwrap(), "--csv", out.to_str().unwrap(), "--topics", "state,params,events"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let t_s = |topic: &str| -> Vec<String> {
        read_csv(&dir.join(format!("o.{topic}.csv"))).1.into_iter().map(|r| r["t_s"].clone()).collect()
    };
    let states = t_s("state");
    assert_eq!((states[0].as_str(), states[1].as_str(), states.len()), ("0", "0.0005", 2000));
    assert_eq!(
        t_s("params"),
        ["0", "0.25"],
        "the law logged before the first sample is at 0; the change at cycle 1500"
    );
    let events = read_csv(&dir.join("o.events.csv")).1;
    let e = events.iter().find(|r| r["cycle"] == "1999").expect("the event of cycle 1999");
    assert_eq!(e["t_s"], "0.4995");
    assert_eq!(events[0]["t_s"], "0", "the plan's start, logged before the first sample");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_truncated_log_exports_up_to_its_end_with_a_warning() {
    let dir = synthetic::scratch_dir("export-truncated");
    let log = write_log(&dir, 20_000);
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("killed.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let read = read_states(&cut).unwrap();
    assert!(read.truncated && !read.records.is_empty() && read.records.len() < 20_000);

    let out = dir.join("killed.csv");
    let o = rig(&["export", cut.to_str().unwrap(), "--csv", out.to_str().unwrap()]);
    assert!(o.status.success(), "a truncated log exports (exit 0): {}", text(&o.stderr));
    let err = text(&o.stderr);
    assert!(err.contains("warning") && err.contains("truncated") && err.contains("killed.mcap"), "{err}");
    check_states(&out, &read.records);
    std::fs::remove_dir_all(&dir).ok();
}

/// A valid MCAP file from another program.
fn foreign_mcap(path: &Path) {
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(path).unwrap())).unwrap();
    let schema = w.add_schema("sensor_msgs/Imu", "ros2msg", b"float64 x").unwrap();
    for (i, topic) in ["/imu", "/camera/image"].iter().enumerate() {
        let ch = w.add_channel(schema, topic, "cdr", &BTreeMap::new()).unwrap();
        let header = mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: i as u64, publish_time: 0 };
        w.write_to_known_channel(&header, &[0u8; 8]).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn bad_inputs_are_errors_naming_the_file() {
    let dir = synthetic::scratch_dir("export-errors");
    let out = dir.join("out.csv");
    let (empty, notmcap, corrupt, foreign) =
        (dir.join("empty.mcap"), dir.join("notes.mcap"), dir.join("corrupt.mcap"), dir.join("other.mcap"));
    std::fs::write(&empty, b"").unwrap();
    std::fs::write(&notmcap, b"time,x\n0,1\n").unwrap();
    std::fs::write(&corrupt, [mcap::MAGIC, &[0xff; 64]].concat()).unwrap();
    foreign_mcap(&foreign);
    let cases: [(&Path, &[&str]); 5] = [
        (&empty, &["empty"]),
        (&notmcap, &["not an MCAP file"]),
        (&corrupt, &["corrupt"]),
        (&foreign, &["not a rig log", "/imu", "/camera/image"]),
        (&dir.join("missing.mcap"), &["No such file"]),
    ];
    for (log, want) in cases {
        let o = rig(&["export", log.to_str().unwrap(), "--csv", out.to_str().unwrap()]);
        let err = text(&o.stderr);
        assert!(!o.status.success(), "{}: exit 0", log.display());
        assert!(err.contains(&log.display().to_string()), "{} not named: {err}", log.display());
        for w in want {
            assert!(err.contains(w), "{}: no {w:?} in {err}", log.display());
        }
        assert!(!out.exists(), "{}: an output file was left behind", log.display());
    }

    let log = write_log(&dir, 100);
    let o = rig(&["export", log.to_str().unwrap(), "--csv", out.to_str().unwrap(), "--topics", "state,velocity"]);
    let err = text(&o.stderr);
    assert!(!o.status.success() && err.contains("\"velocity\""), "{err}");
    assert!(err.contains("state, timing, events, params, experiment"), "allowed topics not named: {err}");

    let unwritable = dir.join("no-such-dir").join("out.csv");
    let o = rig(&["export", log.to_str().unwrap(), "--csv", unwritable.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert!(!o.status.success() && err.contains(&unwritable.display().to_string()), "{err}");

    let o = rig(&["export", log.to_str().unwrap(), "--csv", log.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o.stderr).contains("is the log itself"), "{}", text(&o.stderr));
    assert!(read_states(&log).is_ok(), "the log survived");
    std::fs::remove_dir_all(&dir).ok();
}

/// Peak RSS (kB) of `rig export` on `log`, from the child's own rusage.
#[allow(clippy::zombie_processes)] // reaped by wait4, which std's Child cannot do
fn export_peak_rss_kb(log: &Path, out: &Path) -> i64 {
    let child = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["export", log.to_str().unwrap(), "--csv", out.to_str().unwrap(), "--topics", "state,timing"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let (mut status, mut usage) = (0, unsafe { std::mem::zeroed::<libc::rusage>() });
    // SAFETY: waits for our own child, with valid out-pointers; std never waits for it (not waited).
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert!(pid > 0 && libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "export failed");
    usage.ru_maxrss
}

#[test]
fn memory_does_not_grow_with_the_log() {
    let dir = synthetic::scratch_dir("export-memory");
    let (small, large) = (dir.join("small"), dir.join("large"));
    std::fs::create_dir_all(&small).unwrap();
    std::fs::create_dir_all(&large).unwrap();
    let (small, large) = (write_log(&small, 10_000), write_log(&large, 200_000));
    let a = export_peak_rss_kb(&small, &dir.join("small.csv"));
    let b = export_peak_rss_kb(&large, &dir.join("large.csv"));
    println!("peak RSS: 10 000 cycles {a} kB, 200 000 cycles {b} kB");
    // Holding 190 000 more records would take over 30 MB.
    assert!(b - a < 8_000, "peak RSS grew from {a} kB to {b} kB");
    std::fs::remove_dir_all(&dir).ok();
}

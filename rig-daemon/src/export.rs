//! `rig export LOG.mcap --csv OUT.csv`: a rig log as CSV tables for MATLAB, spreadsheets and pandas.
//!
//! One table per topic (state, timing, events, params, experiment), each a rectangular CSV with a header
//! row whose names carry the SI unit (`a_base_mps2`, `x_rel_m`, `force_n`). The log is streamed with
//! [`LogReader`], one row at a time into buffered writers, so memory does not grow with the log.
//! Numbers are written so that parsing them gives back the logged `f64` bit for bit (shortest
//! round-trip digits; `NaN`, `Inf`, `-Inf` spelled the way MATLAB's `readtable` and pandas read them).
//! See docs/export.md.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use clap::Args;
use controllers::LawKind;
use hal::SignalStatus;

use crate::events::Level;
use crate::log::{LogError, LogItem, LogReader, LoggedEvent, LoggedParams, LoggedStep, StepPhase};
use crate::record::{Record, Timing};
use crate::safety::FailCause;

/// `rig export` options.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The MCAP log to export (a file written by `rig run`; a truncated one exports up to its end).
    pub log: PathBuf,
    /// Write CSV here. With several topics, one file per topic: OUT.csv -> OUT.state.csv, OUT.events.csv, ...
    #[arg(long, value_name = "OUT.csv")]
    pub csv: PathBuf,
    /// Comma-separated topics: state, timing, events, params, experiment (or all).
    #[arg(long, default_value = "state")]
    pub topics: String,
}

/// A table `rig export` can write: one per logged topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `/rig/state`: one row per control cycle.
    State,
    /// `/rig/timing`: one row per control cycle (wake latency, execution time).
    Timing,
    /// `/rig/events`: one row per event.
    Events,
    /// `/rig/params`: one row per law change (and at the start of the file).
    Params,
    /// `/rig/experiment`: one row per experiment step start, and the plan's end.
    Experiment,
}

impl Topic {
    /// Every topic, in the order of their files' listing.
    pub const ALL: [Topic; 5] = [Topic::State, Topic::Timing, Topic::Events, Topic::Params, Topic::Experiment];

    /// The name used in `--topics` and in the file names.
    pub fn name(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Timing => "timing",
            Topic::Events => "events",
            Topic::Params => "params",
            Topic::Experiment => "experiment",
        }
    }

    /// Parse a `--topics` value: comma-separated names (duplicates ignored), or `all`.
    pub fn parse_list(spec: &str) -> Result<Vec<Topic>, ExportError> {
        let mut topics = Vec::new();
        for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let found: &[Topic] = match part {
                "all" => &Topic::ALL,
                p => match Topic::ALL.iter().find(|t| t.name() == p) {
                    Some(t) => std::slice::from_ref(t),
                    None => return Err(ExportError::BadTopic { value: part.to_string() }),
                },
            };
            for t in found {
                if !topics.contains(t) {
                    topics.push(*t);
                }
            }
        }
        match topics.is_empty() {
            true => Err(ExportError::NoTopics),
            false => Ok(topics),
        }
    }

    fn header(self) -> &'static str {
        match self {
            Topic::State => STATE_HEADER,
            Topic::Timing => "t_s,t_ns,cycle,deadline_ns,woke_ns,end_ns,latency_ns,exec_ns,overruns,missed",
            Topic::Events => "t_s,t_ns,cycle,level,text",
            Topic::Params => "t_s,t_ns,cycle,law,law_id,fraction,beta,gamma,delta_m",
            Topic::Experiment => "t_s,t_ns,cycle,phase,index,steps,label",
        }
    }
}

/// The `/rig/state` table's columns, in order.
pub const STATE_HEADER: &str = "t_s,t_ns,cycle,a_base_mps2,a_mass_mps2,x_rel_m,force_n,\
a_base_status,a_mass_status,x_rel_status,force_status,\
est_t_ns,est_x_rel_m,est_v_rel_mps,est_v_mass_mps,est_v_base_mps,est_a_mass_mps2,est_sx,est_sv,est_s_vmass,est_s_vbase,est_valid,\
law_id,law,branch,fraction,requested_a,current_a,fail_safe,read_failed,external_fault,write_failed,\
a_unsprung_mps2,a_unsprung_status,frame_counter,sync_latency_ns";

/// What to export.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportOptions {
    /// The tables to write (at least one).
    pub topics: Vec<Topic>,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions { topics: vec![Topic::State] }
    }
}

/// One CSV file written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportedFile {
    /// Its table.
    pub topic: Topic,
    /// Where it is.
    pub path: PathBuf,
    /// Data rows (the header not counted).
    pub rows: u64,
}

/// What [`export_csv`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportStats {
    /// The files, in the order of the requested topics.
    pub files: Vec<ExportedFile>,
    /// Set when the log ends early (killed daemon, full disk): where and why. Everything up to its last
    /// complete chunk was exported.
    pub truncated: Option<String>,
}

/// Why an export failed. Each names the file concerned.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The log could not be opened or read (empty, not MCAP, corrupt, undecodable). Its text already
    /// says why, so it is not also a `source()`: `{:#}` would print the reason twice.
    #[error("{0}")]
    Log(LogError),
    /// A valid MCAP file that rig did not write.
    #[error("{} is an MCAP file but not a rig log: it has no /rig/state channel ({}); `rig export` reads logs written by `rig run`", path.display(), topic_list(topics))]
    NotRigLog {
        /// The file.
        path: PathBuf,
        /// The topics it has.
        topics: Vec<String>,
    },
    /// A `--topics` entry is not a topic.
    #[error("--topics: unknown topic {value:?}; allowed: state, timing, events, params, experiment (comma-separated), or all")]
    BadTopic {
        /// The entry as given.
        value: String,
    },
    /// No topic was asked for.
    #[error("no topic to export; allowed: state, timing, events, params, experiment")]
    NoTopics,
    /// The output would overwrite the log.
    #[error("the CSV output {} is the log itself; choose another output path", path.display())]
    SameFile {
        /// The path.
        path: PathBuf,
    },
    /// An output file could not be created.
    #[error("cannot create the CSV file {}: {error}; check that its directory exists and is writable", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The OS error (in the text, not a `source()`, so that it is printed once).
        error: io::Error,
    },
    /// Writing an output file failed (disk full, I/O error).
    #[error("writing the CSV file {} failed: {error}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error (in the text).
        error: io::Error,
    },
}

impl From<LogError> for ExportError {
    fn from(e: LogError) -> Self {
        ExportError::Log(e)
    }
}

fn topic_list(topics: &[String]) -> String {
    match topics.is_empty() {
        true => "it has no channels".to_string(),
        false => format!("its topics: {}", topics.join(", ")),
    }
}

/// Where each table goes: OUT itself for one topic; for several, the topic's name inserted before the
/// `.csv` (`out.csv` -> `out.state.csv`, `out` -> `out.state.csv`).
pub fn output_paths(out: &Path, topics: &[Topic]) -> Vec<(Topic, PathBuf)> {
    if let [only] = topics {
        return vec![(*only, out.to_path_buf())];
    }
    let name = out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let stem = match name.len() > 4 && name[name.len() - 4..].eq_ignore_ascii_case(".csv") {
        true => &name[..name.len() - 4],
        false => name.as_str(),
    };
    topics.iter().map(|t| (*t, out.with_file_name(format!("{stem}.{}.csv", t.name())))).collect()
}

/// Export the log at `log` as CSV: see the module documentation and docs/export.md. A truncated log is
/// exported up to its last complete chunk and reported in [`ExportStats::truncated`] (not an error). On
/// an error the files this call created are removed.
pub fn export_csv(log: &Path, out: &Path, opts: &ExportOptions) -> Result<ExportStats, ExportError> {
    if opts.topics.is_empty() {
        return Err(ExportError::NoTopics);
    }
    let paths = output_paths(out, &opts.topics);
    if let Ok(log_real) = log.canonicalize() {
        for (_, p) in &paths {
            if p.canonicalize().is_ok_and(|p| p == log_real) {
                return Err(ExportError::SameFile { path: p.clone() });
            }
        }
    }
    let origin = time_origin(log)?;
    let mut tables: Vec<Table> = Vec::with_capacity(paths.len());
    let result = (|| {
        for (topic, path) in &paths {
            tables.push(Table::create(*topic, path.clone())?);
        }
        export_into(log, origin, &mut tables)
    })();
    match result {
        Ok(truncated) => {
            let mut files = Vec::with_capacity(tables.len());
            for t in tables {
                files.push(t.finish()?);
            }
            Ok(ExportStats { files, truncated })
        }
        Err(e) => {
            for t in tables {
                let path = t.path.clone();
                drop(t);
                let _ = std::fs::remove_file(path);
            }
            Err(e)
        }
    }
}

/// The t_ns that `t_s` counts from: the first `/rig/state` record's, or (a log without records) the first
/// timestamped message's. A short first pass, which ends at the first record (in the file's first chunk),
/// so that rows written before it (the law at the top of the file) get their `t_s` too without buffering.
/// Also where a file without `/rig/state` is told apart from a rig log.
fn time_origin(log: &Path) -> Result<u64, ExportError> {
    let mut topics = Vec::new();
    let mut first_any = None;
    for item in LogReader::open(log)?.without_timing() {
        match item? {
            LogItem::State(r) => return Ok(r.t_ns),
            LogItem::Channel { topic, .. } => topics.push(topic),
            LogItem::Event(LoggedEvent { t_ns, .. })
            | LogItem::Params(LoggedParams { t_ns, .. })
            | LogItem::Step(LoggedStep { t_ns, .. }) => {
                first_any.get_or_insert(t_ns);
            }
            _ => {}
        }
    }
    if !topics.iter().any(|t| t == "/rig/state") {
        return Err(ExportError::NotRigLog { path: log.to_path_buf(), topics });
    }
    Ok(first_any.unwrap_or(0))
}

/// The second, exporting pass. Returns the truncation, if any.
fn export_into(log: &Path, origin: u64, tables: &mut [Table]) -> Result<Option<String>, ExportError> {
    let want = |t: Topic| tables.iter().position(|x| x.topic == t);
    let (state, timing, events, params, experiment) =
        (want(Topic::State), want(Topic::Timing), want(Topic::Events), want(Topic::Params), want(Topic::Experiment));
    let mut reader = LogReader::open(log)?;
    if timing.is_none() {
        reader = reader.without_timing();
    }
    // The logger writes each cycle's timing right after its state: the timing row takes its t_ns.
    let mut last_state: Option<(u64, u64)> = None;
    let mut truncated = None;
    for item in reader {
        match item? {
            LogItem::State(r) => {
                last_state = Some((r.cycle, r.t_ns));
                if let Some(i) = state {
                    tables[i].row(|b| state_row(b, origin, &r))?;
                }
            }
            LogItem::Timing(t) => {
                if let Some(i) = timing {
                    let t_ns = last_state.filter(|(c, _)| *c == t.cycle).map(|(_, t_ns)| t_ns);
                    tables[i].row(|b| timing_row(b, origin, t_ns, &t))?;
                }
            }
            LogItem::Event(e) => {
                if let Some(i) = events {
                    tables[i].row(|b| event_row(b, origin, &e))?;
                }
            }
            LogItem::Params(p) => {
                if let Some(i) = params {
                    tables[i].row(|b| params_row(b, origin, &p))?;
                }
            }
            LogItem::Step(s) => {
                if let Some(i) = experiment {
                    tables[i].row(|b| step_row(b, origin, &s))?;
                }
            }
            LogItem::Truncated(why) => truncated = Some(why),
            LogItem::Channel { .. } | LogItem::Metadata { .. } | LogItem::Summary(_) => {}
        }
    }
    Ok(truncated)
}

/// One output file.
struct Table {
    topic: Topic,
    path: PathBuf,
    out: BufWriter<File>,
    line: String,
    rows: u64,
}

impl Table {
    fn create(topic: Topic, path: PathBuf) -> Result<Table, ExportError> {
        let file = File::create(&path).map_err(|error| ExportError::Create { path: path.clone(), error })?;
        let mut t = Table { topic, path, out: BufWriter::with_capacity(1 << 20, file), line: String::new(), rows: 0 };
        let header = format!("{}\n", topic.header());
        t.out.write_all(header.as_bytes()).map_err(|e| t.write_error(e))?;
        Ok(t)
    }

    fn write_error(&self, error: io::Error) -> ExportError {
        ExportError::Write { path: self.path.clone(), error }
    }

    /// Format one row (without its newline) with `f` and write it.
    fn row(&mut self, f: impl FnOnce(&mut String)) -> Result<(), ExportError> {
        self.line.clear();
        f(&mut self.line);
        self.line.push('\n');
        self.rows += 1;
        let Table { out, line, .. } = self;
        out.write_all(line.as_bytes()).map_err(|e| self.write_error(e))
    }

    fn finish(self) -> Result<ExportedFile, ExportError> {
        let Table { topic, path, out, rows, .. } = self;
        match out.into_inner() {
            Ok(file) => file.sync_all().map_err(|error| ExportError::Write { path: path.clone(), error })?,
            Err(e) => return Err(ExportError::Write { path, error: e.into_error() }),
        }
        Ok(ExportedFile { topic, path, rows })
    }
}

/// An `f64` that parses back to the same bits: shortest round-trip digits, plain notation for ordinary
/// magnitudes and exponent notation (`1.5e-7`) for tiny and huge ones (Rust's `{}` alone would spell
/// 1e-300 with 300 zeros). NaN, Inf and -Inf as MATLAB's `readtable` and pandas spell them.
pub fn push_f64(b: &mut String, x: f64) {
    if x.is_nan() {
        b.push_str("NaN");
    } else if x.is_infinite() {
        b.push_str(if x > 0.0 { "Inf" } else { "-Inf" });
    } else if x == 0.0 || (1e-5..1e16).contains(&x.abs()) {
        let _ = write!(b, "{x}");
    } else {
        let _ = write!(b, "{x:e}");
    }
}

/// A text field, quoted when it holds a comma, a quote or a line break (RFC 4180: quotes doubled). Line
/// breaks become spaces, so that every row is one line (MATLAB's `readtable` does not take them inside
/// fields).
pub fn push_text(b: &mut String, s: &str) {
    if !s.contains([',', '"', '\n', '\r']) && s.trim() == s {
        b.push_str(s);
        return;
    }
    b.push('"');
    for c in s.chars() {
        match c {
            '"' => b.push_str("\"\""),
            '\n' | '\r' => b.push(' '),
            c => b.push(c),
        }
    }
    b.push('"');
}

/// The `t_s` and `t_ns` columns: seconds since the origin, and the raw ns. The runners log the law and
/// the start event before the first sample with t_ns = 0, which means "at the start", not "hours before
/// the first sample of a clock counting from boot": those get t_s = 0.
fn push_time(b: &mut String, origin: u64, t_ns: u64) {
    let t_s = match t_ns {
        0 => 0.0,
        _ => (i128::from(t_ns) - i128::from(origin)) as f64 / 1e9,
    };
    push_f64(b, t_s);
    let _ = write!(b, ",{t_ns}");
}

/// The word of a signal status, as in `rig.SignalStatus`.
pub fn status_name(s: SignalStatus) -> &'static str {
    match s {
        SignalStatus::Fresh => "fresh",
        SignalStatus::Stale => "stale",
        SignalStatus::OutOfRange => "out-of-range",
        SignalStatus::Missing => "missing",
    }
}

/// The word of a fail-safe cause, `none` for none.
pub fn cause_name(c: Option<FailCause>) -> &'static str {
    c.map_or("none", FailCause::name)
}

fn level_name(l: Level) -> &'static str {
    match l {
        Level::Debug => "debug",
        Level::Info => "info",
        Level::Warning => "warning",
        Level::Error => "error",
        Level::Fatal => "fatal",
    }
}

fn state_row(b: &mut String, origin: u64, r: &Record) {
    push_time(b, origin, r.t_ns);
    let _ = write!(b, ",{}", r.cycle);
    for x in [r.a_base, r.a_mass, r.x_rel, r.force] {
        b.push(',');
        push_f64(b, x);
    }
    for s in r.status {
        b.push(',');
        b.push_str(status_name(s));
    }
    let s = &r.states;
    let _ = write!(b, ",{}", s.t_ns);
    for x in [s.x_rel, s.v_rel, s.v_mass, s.v_base, s.a_mass] {
        b.push(',');
        push_f64(b, x);
    }
    let law = controllers::laws::LAW_NAMES.get(usize::from(r.law_id)).copied().unwrap_or("unknown");
    let (valid, branch) = (u8::from(s.valid), r.branch.name());
    let _ = write!(b, ",{},{},{},{},{valid},{},{law},{branch}", s.sx, s.sv, s.s_vmass, s.s_vbase, r.law_id);
    for x in [r.fraction, r.requested_a, r.current_a] {
        b.push(',');
        push_f64(b, x);
    }
    let _ = write!(
        b,
        ",{},{},{},{}",
        cause_name(r.fail_safe),
        u8::from(r.read_failed),
        cause_name(r.external_fault),
        u8::from(r.write_failed)
    );
    // Added after the first release: at the end, so the older columns keep their positions.
    b.push(',');
    push_f64(b, r.a_unsprung);
    b.push(',');
    b.push_str(status_name(r.a_unsprung_status));
    // Empty cells when absent (read as NaN / missing, as the timing table's gaps).
    b.push(',');
    if let Some(c) = r.frame_counter {
        let _ = write!(b, "{c}");
    }
    b.push(',');
    if let Some(l) = r.sync_latency_ns {
        let _ = write!(b, "{l}");
    }
}

fn timing_row(b: &mut String, origin: u64, t_ns: Option<u64>, t: &Timing) {
    match t_ns {
        Some(t_ns) => push_time(b, origin, t_ns),
        // No state of this cycle just before it (not something rig writes): empty cells, read as NaN.
        None => b.push(','),
    }
    let _ = write!(
        b,
        ",{},{},{},{},{},{},{},{}",
        t.cycle,
        t.deadline_ns,
        t.woke_ns,
        t.end_ns,
        t.latency_ns(),
        t.exec_ns(),
        t.overruns,
        t.missed
    );
}

fn event_row(b: &mut String, origin: u64, e: &LoggedEvent) {
    push_time(b, origin, e.t_ns);
    let _ = write!(b, ",{},{},", e.cycle, level_name(e.level));
    push_text(b, &e.text);
}

fn params_row(b: &mut String, origin: u64, p: &LoggedParams) {
    push_time(b, origin, p.t_ns);
    let _ = write!(b, ",{},{},{}", p.cycle, p.law.name(), p.law.id());
    // fraction, beta, gamma, delta_m: empty where the law has no such parameter.
    let (fraction, beta, gamma, delta_m) = match p.law {
        LawKind::Passive { fraction } => (Some(fraction), None, None, None),
        LawKind::RakhejaSankar { beta } | LawKind::Skyhook { beta } | LawKind::Groundhook { beta } => {
            (None, Some(beta), None, None)
        }
        LawKind::Nrs { beta, gamma } => (None, Some(beta), Some(gamma), None),
        LawKind::Lrd { delta_m, beta } => (None, Some(beta), None, Some(delta_m)),
        // Its parameters are a structure (C range, sets, rule tables): in the MCAP's /rig/params.
        LawKind::Fuzzy(_) => (None, None, None, None),
    };
    for v in [fraction, beta, gamma, delta_m] {
        b.push(',');
        if let Some(v) = v {
            push_f64(b, v);
        }
    }
}

fn step_row(b: &mut String, origin: u64, s: &LoggedStep) {
    push_time(b, origin, s.t_ns);
    let phase = match s.phase {
        StepPhase::Start => "start",
        StepPhase::End => "end",
        StepPhase::Aborted => "aborted",
    };
    let _ = write!(b, ",{},{phase},{},{},", s.cycle, s.index, s.steps);
    push_text(b, &s.label);
}

/// `rig export`: write the tables, list them on stdout, warn on stderr about a truncated log.
pub fn run(a: &ExportArgs) -> anyhow::Result<()> {
    let opts = ExportOptions { topics: Topic::parse_list(&a.topics)? };
    let stats = export_csv(&a.log, &a.csv, &opts)?;
    for f in &stats.files {
        println!("{}: {} rows ({})", f.path.display(), f.rows, f.topic.name());
    }
    if let Some(why) = &stats.truncated {
        eprintln!(
            "rig export: warning: {} is truncated ({why}); exported everything up to its last complete chunk",
            a.log.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_and_stay_short() {
        let cases = [0.0, -0.0, 0.1, -1.5, 1e-5, 9.99e-6, 1e-300, f64::MIN_POSITIVE, 5e-324, 1e15, 1e16, f64::MAX];
        for x in cases {
            let mut b = String::new();
            push_f64(&mut b, x);
            assert_eq!(b.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{x:e} -> {b}");
            assert!(b.len() < 25, "{b}");
        }
        let spell = |x: f64| {
            let mut b = String::new();
            push_f64(&mut b, x);
            b
        };
        assert_eq!([spell(f64::NAN), spell(f64::INFINITY), spell(f64::NEG_INFINITY)], ["NaN", "Inf", "-Inf"]);
        assert_eq!([spell(0.25), spell(1e-7), spell(-0.0)], ["0.25", "1e-7", "-0"]);
    }

    #[test]
    fn texts_are_quoted_when_needed() {
        let q = |s: &str| {
            let mut b = String::new();
            push_text(&mut b, s);
            b
        };
        assert_eq!(q("fail-safe: bad-sample"), "fail-safe: bad-sample");
        assert_eq!(q("a, b"), "\"a, b\"");
        assert_eq!(q("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(q("two\nlines"), "\"two lines\"");
        assert_eq!(q(" padded"), "\" padded\"");
    }

    #[test]
    fn output_names() {
        let p = |out: &str, t: &[Topic]| -> Vec<String> {
            output_paths(Path::new(out), t).into_iter().map(|(_, p)| p.display().to_string()).collect()
        };
        assert_eq!(p("d/out.csv", &[Topic::Events]), ["d/out.csv"]);
        assert_eq!(p("d/out.csv", &[Topic::State, Topic::Events]), ["d/out.state.csv", "d/out.events.csv"]);
        assert_eq!(p("run.CSV", &[Topic::State, Topic::Timing]), ["run.state.csv", "run.timing.csv"]);
        assert_eq!(p("run", &[Topic::State, Topic::Timing]), ["run.state.csv", "run.timing.csv"]);
    }

    #[test]
    fn topic_lists() {
        assert_eq!(Topic::parse_list("state").unwrap(), [Topic::State]);
        assert_eq!(Topic::parse_list("events, state,events").unwrap(), [Topic::Events, Topic::State]);
        assert_eq!(Topic::parse_list("all").unwrap(), Topic::ALL);
        let e = Topic::parse_list("state,foo").unwrap_err().to_string();
        assert!(e.contains("\"foo\"") && e.contains("timing, events, params, experiment"), "{e}");
        assert!(Topic::parse_list("").is_err());
    }
}

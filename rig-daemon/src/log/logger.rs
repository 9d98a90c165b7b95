//! The logger thread: drains the RT channel into MCAP files, flushes chunks on a timer, rotates, survives
//! write errors, reports drops, and keeps the timing histograms.

use std::fs::OpenOptions;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use controllers::LawKind;
use crossbeam_channel::{Receiver, TryRecvError};
use prost::Message;

use super::codec;
use super::control::{CommandRx, LogCommand, LogHandle};
use super::file::{Chan, DiskFault, Header, LogFile};
use super::naming::file_path;
use super::proto::rig::experiment_step::Phase;
use super::{LogConfig, LogError, LogSink};
use crate::events::{Level, LogMsg};
use crate::histogram::Histogram;

/// What a log records about the run, in every file's "config" metadata record.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RunInfo {
    /// The configuration, as TOML text.
    pub config_toml: String,
    /// Control period, ns.
    pub period_ns: u64,
    /// Backend name (e.g. `sim`, `comedi`).
    pub backend: String,
    /// Wall-clock time of the start, ns since the Unix epoch (names the files).
    pub started_unix_ns: u64,
    /// The expanded experiment plan as JSON (`experiment::PlanSpec`), empty when none runs.
    pub experiment_json: String,
    /// The plan file as written, empty when none runs.
    pub experiment_toml: String,
}

/// What the logger has done so far.
#[derive(Debug, Clone, Default)]
pub struct LogStats {
    /// Files created, in order.
    pub files: Vec<PathBuf>,
    /// MCAP messages committed to files (flushed chunks).
    pub messages_written: u64,
    /// Bytes handed to the OS.
    pub bytes_written: u64,
    /// RT messages dropped because the channel was full (or the logger was gone).
    pub dropped: u64,
    /// Failed write, close or open attempts.
    pub write_errors: u64,
    /// RT messages received but lost to write errors (including the unflushed chunk of a failed file).
    pub lost_after_error: u64,
    /// Files closed because of `rotate_bytes` or `rotate_s`.
    pub rotations: u64,
    /// RT messages not written because recording was off (`rig ctl stop-recording`).
    pub unrecorded: u64,
    /// Wake latency (woke - deadline) of the cycles received, ns. None without real-time timing.
    pub latency: Option<Histogram>,
    /// Execution time (end - woke) of the cycles received, ns. None without real-time timing.
    pub exec: Option<Histogram>,
}

/// Counters shared by the logger thread, the sinks and [`Logger::stats`].
#[derive(Default)]
pub(crate) struct Shared {
    pub dropped: Arc<AtomicU64>,
    messages_written: AtomicU64,
    bytes_written: Arc<AtomicU64>,
    write_errors: AtomicU64,
    lost_after_error: AtomicU64,
    rotations: AtomicU64,
    pub(crate) unrecorded: AtomicU64,
    shutdown: AtomicBool,
    files: Mutex<Vec<PathBuf>>,
    pub(crate) histograms: Mutex<Option<(Histogram, Histogram)>>,
    /// True while a file is being written (recording on and no write-error episode).
    pub(crate) recording: AtomicBool,
    /// The file being written.
    pub(crate) current: Mutex<Option<PathBuf>>,
}

/// The step labels of an expanded plan (JSON), empty without one.
fn step_labels(json: &str) -> Vec<String> {
    match json.is_empty() {
        true => Vec::new(),
        false => serde_json::from_str::<crate::experiment::PlanSpec>(json)
            .map(|p| p.steps.into_iter().map(|s| s.label).collect())
            .unwrap_or_default(),
    }
}

fn hist_option(h: &Histogram) -> Option<Histogram> {
    (h.count() > 0).then(|| h.clone())
}

impl Shared {
    fn stats(&self) -> LogStats {
        let (latency, exec) = match &*self.histograms.lock().unwrap_or_else(|e| e.into_inner()) {
            Some((l, e)) => (hist_option(l), hist_option(e)),
            None => (None, None),
        };
        LogStats {
            files: self.files.lock().unwrap_or_else(|e| e.into_inner()).clone(),
            messages_written: self.messages_written.load(Ordering::Relaxed),
            bytes_written: self.bytes_written.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
            write_errors: self.write_errors.load(Ordering::Relaxed),
            lost_after_error: self.lost_after_error.load(Ordering::Relaxed),
            rotations: self.rotations.load(Ordering::Relaxed),
            unrecorded: self.unrecorded.load(Ordering::Relaxed),
            latency,
            exec,
        }
    }
}

/// How often the logger looks at the channel when it is idle. The RT side never wakes it (a wake-up
/// would be a system call in `push`); at 2 kHz this is 10 records per look.
const POLL: Duration = Duration::from_millis(5);
/// Most messages handled between two looks at the clock.
const BATCH: usize = 4096;
/// Retry period after a write error.
const RETRY: Duration = Duration::from_secs(2);
/// Shortest time between two "dropped N records" events.
const DROP_REPORT: Duration = Duration::from_secs(1);

/// The running logger. Dropping it without [`Logger::finish`] finishes it too.
pub struct Logger {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<(Histogram, Histogram)>>,
    commands: crossbeam_channel::Sender<LogCommand>,
}

impl Logger {
    /// Create the directory if missing, open the first file, write header, schemas, channels and the
    /// "config" metadata record, and spawn the logger thread. `cfg.enabled` is the caller's to check: a run
    /// with logging off uses [`LogSink::disabled`] and no logger.
    pub fn start(cfg: &LogConfig, info: RunInfo) -> Result<(Logger, LogSink), LogError> {
        Self::start_with_fault(cfg, info, None)
    }

    /// [`Logger::start`] with injected disk faults (a full or a slow disk, see [`DiskFault`]).
    #[doc(hidden)]
    pub fn start_with_fault(
        cfg: &LogConfig,
        info: RunInfo,
        fault: Option<Arc<DiskFault>>,
    ) -> Result<(Logger, LogSink), LogError> {
        cfg.validate()?;
        std::fs::create_dir_all(&cfg.dir).map_err(|error| LogError::CreateDir { path: cfg.dir.clone(), error })?;
        let shared = Arc::new(Shared::default());
        let (tx, rx) = crossbeam_channel::bounded(cfg.channel_capacity);
        let (commands, ctl) = crossbeam_channel::bounded(4);
        let mut worker = Worker::new(cfg.clone(), info, rx, shared.clone(), fault, ctl);
        worker.open("start", None).map_err(|(path, reason)| LogError::Open { path, reason })?;
        let thread =
            std::thread::Builder::new().name("rig-log".into()).spawn(move || worker.run()).map_err(LogError::Spawn)?;
        let sink = LogSink::new(tx, shared.dropped.clone());
        Ok((Logger { shared, thread: Some(thread), commands }, sink))
    }

    /// A handle for the control socket: recording on/off, experiments, live figures.
    pub fn handle(&self) -> LogHandle {
        LogHandle::new(self.commands.clone(), self.shared.clone())
    }

    /// Live counters, from any thread. The histograms are as of the last flush.
    pub fn stats(&self) -> LogStats {
        self.shared.stats()
    }

    /// Drain everything queued, write the summary and index, close the file, join the thread. Works
    /// whether or not the RT thread (and its sink) is still there: it only stops pushing to the logger.
    pub fn finish(mut self) -> LogStats {
        self.stop()
    }

    fn stop(&mut self) -> LogStats {
        self.shared.shutdown.store(true, Ordering::SeqCst);
        let mut stats = self.shared.stats();
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            match t.join() {
                Ok((latency, exec)) => {
                    stats = self.shared.stats();
                    stats.latency = hist_option(&latency);
                    stats.exec = hist_option(&exec);
                }
                Err(_) => eprintln!("rig: the logger thread panicked; the last log file may lack its summary"),
            }
        }
        stats
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.stop();
        }
    }
}

/// A write-error episode.
struct Failure {
    next_retry: Instant,
    lost: u64,
    first_cycle: Option<u64>,
    last_cycle: u64,
    path: PathBuf,
    error: String,
}

struct Worker {
    cfg: LogConfig,
    info: RunInfo,
    rx: Receiver<LogMsg>,
    shared: Arc<Shared>,
    fault: Option<Arc<DiskFault>>,
    ctl: CommandRx,
    /// Recording switched off by the operator: no file, messages counted as unrecorded.
    paused: bool,
    /// The experiment in `info` was started from the control socket: its end closes its file.
    live_experiment: bool,
    zstd_level: u32,
    chunk_size: u64,
    start: Instant,
    next_seq: u64,
    files_opened: u64,
    file: Option<LogFile>,
    failure: Option<Failure>,
    last_params: Option<(u64, u64, LawKind)>,
    last_cycle: u64,
    last_t_ns: u64,
    last_flush: Instant,
    last_drop_check: Instant,
    drops_reported: u64,
    latency: Histogram,
    exec: Histogram,
    buf: Vec<u8>,
    /// Labels of the experiment's steps (empty without one).
    step_labels: Vec<String>,
}

impl Worker {
    fn new(
        cfg: LogConfig,
        info: RunInfo,
        rx: Receiver<LogMsg>,
        shared: Arc<Shared>,
        fault: Option<Arc<DiskFault>>,
        ctl: CommandRx,
    ) -> Worker {
        let now = Instant::now();
        // Uncompressed chunk target: 1 MiB, or less when files are small (rotation happens at a chunk
        // boundary, so a chunk should be well below the file size limit).
        let chunk_size = match cfg.rotate_bytes {
            0 => 1 << 20,
            b => (b / 2).clamp(4096, 1 << 20),
        };
        let step_labels = step_labels(&info.experiment_json);
        Worker {
            step_labels,
            ctl,
            paused: false,
            live_experiment: false,
            zstd_level: cfg.zstd_level as u32,
            chunk_size,
            cfg,
            info,
            rx,
            shared,
            fault,
            start: now,
            next_seq: 0,
            files_opened: 0,
            file: None,
            failure: None,
            last_params: None,
            last_cycle: 0,
            last_t_ns: 0,
            last_flush: now,
            last_drop_check: now,
            drops_reported: 0,
            latency: Histogram::new(),
            exec: Histogram::new(),
            buf: Vec::with_capacity(512),
        }
    }

    fn run(mut self) -> (Histogram, Histogram) {
        loop {
            // Read the flag before draining: whatever was queued before finish() set it gets written.
            let stopping = self.shared.shutdown.load(Ordering::SeqCst);
            while let Ok(c) = self.ctl.try_recv() {
                self.command(c);
            }
            let mut empty = false;
            for _ in 0..BATCH {
                match self.rx.try_recv() {
                    Ok(msg) => self.handle(msg),
                    Err(TryRecvError::Empty | TryRecvError::Disconnected) => {
                        empty = true;
                        break;
                    }
                }
            }
            let last = stopping && empty;
            self.tick(Instant::now(), last);
            if last {
                break;
            }
            if empty {
                std::thread::park_timeout(POLL);
            }
        }
        if let Some(f) = self.file.take() {
            self.close(f);
        }
        self.publish_file();
        // Anything a still-running RT thread pushed after the last drain is not in a file: count it as
        // dropped (once the receiver is gone, push() counts its own drops).
        let late = self.rx.try_iter().count() as u64;
        self.shared.dropped.fetch_add(late, Ordering::Relaxed);
        self.publish_histograms();
        (self.latency, self.exec)
    }

    fn handle(&mut self, msg: LogMsg) {
        if let Some(f) = self.file.as_mut() {
            let cycle = match &msg {
                LogMsg::Cycle(r, _) => r.cycle,
                LogMsg::Event(e) => e.cycle,
                LogMsg::Params { cycle, .. } | LogMsg::Step { cycle, .. } | LogMsg::PlanEnd { cycle, .. } => *cycle,
            };
            f.first_pending.get_or_insert(cycle);
            f.first_cycle.get_or_insert(cycle);
        }
        match msg {
            LogMsg::Cycle(r, t) => {
                self.last_cycle = r.cycle;
                self.last_t_ns = r.t_ns;
                // Lockstep runs log zero timing (only the cycle index is set).
                let timed = t.deadline_ns != 0 || t.woke_ns != 0;
                if timed {
                    self.latency.record(t.latency_ns());
                    self.exec.record(t.exec_ns() as i64);
                }
                if self.file.is_none() {
                    return self.lost(r.cycle);
                }
                codec::state(&r).encode(&mut self.buf).expect("a Vec grows");
                self.write(Chan::State, r.cycle, r.t_ns);
                // Untimed cycles (lockstep, replay) have nothing to say on /rig/timing.
                if timed {
                    codec::timing(&t).encode(&mut self.buf).expect("a Vec grows");
                    self.write(Chan::Timing, r.cycle, r.t_ns);
                }
                if let Some(f) = self.file.as_mut() {
                    f.pending_msgs += 1;
                    if timed {
                        f.latency.record(t.latency_ns());
                        f.exec.record(t.exec_ns() as i64);
                    }
                    // Checked per cycle (an atomic load): a file ends at the first chunk past the limit.
                    if self.cfg.rotate_bytes > 0 && f.bytes() >= self.cfg.rotate_bytes {
                        self.rotate(format!("size limit {} bytes reached", self.cfg.rotate_bytes));
                    }
                }
            }
            LogMsg::Event(e) => {
                if self.file.is_none() {
                    return self.lost(e.cycle);
                }
                codec::event(&e).encode(&mut self.buf).expect("a Vec grows");
                self.write(Chan::Events, e.cycle, e.t_ns);
                self.count_pending();
            }
            LogMsg::Step { index, cycle, t_ns } => {
                if self.file.is_none() {
                    return self.lost(cycle);
                }
                let label = self.step_labels.get(index as usize).cloned().unwrap_or_default();
                let steps = self.step_labels.len() as u32;
                let text = format!("experiment step {}/{steps}: {label}", index + 1);
                codec::experiment(cycle, t_ns, index, steps, label, Phase::Start)
                    .encode(&mut self.buf)
                    .expect("a Vec grows");
                self.write(Chan::Experiment, cycle, t_ns);
                codec::log(t_ns, Level::Info, text).encode(&mut self.buf).expect("a Vec grows");
                self.write(Chan::Events, cycle, t_ns);
                self.count_pending();
            }
            LogMsg::PlanEnd { index, cycle, t_ns, completed } => {
                if self.file.is_none() {
                    return self.lost(cycle);
                }
                let steps = self.step_labels.len() as u32;
                let (phase, level, text) = if completed {
                    (Phase::End, Level::Info, format!("experiment complete: {steps} steps"))
                } else {
                    let label = self.step_labels.get(index.saturating_sub(1) as usize).cloned().unwrap_or_default();
                    (Phase::Aborted, Level::Warning, format!("experiment stopped during step {index}/{steps}: {label}"))
                };
                codec::experiment(cycle, t_ns, index, steps, String::new(), phase)
                    .encode(&mut self.buf)
                    .expect("a Vec grows");
                self.write(Chan::Experiment, cycle, t_ns);
                codec::log(t_ns, level, text).encode(&mut self.buf).expect("a Vec grows");
                self.write(Chan::Events, cycle, t_ns);
                self.count_pending();
                if self.live_experiment {
                    // The experiment's file ends with it; the run goes on in a file without a plan.
                    self.live_experiment = false;
                    self.info.experiment_json.clear();
                    self.info.experiment_toml.clear();
                    self.step_labels.clear();
                    self.rotate(if completed { "experiment complete" } else { "experiment stopped" }.into());
                }
            }
            LogMsg::Params { cycle, t_ns, law } => {
                self.last_params = Some((cycle, t_ns, law));
                if self.file.is_none() {
                    return self.lost(cycle);
                }
                codec::params(cycle, t_ns, &law).encode(&mut self.buf).expect("a Vec grows");
                self.write(Chan::Params, cycle, t_ns);
                self.count_pending();
            }
        }
    }

    fn count_pending(&mut self) {
        if let Some(f) = self.file.as_mut() {
            f.pending_msgs += 1;
        }
    }

    /// Write the encoded message in `buf` (and clear it). A failure starts (or continues) an episode.
    fn write(&mut self, chan: Chan, cycle: u64, t_ns: u64) {
        if let Some(f) = self.file.as_mut() {
            if let Err(e) = f.write(chan, cycle, t_ns, &self.buf) {
                self.fail(e, 1, cycle);
            }
        }
        self.buf.clear();
    }

    /// An event the logger itself writes (at the last sample time seen).
    fn note(&mut self, level: Level, text: String) {
        if self.file.is_some() {
            codec::log(self.last_t_ns, level, text).encode(&mut self.buf).expect("a Vec grows");
            self.write(Chan::Events, self.last_cycle, self.last_t_ns);
        }
    }

    fn lost(&mut self, cycle: u64) {
        if self.paused {
            self.shared.unrecorded.fetch_add(1, Ordering::Relaxed);
            return;
        }
        self.shared.lost_after_error.fetch_add(1, Ordering::Relaxed);
        if let Some(f) = self.failure.as_mut() {
            f.lost += 1;
            f.first_cycle.get_or_insert(cycle);
            f.last_cycle = cycle;
        }
    }

    /// Timers: drop reports, retries, rotation by time, flushes. `last` is the final call before close.
    fn tick(&mut self, now: Instant, last: bool) {
        // Drops: the RT thread cannot report them (its channel is full), so the logger does.
        if self.file.is_some() && (last || now.duration_since(self.last_drop_check) >= DROP_REPORT) {
            self.last_drop_check = now;
            let dropped = self.shared.dropped.load(Ordering::Relaxed);
            if dropped > self.drops_reported {
                let n = dropped - self.drops_reported;
                self.drops_reported = dropped;
                self.note(Level::Warning, format!("dropped {n} records (channel full)"));
            }
        }
        if self.failure.is_some() && !self.paused {
            if !last && now >= self.failure.as_ref().map_or(now, |f| f.next_retry) {
                self.retry();
            }
            return;
        }
        let Some(f) = self.file.as_ref() else { return };
        let rotate = if self.cfg.rotate_bytes > 0 && f.bytes() >= self.cfg.rotate_bytes {
            Some(format!("size limit {} bytes reached", self.cfg.rotate_bytes))
        } else if self.cfg.rotate_s > 0.0 && now.duration_since(f.opened).as_secs_f64() >= self.cfg.rotate_s {
            Some(format!("time limit {} s reached", self.cfg.rotate_s))
        } else {
            None
        };
        if let (Some(why), false) = (rotate, last) {
            return self.rotate(why);
        }
        if now.duration_since(self.last_flush) >= Duration::from_millis(self.cfg.flush_interval_ms) {
            self.flush(now);
        }
    }

    fn flush(&mut self, now: Instant) {
        self.last_flush = now;
        let Some(f) = self.file.as_mut() else { return };
        // One fstat per flush interval: a deleted file (or log directory) takes every write with it.
        if f.unlinked() {
            return self.removed();
        }
        if f.pending_mcap == 0 {
            return;
        }
        match f.flush() {
            Ok(n) => {
                self.shared.messages_written.fetch_add(n, Ordering::Relaxed);
                self.publish_histograms();
            }
            Err(e) => self.fail(e, 0, 0),
        }
    }

    fn publish_histograms(&self) {
        *self.shared.histograms.lock().unwrap_or_else(|e| e.into_inner()) =
            Some((self.latency.clone(), self.exec.clone()));
    }

    fn close(&mut self, f: LogFile) -> bool {
        let path = f.path.clone();
        match f.close() {
            Ok(n) => {
                self.shared.messages_written.fetch_add(n, Ordering::Relaxed);
                true
            }
            Err(e) => {
                self.shared.messages_written.fetch_add(e.committed, Ordering::Relaxed);
                self.episode(path, e.error, e.lost);
                false
            }
        }
    }

    /// Tell the control socket which file is being written.
    fn publish_file(&self) {
        let path = self.file.as_ref().map(|f| f.path.clone());
        self.shared.recording.store(path.is_some(), Ordering::Relaxed);
        *self.shared.current.lock().unwrap_or_else(|e| e.into_inner()) = path;
    }

    /// Carry out a command of the control socket and answer it.
    fn command(&mut self, c: LogCommand) {
        // What was queued before the command was sent belongs to the file before it (the
        // operator's own request event among it); the channel is bounded, so this ends.
        for _ in 0..self.rx.len() {
            match self.rx.try_recv() {
                Ok(msg) => self.handle(msg),
                Err(_) => break,
            }
        }
        let (answer, ack) = match c {
            LogCommand::Recording { on: false, ack } => {
                if let Some(f) = self.file.take() {
                    let path = f.path.clone();
                    self.note(Level::Info, "recording stopped (control socket)".into());
                    if self.close(f) {
                        eprintln!("rig: recording stopped; {} is complete", path.display());
                    }
                }
                // A write-error episode ends here too: nothing is retried until recording starts.
                self.failure = None;
                self.paused = true;
                (Ok(None), ack)
            }
            LogCommand::Recording { on: true, ack } => {
                if self.paused {
                    self.paused = false;
                    if let Err((path, e)) = self.open("recording started (control socket)", None) {
                        self.episode(path, e, (0, None));
                    }
                }
                (self.current_or_error(), ack)
            }
            LogCommand::Experiment { json, toml, ack } => {
                self.step_labels = step_labels(&json);
                self.info.experiment_json = json;
                self.info.experiment_toml = toml;
                self.live_experiment = true;
                if self.paused {
                    self.paused = false;
                    if let Err((path, e)) = self.open("experiment started (control socket)", None) {
                        self.episode(path, e, (0, None));
                    }
                } else if self.file.is_some() {
                    self.rotate("experiment started (control socket)".into());
                }
                // In a write-error episode the retry opens a file with the plan's metadata.
                (self.current_or_error(), ack)
            }
        };
        self.publish_file();
        let _ = ack.send(answer);
    }

    fn current_or_error(&self) -> Result<Option<PathBuf>, String> {
        match (&self.file, &self.failure) {
            (Some(f), _) => Ok(Some(f.path.clone())),
            (None, Some(e)) => {
                Err(format!("the log cannot be written ({}); retrying every {} s", e.error, RETRY.as_secs()))
            }
            (None, None) => Ok(None),
        }
    }

    fn rotate(&mut self, why: String) {
        let Some(old) = self.file.take() else { return };
        let old_path = old.path.clone();
        if !self.close(old) {
            self.publish_file();
            return;
        }
        self.shared.rotations.fetch_add(1, Ordering::Relaxed);
        let reason = format!("rotation: {why}");
        match self.open(&reason, Some(&old_path)) {
            Ok(()) => {
                let name = old_path.file_name().unwrap_or_default().to_string_lossy().into_owned();
                self.note(Level::Info, format!("log rotated ({why}); continues {name}"));
            }
            Err((path, e)) => self.episode(path, e, (0, None)),
        }
    }

    /// The current file was deleted under the logger (e.g. `rm -r` of the log directory): what it held
    /// is gone. Count it all as lost and open a new file (recreating the directory) at once.
    fn removed(&mut self) {
        let Some(f) = self.file.take() else { return };
        self.publish_file();
        let path = f.path.clone();
        let (committed, file_first) = (f.committed_msgs, f.first_cycle);
        let (pending, first) = f.abandon();
        let error = format!("{} was deleted while being written (its directory removed?)", path.display());
        // Flushed messages went too: the range of cycles lost starts with the file's first.
        self.episode(path, error, (committed + pending, if committed > 0 { file_first } else { first }));
        // Retry now rather than after the usual pause: the disk itself is fine.
        if let Some(f) = self.failure.as_mut() {
            f.next_retry = Instant::now();
        }
    }

    /// The current file failed (`extra` RT messages lost besides its unflushed ones, at `cycle`).
    fn fail(&mut self, error: String, extra: u64, cycle: u64) {
        let Some(f) = self.file.take() else { return };
        self.publish_file();
        let path = f.path.clone();
        let (lost, first) = f.abandon();
        self.episode(path, error, (lost + extra, first.or((extra > 0).then_some(cycle))));
    }

    /// Count a failure; the first of an episode goes to stderr (the journal under systemd).
    fn episode(&mut self, path: PathBuf, error: String, (lost, first_cycle): (u64, Option<u64>)) {
        self.shared.write_errors.fetch_add(1, Ordering::Relaxed);
        self.shared.lost_after_error.fetch_add(lost, Ordering::Relaxed);
        let next_retry = Instant::now() + RETRY;
        match self.failure.as_mut() {
            Some(f) => {
                f.lost += lost;
                f.next_retry = next_retry;
                f.first_cycle = f.first_cycle.or(first_cycle);
            }
            None => {
                eprintln!(
                    "rig: writing the log {} failed: {error}; the control loop goes on, log messages are counted \
                     as lost, and a new file is tried every {} s",
                    path.display(),
                    RETRY.as_secs()
                );
                self.failure =
                    Some(Failure { next_retry, lost, first_cycle, last_cycle: self.last_cycle, path, error });
            }
        }
    }

    fn retry(&mut self) {
        let prev = self.failure.as_ref().map(|f| f.path.clone());
        match self.open("after a write error", prev.as_deref()) {
            Ok(()) => {
                let f = self.failure.take().expect("in an episode");
                let cycles = match f.first_cycle {
                    Some(a) => format!(" (cycles {a}..={})", f.last_cycle),
                    None => String::new(),
                };
                let name = f.path.file_name().unwrap_or_default().to_string_lossy().into_owned();
                let path = self.file.as_ref().map(|f| f.path.display().to_string()).unwrap_or_default();
                eprintln!("rig: logging resumed in {path}; {} log messages were lost", f.lost);
                self.note(
                    Level::Error,
                    format!("log write error: lost {} messages{cycles} after {name} failed: {}", f.lost, f.error),
                );
            }
            Err((path, error)) => self.episode(path, error, (0, None)),
        }
    }

    /// Open the next file (never an existing one) and write its header; then repeat the law in force.
    fn open(&mut self, reason: &str, previous: Option<&Path>) -> Result<(), (PathBuf, String)> {
        let _ = std::fs::create_dir_all(&self.cfg.dir);
        let unix_ns = self.info.started_unix_ns.saturating_add(self.start.elapsed().as_nanos() as u64);
        let (path, file) = loop {
            let path = file_path(&self.cfg.dir, &self.cfg.prefix, unix_ns, self.next_seq);
            self.next_seq += 1;
            match OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(f) => break (path, f),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && self.next_seq < 100_000 => continue,
                Err(e) => return Err((path, e.to_string())),
            }
        };
        let header = Header { info: &self.info, index: self.files_opened, reason, previous };
        let fault = self.fault.clone();
        let total = self.shared.bytes_written.clone();
        match LogFile::create(path.clone(), file, fault, total, self.zstd_level, self.chunk_size, &header) {
            Ok(f) => {
                self.files_opened += 1;
                self.shared.files.lock().unwrap_or_else(|e| e.into_inner()).push(path);
                self.file = Some(f);
                self.publish_file();
                self.last_flush = Instant::now();
                if let Some((cycle, t_ns, law)) = self.last_params {
                    codec::params(cycle, t_ns, &law).encode(&mut self.buf).expect("a Vec grows");
                    self.write(Chan::Params, cycle, t_ns);
                }
                Ok(())
            }
            Err(e) => {
                let _ = std::fs::remove_file(&path);
                Err((path, e))
            }
        }
    }
}

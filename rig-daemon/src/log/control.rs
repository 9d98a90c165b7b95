//! Commands to the logger thread from the control socket: recording on and off, and an experiment
//! started while the loop runs (which gets a file of its own). The RT thread never uses these.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender};

use super::logger::Shared;
use crate::histogram::Histogram;

/// How long a command waits for the logger to carry it out.
const ACK: Duration = Duration::from_secs(3);

/// What the logger should do; `ack` gets the file now written to (None when recording is off) or why not.
pub(crate) enum LogCommand {
    Recording { on: bool, ack: Sender<Result<Option<PathBuf>, String>> },
    Experiment { json: String, toml: String, ack: Sender<Result<Option<PathBuf>, String>> },
}

/// The control thread's handle on the logger.
#[derive(Clone)]
pub struct LogHandle {
    tx: Option<Sender<LogCommand>>,
    shared: Option<Arc<Shared>>,
}

impl LogHandle {
    pub(crate) fn new(tx: Sender<LogCommand>, shared: Arc<Shared>) -> LogHandle {
        LogHandle { tx: Some(tx), shared: Some(shared) }
    }

    /// The handle of a run without a logger (`log.enabled = false`): every command is refused.
    pub fn disabled() -> LogHandle {
        LogHandle { tx: None, shared: None }
    }

    fn ask(
        &self,
        make: impl FnOnce(Sender<Result<Option<PathBuf>, String>>) -> LogCommand,
    ) -> Result<Option<PathBuf>, String> {
        let tx = self.tx.as_ref().ok_or("logging is off in this daemon's config (log.enabled = false)")?;
        let (ack, answer) = crossbeam_channel::bounded(1);
        tx.send(make(ack)).map_err(|_| "the logger has stopped".to_string())?;
        answer.recv_timeout(ACK).map_err(|_| format!("the logger did not answer within {} s", ACK.as_secs()))?
    }

    /// Start (a new file) or stop (the file is closed, complete) recording; the file now written to.
    pub fn set_recording(&self, on: bool) -> Result<Option<PathBuf>, String> {
        self.ask(|ack| LogCommand::Recording { on, ack })
    }

    /// An experiment starts: the logger closes the current file and opens one whose metadata holds
    /// the plan (`json`: the expanded `PlanSpec`, `toml`: the plan as written); recording goes on if
    /// it was off. At the plan's end (its `PlanEnd` message) that file is closed and the next opened.
    pub fn begin_experiment(&self, json: String, toml: String) -> Result<Option<PathBuf>, String> {
        self.ask(|ack| LogCommand::Experiment { json, toml, ack })
    }

    /// True while messages are written to a file.
    pub fn recording(&self) -> bool {
        self.shared.as_ref().is_some_and(|s| s.recording.load(Ordering::Relaxed))
    }

    /// The file being written, if any.
    pub fn current_file(&self) -> Option<PathBuf> {
        self.shared.as_ref().and_then(|s| s.current.lock().unwrap_or_else(|e| e.into_inner()).clone())
    }

    /// Wake latency and execution time of every cycle so far (as of the logger's last flush).
    pub fn histograms(&self) -> Option<(Histogram, Histogram)> {
        self.shared.as_ref().and_then(|s| s.histograms.lock().unwrap_or_else(|e| e.into_inner()).clone())
    }

    /// Messages not written because recording was off.
    pub fn unrecorded(&self) -> u64 {
        self.shared.as_ref().map_or(0, |s| s.unrecorded.load(Ordering::Relaxed))
    }
}

/// The logger side.
pub(crate) type CommandRx = Receiver<LogCommand>;

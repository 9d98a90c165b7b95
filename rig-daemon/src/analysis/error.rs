//! Why a log cannot be analysed at all (per-step problems are the steps' `error`, not these).

use std::path::PathBuf;

use crate::log::LogError;

/// Errors of [`super::analyze_path`].
#[derive(Debug, thiserror::Error)]
pub enum AnalyzeError {
    /// The reader's error: empty, not MCAP, corrupt, unreadable, undecodable (it names the path).
    #[error(transparent)]
    Log(#[from] LogError),
    /// A valid MCAP file with no `/rig/state` messages: another program's log, or one cut before its
    /// first record.
    #[error(
        "{}: no /rig/state messages, so this is not a rig log (or it ends before its first record); \
         its topics: {}",
        path.display(),
        if topics.is_empty() { "none".to_string() } else { topics.join(", ") }
    )]
    NoState {
        /// The file.
        path: PathBuf,
        /// The topics it has.
        topics: Vec<String>,
    },
    /// `--step N` names a step the log does not have.
    #[error("{}: there is no step {step} (the log has steps 0 to {})", path.display(), steps.saturating_sub(1))]
    NoSuchStep {
        /// The file.
        path: PathBuf,
        /// The step asked for.
        step: usize,
        /// Steps in the log.
        steps: usize,
    },
}

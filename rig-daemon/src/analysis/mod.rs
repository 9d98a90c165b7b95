//! Analysis of steady-state responses: the harmonic fit sweeps use, and `rig analyze` of MCAP logs.
//!
//! [`analyze_path`] streams a log once, in file order, keeping per-step state only (memory does not
//! grow with the log's length; a spectrum step buffers its x'' up to 2^18 samples). Steps come from
//! the log's `experiment` metadata and its `/rig/experiment` markers; a log without a plan is one
//! step. Per step, by its `analysis` kind:
//!
//! - sine ([`sine`]): Max-Max eta and lambda of the measured signals, the same of the fitted periodic
//!   part, harmonics, offset, non-synchronous part, and optionally an FFT spectrum ([`spectrum`]);
//! - current step ([`response`]): the damper force's 90 % response time;
//! - every step: basic statistics ([`stats`]).
//!
//! Then sine steps are grouped into transmissibility curves with RMS figures ([`curves`]). The result
//! is an [`AnalysisReport`] (JSON schema: docs/analysis-json.md), printed by [`table`] and plotted by
//! [`plots`].

mod cli_args;
mod context;
pub mod curves;
mod driver;
mod error;
pub mod fixtures;
pub mod harmonic_fit;
pub mod phase_average;
pub mod plots;
pub mod report;
pub mod response;
pub mod sine;
pub mod spectrum;
pub mod stats;
pub mod table;
#[cfg(test)]
mod tests;

use std::path::Path;

pub use cli_args::{run_cli, AnalyzeArgs};
pub use error::AnalyzeError;
pub use report::*;

use crate::log::LogReader;

/// What to analyse and what to keep.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct AnalyzeOptions {
    /// Analyse only this step (the others are streamed past).
    pub step: Option<usize>,
    /// Keep the force traces of current steps (for plots; at most a few hundred steps are kept).
    pub keep_traces: bool,
}

/// Analyse the log at `path` in one streaming pass.
///
/// Empty, corrupt and non-MCAP files are the reader's errors (they name the path); a valid MCAP file
/// without `/rig/state` messages is [`AnalyzeError::NoState`]. A truncated file is analysed up to its
/// end with a warning. Never panics on any input.
pub fn analyze_path(path: &Path, opts: &AnalyzeOptions) -> Result<AnalysisReport, AnalyzeError> {
    let reader = LogReader::open(path)?.without_timing();
    driver::analyze_items(path, reader, opts)
}

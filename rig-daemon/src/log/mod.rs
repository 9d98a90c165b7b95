//! The MCAP logger: the RT thread pushes fixed-size [`LogMsg`](crate::events::LogMsg)s into a bounded
//! channel through a [`LogSink`] (never blocking, never allocating); the logger thread turns them into
//! protobuf messages on `/rig/state`, `/rig/timing`, `/rig/events` (foxglove.Log) and `/rig/params` in
//! zstd-chunked MCAP files, flushed every `flush_interval_ms`, rotated by size or time, with a summary
//! and index on every clean close. [`read_states`] reads them back, truncated or not.
//!
//! See docs/logging.md for the file layout, the schemas and the failure behaviour.

mod bench;
mod codec;
mod config;
mod control;
mod error;
mod file;
mod logger;
pub mod naming;
pub mod proto;
mod reader;
mod sink;
pub mod synthetic;

pub use bench::bench_throughput;
pub use codec::{event_text, law_text};
pub use config::LogConfig;
pub use control::LogHandle;
pub use error::LogError;
pub use file::DiskFault;
pub use logger::{LogStats, Logger, RunInfo};
pub use reader::{
    read_states, LogItem, LogReader, LoggedEvent, LoggedParams, LoggedStep, ReadLog, StepPhase, SummaryStats,
};
pub use sink::LogSink;

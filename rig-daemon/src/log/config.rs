//! `[log]`: where and how the MCAP log is written.

use std::path::PathBuf;

/// Logger settings.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Directory for MCAP files (created if missing). Files are named `<prefix>-<UTC time>-<n>.mcap` and
    /// never overwritten.
    pub dir: PathBuf,
    /// File name prefix.
    pub prefix: String,
    /// Start a new file after this many bytes (0 = no size limit).
    pub rotate_bytes: u64,
    /// Start a new file after this many seconds (0 = no time limit).
    pub rotate_s: f64,
    /// Capacity of the RT -> logger channel, messages. A full channel counts a drop; it never blocks.
    pub channel_capacity: usize,
    /// Longest time between chunk flushes, ms (bounds what a killed daemon loses).
    pub flush_interval_ms: u64,
    /// zstd compression level of chunks (1 = fastest).
    pub zstd_level: i32,
    /// False disables logging entirely (the loop still runs).
    pub enabled: bool,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("out/logs"),
            prefix: "rig".into(),
            rotate_bytes: 0,
            rotate_s: 0.0,
            channel_capacity: 65_536,
            flush_interval_ms: 500,
            zstd_level: 1,
            enabled: true,
        }
    }
}

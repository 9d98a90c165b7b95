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

impl LogConfig {
    /// Check the settings; the error names the field and says what it must be.
    pub fn validate(&self) -> Result<(), super::LogError> {
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(super::LogError::Config { field, value, reason })
        };
        if self.dir.as_os_str().is_empty() {
            return bad("dir", "\"\"".into(), "must name a directory");
        }
        if self.prefix.is_empty() || self.prefix.contains(['/', '\\']) {
            return bad("prefix", format!("{:?}", self.prefix), "must be a non-empty file name part without '/'");
        }
        if self.channel_capacity == 0 {
            return bad("channel_capacity", "0".into(), "must be at least 1 (65536 holds 30 s at 2 kHz)");
        }
        if self.flush_interval_ms == 0 {
            return bad("flush_interval_ms", "0".into(), "must be at least 1 ms (500 is the default)");
        }
        if !(0..=22).contains(&self.zstd_level) {
            return bad(
                "zstd_level",
                self.zstd_level.to_string(),
                "must be in 0..=22 (1 is fastest, 0 zstd's default)",
            );
        }
        if !self.rotate_s.is_finite() || self.rotate_s < 0.0 {
            return bad("rotate_s", self.rotate_s.to_string(), "must be >= 0 seconds (0 = no time limit)");
        }
        Ok(())
    }
}

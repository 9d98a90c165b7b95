//! The logger's and the reader's errors: each names the file or directory and says what to do.

use std::path::PathBuf;

/// Why the log could not be started or read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// A `[log]` setting is out of range.
    #[error("[log] {field} = {value}: {reason}")]
    Config {
        /// The setting, e.g. `zstd_level`.
        field: &'static str,
        /// Its value, as written.
        value: String,
        /// What it must be.
        reason: &'static str,
    },
    /// The log directory does not exist and could not be created.
    #[error("cannot create the log directory {}: {error}; create it, make it writable for the daemon's user, or set [log] dir elsewhere", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The OS error (in the text, not a `source()`, so `{:#}` does not print it twice).
        error: std::io::Error,
    },
    /// The first log file could not be created or its header written.
    #[error("cannot start the log file {}: {reason}; check that [log] dir is writable and the disk has space, or set [log] enabled = false", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The OS or MCAP error.
        reason: String,
    },
    /// The logger thread could not be spawned.
    #[error("cannot spawn the logger thread: {0}")]
    Spawn(std::io::Error),
    /// A log could not be opened or read.
    #[error("cannot read the log {}: {error}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error (in the text, not a `source()`, so `{:#}` does not print it twice).
        error: std::io::Error,
    },
    /// The file is empty.
    #[error("{} is empty (0 bytes): the daemon stopped before it wrote anything; there is nothing to read", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file does not start with the MCAP magic.
    #[error("{} is not an MCAP file (it does not start with the MCAP magic bytes); give the path of a .mcap log written by rig", path.display())]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file is MCAP-like but its first records are damaged.
    #[error("{} is a corrupt MCAP file ({reason}); try `mcap recover {} -o fixed.mcap` (github.com/foxglove/mcap CLI)", path.display(), path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A message in an intact chunk does not decode with the rig schema.
    #[error("{}: message {sequence} on {topic} does not decode as {schema}: {reason} (written by another rig version?)", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// The channel.
        topic: String,
        /// The message's sequence number.
        sequence: u32,
        /// The expected schema.
        schema: &'static str,
        /// The decoder's complaint.
        reason: String,
    },
}

//! Errors a backend reports to the runner. Any of them moves the loop to the fail-safe current.

/// A HAL failure. Messages name the device or signal so the operator knows what to check.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum HalError {
    /// The device or interface is gone or refused an operation.
    #[error("device {device}: {reason}")]
    Device {
        /// Device or interface name (e.g. `/dev/comedi0`, `can0`, `sim`).
        device: &'static str,
        /// What went wrong.
        reason: &'static str,
    },
    /// An OS call failed with an errno.
    #[error("{op} failed: errno {errno} ({})", os_text(*errno))]
    Os {
        /// The operation, e.g. `COMEDI_INSNLIST`.
        op: &'static str,
        /// The raw errno.
        errno: i32,
    },
    /// A command outside what the backend can express.
    #[error("command rejected: {0}")]
    BadCommand(&'static str),
    /// Injected by a simulated backend's fault schedule.
    #[error("injected fault: {0}")]
    Injected(&'static str),
}

/// The OS's text for `errno` ("No such device"), without std's " (os error N)" suffix.
fn os_text(errno: i32) -> String {
    let s = std::io::Error::from_raw_os_error(errno).to_string();
    match s.find(" (os error") {
        Some(at) => s[..at].to_string(),
        None => s,
    }
}

//! The contract between the rig daemon and the world.
//!
//! A backend (simulated bed, SocketCAN nodes, a comedi DAQ) implements [`Rig`]: each control cycle the
//! runner calls [`Rig::read`] once for a [`Sample`] and [`Rig::write`] once with a [`Command`]. Everything
//! crossing this boundary is in SI units (m, m/s^2, N, A, s); backends convert at their edge.
//!
//! This crate depends on nothing of ours, so a backend never knows about a controller.

pub mod can;
#[cfg(target_os = "linux")]
pub mod comedi;
mod error;
mod sample;

pub use error::HalError;
pub use sample::{Command, FrameInfo, Sample, Signal, SignalStatus};

/// A test rig: something that can be sampled and commanded once per control cycle.
///
/// Implementations must not allocate, block or panic in `read` and `write`: they run on the RT thread.
pub trait Rig {
    /// Sample every sensor. The timestamp is the sampling instant in ns on the backend's monotonic clock.
    fn read(&mut self) -> Result<Sample, HalError>;
    /// Apply a command (damper current, optional shaker drive). A simulated rig advances its plant by one
    /// control period here, so that lockstep and real-time runners share one call order: read, decide, write.
    fn write(&mut self, cmd: &Command) -> Result<(), HalError>;
    /// Nominal control period in ns the backend was configured for.
    fn period_ns(&self) -> u64;
}

//! Linux comedi DAQ backend (the thesis's Sensoray 626, driver `s626`), by raw ioctl against
//! `include/uapi/linux/comedi.h`; no libcomedi.
//!
//! - [`ComediDevice`]: open `/dev/comediN` and read what it is ([`DeviceInfo`]: subdevices, channels,
//!   maxdata, range tables), single-channel raw reads and writes for commissioning.
//! - [`ComediSpec`]: the channels to drive and their calibration to SI, checked against the device
//!   ([`ComediSpec::check`]) with errors that name the channel and what the device offers.
//! - [`ComediRig`]: the [`crate::Rig`] the control loop drives: one COMEDI_INSNLIST per cycle.
//!
//! docs/daq.md describes the hardware model, the wiring of the thesis's sensors and the config.

mod device;
mod rig;
mod spec;
pub mod uapi;

pub use device::{ranges_text, ComediDevice, DeviceInfo, Range, SubdeviceInfo, SubdeviceKind};
pub use rig::ComediRig;
pub use spec::{AiSpec, AoSpec, Aref, ChannelRef, Checked, ComediSpec, Resolved, INPUT_NAMES};

/// Opening or checking a comedi device failed (not on the RT path, so it carries a full message that
/// names the device, the channel and what to change).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ComediError(pub String);

impl ComediError {
    /// An error with this message.
    pub fn new(msg: impl Into<String>) -> ComediError {
        ComediError(msg.into())
    }
}

//! The comedi DAQ behind [`crate::backend::Backend`]: the spec built from `[comedi]` at config time,
//! the device opened by [`ComediBackend::open`] (which writes the fail-safe current before the loop).

use hal::comedi::{ComediError, ComediRig, ComediSpec};
use hal::{Command, HalError, Rig, Sample};

/// The comedi backend: configured (check-config) or opened (run).
#[derive(Debug)]
pub struct ComediBackend {
    spec: ComediSpec,
    rig: Option<ComediRig>,
}

const NOT_OPEN: HalError = HalError::Device { device: "comedi", reason: "not opened (Backend::open was not called)" };

impl ComediBackend {
    /// A backend for `spec`; nothing is opened yet.
    pub fn new(spec: ComediSpec) -> ComediBackend {
        ComediBackend { spec, rig: None }
    }

    /// What it drives.
    pub fn spec(&self) -> &ComediSpec {
        &self.spec
    }

    /// The open rig, if opened.
    pub fn rig(&self) -> Option<&ComediRig> {
        self.rig.as_ref()
    }

    /// Open the device, check the channels against it and write the fail-safe current.
    pub fn open(&mut self) -> Result<(), ComediError> {
        self.rig = Some(ComediRig::open(&self.spec)?);
        Ok(())
    }

    /// The last command written (the fail-safe current until the first write), A.
    pub fn last_command_a(&self) -> f64 {
        self.rig.as_ref().map_or(self.spec.fail_safe_a, |r| r.last_command().current)
    }

    /// Deadlines were skipped: the sample the last write took is old.
    #[inline]
    pub fn skip(&mut self) {
        if let Some(r) = self.rig.as_mut() {
            r.skip();
        }
    }

    /// [`Rig::read`].
    #[inline]
    pub fn read(&mut self) -> Result<Sample, HalError> {
        self.rig.as_mut().ok_or(NOT_OPEN)?.read()
    }

    /// [`Rig::write`].
    #[inline]
    pub fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        self.rig.as_mut().ok_or(NOT_OPEN)?.write(cmd)
    }
}

//! [`ComediRig`]: the control loop's side of the comedi backend.
//!
//! One COMEDI_INSNLIST ioctl per cycle, issued by `write`: the AO writes first (the command reaches the
//! amplifier as soon as it is decided, as in the simulated rig), then one INSN_READ per configured
//! input; those readings, stamped with CLOCK_MONOTONIC when the ioctl returned, are what the next
//! `read` returns. `read` issues an input-only list itself when there is no such sample or it is older
//! than 1.5 periods (the first cycle, after skipped deadlines). The instruction list, its data and the
//! three list headers (all, all but the shaker, inputs only) are built once at open; `read` and `write`
//! allocate nothing and do not panic.

use std::fs::File;
use std::os::fd::AsRawFd;

use super::device::{ComediDevice, DeviceInfo};
use super::spec::{Checked, ComediSpec, Resolved};
use super::uapi::{self, ComediInsn, ComediInsnlist};
use super::ComediError;
use crate::{Command, HalError, Rig, Sample, Signal, SignalStatus};

/// Which prebuilt list to run.
#[derive(Debug, Clone, Copy)]
enum List {
    /// Shaker (if configured), damper, inputs.
    All,
    /// Damper, inputs (the shaker output is left alone).
    NoShaker,
    /// Inputs only.
    Inputs,
}

/// One input's decoding: raw -> volts -> SI.
#[derive(Debug, Clone, Copy)]
struct Input {
    res: Resolved,
    scale: f64,
    offset: f64,
    /// Index of its instruction (and data word).
    slot: usize,
}

/// A comedi DAQ as a [`Rig`]. Build it with [`ComediRig::open`].
pub struct ComediRig {
    file: File,
    info: DeviceInfo,
    spec: ComediSpec,
    checked: Checked,
    /// `[shaker write?] [damper write] [input reads...]`, each pointing at its word of `data`; only
    /// read through `lists` (kept here so the allocation lives as long as the rig).
    _insns: Box<[ComediInsn]>,
    data: Box<[u32]>,
    lists: [ComediInsnlist; 3],
    inputs: [Option<Input>; 4],
    /// Index of the damper's instruction.
    damper_slot: usize,
    pending: Option<Sample>,
    last: Command,
    max_age_ns: u64,
}

// SAFETY: the raw pointers in `insns` and `lists` point into `data` and `insns`, heap allocations owned
// by this value that never move or change size; they are only dereferenced (by the kernel) through
// `&mut self`, so moving the rig to the RT thread is sound.
unsafe impl Send for ComediRig {}

impl std::fmt::Debug for ComediRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ComediRig").field("device", &self.info.name()).field("last", &self.last).finish()
    }
}

/// CLOCK_MONOTONIC, ns.
fn now_ns() -> u64 {
    use nix::time::{clock_gettime, ClockId};
    // CLOCK_MONOTONIC cannot fail on Linux; 0 would only make the sample look old (and be re-read).
    clock_gettime(ClockId::CLOCK_MONOTONIC).map_or(0, |t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
}

impl ComediRig {
    /// Open `spec.device`, read what it is, check every channel against it, build the instruction list
    /// and write the fail-safe current (so the damper is in a known state before the loop starts).
    pub fn open(spec: &ComediSpec) -> Result<ComediRig, ComediError> {
        let dev = ComediDevice::open(&spec.device)?;
        let checked = spec.check(dev.info())?;
        let (file, info) = dev.into_parts();
        let mut insns: Vec<ComediInsn> = Vec::new();
        let blank = |insn, ch: &super::ChannelRef| ComediInsn {
            insn,
            n: 1,
            data: std::ptr::null_mut(),
            subdev: ch.subdevice,
            chanspec: ch.chanspec(),
            unused: [0; 3],
        };
        if let Some(s) = &spec.shaker {
            insns.push(blank(uapi::INSN_WRITE, &s.chan));
        }
        let damper_slot = insns.len();
        insns.push(blank(uapi::INSN_WRITE, &spec.damper.chan));
        let first_input = insns.len();
        let mut inputs = [None; 4];
        for (i, ai) in spec.inputs().into_iter().enumerate() {
            if let (Some(ai), Some(res)) = (ai, checked.inputs[i]) {
                inputs[i] = Some(Input { res, scale: ai.scale, offset: ai.offset, slot: insns.len() });
                insns.push(blank(uapi::INSN_READ, &ai.chan));
            }
        }
        let mut insns = insns.into_boxed_slice();
        let mut data = vec![0u32; insns.len()].into_boxed_slice();
        for (insn, word) in insns.iter_mut().zip(data.iter_mut()) {
            insn.data = word;
        }
        let base = insns.as_mut_ptr();
        let n = insns.len() as u32;
        let list = |from: usize| ComediInsnlist {
            n_insns: n - from as u32,
            // SAFETY: from <= insns.len(), so the pointer stays within (or one past) the allocation.
            insns: unsafe { base.add(from) },
        };
        let lists = [list(0), list(damper_slot), list(first_input)];
        let mut rig = ComediRig {
            file,
            info,
            spec: spec.clone(),
            checked,
            _insns: insns,
            data,
            lists,
            inputs,
            damper_slot,
            pending: None,
            last: Command { current: spec.fail_safe_a, shaker: None },
            max_age_ns: spec.period_ns.saturating_mul(3) / 2,
        };
        let fail_safe = Command { current: spec.fail_safe_a, shaker: None };
        rig.write(&fail_safe).map_err(|e| {
            ComediError::new(format!(
                "{}: writing the fail-safe current {} A at open: {e}",
                rig.info.name(),
                spec.fail_safe_a
            ))
        })?;
        Ok(rig)
    }

    /// What the device is.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// The channels' ranges and maxdata as found on the device.
    pub fn checked(&self) -> &Checked {
        &self.checked
    }

    /// What it was opened with.
    pub fn spec(&self) -> &ComediSpec {
        &self.spec
    }

    /// The last command written (the fail-safe current after open), A.
    pub fn last_command(&self) -> Command {
        self.last
    }

    /// Raw counts of the inputs (sample order) from the last transfer; `None` for absent ones.
    pub fn last_raw(&self) -> [Option<u32>; 4] {
        self.inputs.map(|i| i.map(|i| self.data[i.slot]))
    }

    /// Forget the sample taken by the last write (the runner skipped deadlines: it is old).
    pub fn skip(&mut self) {
        self.pending = None;
    }

    fn transfer(&mut self, which: List) -> Result<Sample, HalError> {
        let idx = match which {
            List::All => 0,
            List::NoShaker => 1,
            List::Inputs => 2,
        };
        let list = &mut self.lists[idx];
        // SAFETY: the list, its instructions and their data words live as long as `self` (see the Send
        // impl); each instruction has n = 1 and one word.
        let r = unsafe { uapi::insnlist(self.file.as_raw_fd(), list) };
        let t_ns = now_ns();
        match r {
            Ok(done) if done as u32 == list.n_insns => Ok(self.decode(t_ns)),
            Ok(_) => {
                Err(HalError::Device { device: "comedi", reason: "COMEDI_INSNLIST did fewer instructions than given" })
            }
            Err(e) => Err(HalError::Os { op: "COMEDI_INSNLIST", errno: e as i32 }),
        }
    }

    fn decode(&self, t_ns: u64) -> Sample {
        let signal = |i: &Option<Input>| match i {
            None => Signal::missing(),
            Some(i) => {
                let raw = self.data[i.slot];
                let value = i.scale * i.res.volts(raw) + i.offset;
                // A count at either rail is a saturated reading, not a measurement.
                let status =
                    if raw == 0 || raw >= i.res.maxdata { SignalStatus::OutOfRange } else { SignalStatus::Fresh };
                Signal { value, status }
            }
        };
        Sample {
            t_ns,
            a_base: signal(&self.inputs[0]),
            a_mass: signal(&self.inputs[1]),
            x_rel: signal(&self.inputs[2]),
            force: signal(&self.inputs[3]),
            a_unsprung: Signal::missing(),
            frame: None,
        }
    }
}

impl Rig for ComediRig {
    fn read(&mut self) -> Result<Sample, HalError> {
        if let Some(s) = self.pending.take() {
            if now_ns().saturating_sub(s.t_ns) <= self.max_age_ns {
                return Ok(s);
            }
        }
        self.transfer(List::Inputs)
    }

    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        let mut clamped = None;
        let (mut raw, mut c) = self.checked.damper.raw(self.spec.damper.volts(cmd.current));
        if !cmd.current.is_finite() {
            // Never pass on a NaN: hold the fail-safe current instead.
            (raw, _) = self.checked.damper.raw(self.spec.damper.volts(self.spec.fail_safe_a));
            c = true;
        }
        if c {
            clamped = Some("comedi: damper current command outside the AO range; clamped to it");
        }
        self.data[self.damper_slot] = raw;
        let which = match (cmd.shaker, self.checked.shaker, &self.spec.shaker) {
            (Some(y), Some(res), Some(spec)) => {
                let (raw, c) = res.raw(spec.volts(y));
                if c {
                    clamped = Some("comedi: shaker drive outside the AO range (or not finite); clamped to it");
                }
                self.data[0] = raw;
                List::All
            }
            (Some(_), _, _) => {
                clamped = Some("comedi: Command::shaker given but no comedi.shaker output is configured");
                List::NoShaker
            }
            _ => List::NoShaker,
        };
        let sample = self.transfer(which)?;
        self.pending = Some(sample);
        self.last = *cmd;
        match clamped {
            Some(reason) => Err(HalError::BadCommand(reason)),
            None => Ok(()),
        }
    }

    fn period_ns(&self) -> u64 {
        self.spec.period_ns
    }
}

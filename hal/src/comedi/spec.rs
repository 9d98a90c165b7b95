//! What the comedi backend is asked to drive: channels with their calibration to SI, checked against
//! what the device reports before anything is read or written.

use std::path::PathBuf;

use super::device::{ranges_text, DeviceInfo, Range, SubdeviceInfo, SubdeviceKind};
use super::uapi;
use super::ComediError;

/// Analog reference of a channel (comedi's `AREF_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Aref {
    /// Referenced to analog ground (single-ended).
    #[default]
    Ground = 0,
    /// Referenced to analog common.
    Common = 1,
    /// Differential.
    Diff = 2,
    /// Driver-defined.
    Other = 3,
}

impl Aref {
    /// The name as in config.
    pub fn name(self) -> &'static str {
        match self {
            Aref::Ground => "ground",
            Aref::Common => "common",
            Aref::Diff => "diff",
            Aref::Other => "other",
        }
    }
}

/// Where a signal is: subdevice, channel, range index and analog reference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelRef {
    /// Subdevice index.
    pub subdevice: u32,
    /// Channel on the subdevice.
    pub channel: u32,
    /// Index into the channel's range table.
    pub range: u32,
    /// Analog reference.
    pub aref: Aref,
}

impl ChannelRef {
    /// The packed chanspec (`CR_PACK`).
    pub fn chanspec(&self) -> u32 {
        uapi::cr_pack(self.channel, self.range, self.aref as u32)
    }
}

/// An analog input and its calibration: SI = `scale` * volts + `offset`.
#[derive(Debug, Clone, PartialEq)]
pub struct AiSpec {
    /// Where it is.
    pub chan: ChannelRef,
    /// SI units per volt (1 / sensitivity for an accelerometer, m/V for a displacement sensor, N/V).
    pub scale: f64,
    /// SI value at 0 V.
    pub offset: f64,
}

/// An analog output and its calibration: volts = `volts_per_unit` * SI + `offset_v`.
#[derive(Debug, Clone, PartialEq)]
pub struct AoSpec {
    /// Where it is.
    pub chan: ChannelRef,
    /// Volts per SI unit (1 / amplifier gain in A/V for the damper; V/m for the shaker).
    pub volts_per_unit: f64,
    /// Volts at an SI value of 0.
    pub offset_v: f64,
}

impl AoSpec {
    /// The volts that express `si`.
    pub fn volts(&self, si: f64) -> f64 {
        self.volts_per_unit * si + self.offset_v
    }
}

/// Everything the comedi backend drives (built from the daemon's `[comedi]` config).
#[derive(Debug, Clone, PartialEq)]
pub struct ComediSpec {
    /// The device node, e.g. `/dev/comedi0`.
    pub device: PathBuf,
    /// Control period, ns.
    pub period_ns: u64,
    /// Base (shaker table) accelerometer, m/s^2.
    pub a_base: AiSpec,
    /// Sprung mass accelerometer, m/s^2.
    pub a_mass: AiSpec,
    /// Relative displacement sensor, m.
    pub x_rel: AiSpec,
    /// Optional load cell, N.
    pub force: Option<AiSpec>,
    /// The damper amplifier's command input, A.
    pub damper: AoSpec,
    /// Optional shaker drive, m of table displacement.
    pub shaker: Option<AoSpec>,
    /// Current written at open and whenever a command cannot be expressed, A.
    pub fail_safe_a: f64,
    /// Largest current the loop may command, A (its volts must fit the AO range).
    pub i_max_a: f64,
}

/// The config-path names of the signals, in [`ComediSpec::inputs`] order.
pub const INPUT_NAMES: [&str; 4] = ["comedi.a_base", "comedi.a_mass", "comedi.x_rel", "comedi.force"];

impl ComediSpec {
    /// The inputs in sample order, `None` for an absent load cell.
    pub fn inputs(&self) -> [Option<&AiSpec>; 4] {
        [Some(&self.a_base), Some(&self.a_mass), Some(&self.x_rel), self.force.as_ref()]
    }

    /// Check every channel against the device: subdevice kind, channel, range (volts), aref, and that
    /// the damper's 0..I_max and the fail-safe current fit the AO range. Returns the range of each input
    /// (sample order) and of the damper and shaker outputs.
    pub fn check(&self, info: &DeviceInfo) -> Result<Checked, ComediError> {
        let mut inputs = [None; 4];
        for (i, ai) in self.inputs().into_iter().enumerate() {
            if let Some(ai) = ai {
                inputs[i] = Some(channel(info, INPUT_NAMES[i], &ai.chan, SubdeviceKind::Ai)?);
            }
        }
        let damper = channel(info, "comedi.damper", &self.damper.chan, SubdeviceKind::Ao)?;
        for (what, amps) in
            [("0 A", 0.0), ("I_max (cycle.limits.i_max_a)", self.i_max_a), ("the fail-safe current", self.fail_safe_a)]
        {
            let v = self.damper.volts(amps);
            if !(v >= damper.range.min && v <= damper.range.max) {
                return Err(ComediError::new(format!(
                    "comedi.damper: {what} = {amps} A needs {v} V, outside AO range {} {} of {}: change \
                     comedi.damper.amps_per_volt (the amplifier's gain) or the range",
                    self.damper.chan.range,
                    damper.range,
                    info.name()
                )));
            }
        }
        let shaker = match &self.shaker {
            Some(s) => {
                if s.chan.subdevice == self.damper.chan.subdevice && s.chan.channel == self.damper.chan.channel {
                    return Err(ComediError::new(format!(
                        "comedi.shaker: subdevice {} channel {} is the damper's channel too: give the shaker \
                         drive its own AO channel",
                        s.chan.subdevice, s.chan.channel
                    )));
                }
                Some(channel(info, "comedi.shaker", &s.chan, SubdeviceKind::Ao)?)
            }
            None => None,
        };
        Ok(Checked { inputs, damper, shaker })
    }
}

/// A channel found on the device: its range and maxdata.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resolved {
    /// The range in use.
    pub range: Range,
    /// Largest raw value.
    pub maxdata: u32,
}

impl Resolved {
    /// Volts of raw count `raw`.
    pub fn volts(&self, raw: u32) -> f64 {
        self.range.min + (self.range.max - self.range.min) * raw as f64 / self.maxdata as f64
    }

    /// One count, V.
    pub fn lsb_v(&self) -> f64 {
        (self.range.max - self.range.min) / self.maxdata as f64
    }

    /// The raw count nearest `volts`, clamped to the range; the flag says it had to be clamped.
    pub fn raw(&self, volts: f64) -> (u32, bool) {
        let x = (volts - self.range.min) / (self.range.max - self.range.min) * self.maxdata as f64;
        if x.is_nan() {
            return (self.raw(0.0).0, true);
        }
        let r = x.round();
        if r < 0.0 {
            (0, true)
        } else if r > self.maxdata as f64 {
            (self.maxdata, true)
        } else {
            (r as u32, false)
        }
    }
}

/// The outcome of [`ComediSpec::check`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checked {
    /// Each input in sample order (`None`: not configured).
    pub inputs: [Option<Resolved>; 4],
    /// The damper output.
    pub damper: Resolved,
    /// The shaker output.
    pub shaker: Option<Resolved>,
}

fn subdevices_text(info: &DeviceInfo) -> String {
    info.subdevices.iter().map(SubdeviceInfo::describe).collect::<Vec<_>>().join("; ")
}

fn channel(info: &DeviceInfo, name: &str, ch: &ChannelRef, want: SubdeviceKind) -> Result<Resolved, ComediError> {
    let dev = info.name();
    let Some(s) = info.subdevices.get(ch.subdevice as usize) else {
        return Err(ComediError::new(format!(
            "{name}.subdevice = {}: {dev} has no such subdevice; it has {}",
            ch.subdevice,
            subdevices_text(info)
        )));
    };
    let writable = s.flags & uapi::SDF_WRITABLE != 0;
    let readable = s.flags & uapi::SDF_READABLE != 0;
    let usable = match want {
        SubdeviceKind::Ai => s.kind == SubdeviceKind::Ai && readable,
        _ => s.kind == SubdeviceKind::Ao && writable,
    };
    if !usable {
        let ais: Vec<String> = info.subdevices.iter().filter(|x| x.kind == want).map(|x| x.index.to_string()).collect();
        return Err(ComediError::new(format!(
            "{name}.subdevice = {}: subdevice {} of {dev} is {}, not an {want}; {want} subdevices: {}",
            ch.subdevice,
            s.describe(),
            s.kind,
            if ais.is_empty() { "none".to_string() } else { ais.join(", ") }
        )));
    }
    if ch.channel >= s.n_chan {
        return Err(ComediError::new(format!(
            "{name}.channel = {}: subdevice {} of {dev} has channels 0..={}",
            ch.channel,
            ch.subdevice,
            s.n_chan.saturating_sub(1)
        )));
    }
    let ranges = &s.ranges[ch.channel as usize];
    let Some(range) = ranges.get(ch.range as usize) else {
        return Err(ComediError::new(format!(
            "{name}.range = {}: channel {} of subdevice {} offers ranges {}",
            ch.range,
            ch.channel,
            ch.subdevice,
            ranges_text(ranges)
        )));
    };
    if !range.is_volts() {
        return Err(ComediError::new(format!(
            "{name}.range = {}: range {range} is not a plain volts range; pick one of {}",
            ch.range,
            ranges_text(ranges)
        )));
    }
    // Subdevices that declare no reference (many AO ones, e.g. the s626's) ignore aref.
    if !s.arefs().is_empty() && !s.supports_aref(ch.aref) {
        let arefs: Vec<&str> = s.arefs().iter().map(|a| a.name()).collect();
        return Err(ComediError::new(format!(
            "{name}.aref = \"{}\": subdevice {} of {dev} supports {}",
            ch.aref.name(),
            ch.subdevice,
            arefs.join(", ")
        )));
    }
    let maxdata = s.maxdata[ch.channel as usize];
    if maxdata < 2 {
        return Err(ComediError::new(format!(
            "{name}: channel {} of subdevice {} reports maxdata {maxdata}: not an analog channel",
            ch.channel, ch.subdevice
        )));
    }
    Ok(Resolved { range: *range, maxdata })
}

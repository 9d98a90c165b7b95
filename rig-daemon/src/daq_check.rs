//! `rig daq-check --config FILE`: commissioning of the comedi DAQ. Prints what the device is, every
//! configured input's raw counts, volts and calibrated SI value with its status, and the outputs'
//! ranges with the volts the damper gets at 0 A, the fail-safe current and I_max. It only reads: nothing
//! is written to the outputs.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{anyhow, Context};
use clap::Args;
use hal::comedi::{ComediDevice, INPUT_NAMES};

use crate::config::DaemonConfig;

/// `rig daq-check` options.
#[derive(Debug, Args)]
pub struct DaqCheckArgs {
    /// Daemon config whose `[comedi]` section describes the DAQ (backend.kind need not be "comedi").
    #[arg(long)]
    pub config: PathBuf,
}

const UNITS: [&str; 4] = ["m/s^2", "m/s^2", "m", "N"];

/// Run it: the report on stdout; an error (exit 2) when the device cannot be opened or does not match.
pub fn run(a: &DaqCheckArgs) -> anyhow::Result<()> {
    let cfg = DaemonConfig::load(&a.config)?;
    let spec = cfg.comedi.to_spec(&cfg.cycle.limits).map_err(|e| anyhow!("{}: {e}", a.config.display()))?;
    let dev = ComediDevice::open(&spec.device)?;
    let info = dev.info();
    let mut out = String::new();
    writeln!(out, "device {}, comedi {}", info.name(), info.version_text())?;
    for s in &info.subdevices {
        writeln!(out, "  subdevice {}", s.describe())?;
    }
    // The device's description is printed even when the config does not match it: that is what the
    // operator needs to fix the config.
    let checked = match spec.check(info) {
        Ok(c) => c,
        Err(e) => {
            print!("{out}");
            return Err(e).with_context(|| format!("{}: [comedi] does not match the device", a.config.display()));
        }
    };
    writeln!(out, "inputs:")?;
    for (i, ai) in spec.inputs().into_iter().enumerate() {
        let (Some(ai), Some(res)) = (ai, checked.inputs[i]) else {
            writeln!(out, "  {:<14} not configured", INPUT_NAMES[i])?;
            continue;
        };
        let raw = dev.read_raw(&ai.chan)?;
        let volts = res.volts(raw);
        let status = if raw == 0 || raw >= res.maxdata { "OUT OF RANGE (at a rail)" } else { "ok" };
        writeln!(
            out,
            "  {:<14} AI {}/{} range {} ({}) aref {}: raw {raw} of {}, {volts:+.4} V, {:+.6} {} {status}",
            INPUT_NAMES[i],
            ai.chan.subdevice,
            ai.chan.channel,
            ai.chan.range,
            res.range,
            ai.chan.aref.name(),
            res.maxdata,
            ai.scale * volts + ai.offset,
            UNITS[i],
        )?;
    }
    writeln!(out, "outputs:")?;
    let d = &spec.damper;
    writeln!(
        out,
        "  comedi.damper  AO {}/{} range {} ({}), {} counts, 1 LSB = {:.3} mV: 0 A -> {:+.3} V, fail-safe {} A -> {:+.3} V, I_max {} A -> {:+.3} V",
        d.chan.subdevice,
        d.chan.channel,
        d.chan.range,
        checked.damper.range,
        checked.damper.maxdata + 1,
        checked.damper.lsb_v() * 1e3,
        d.volts(0.0),
        spec.fail_safe_a,
        d.volts(spec.fail_safe_a),
        spec.i_max_a,
        d.volts(spec.i_max_a),
    )?;
    match (&spec.shaker, checked.shaker) {
        (Some(s), Some(res)) => writeln!(
            out,
            "  comedi.shaker  AO {}/{} range {} ({}): {:+.3} mm .. {:+.3} mm of table displacement",
            s.chan.subdevice,
            s.chan.channel,
            s.chan.range,
            res.range,
            (res.range.min - s.offset_v) / s.volts_per_unit * 1e3,
            (res.range.max - s.offset_v) / s.volts_per_unit * 1e3,
        )?,
        _ => writeln!(out, "  comedi.shaker  not configured")?,
    }
    writeln!(out, "ok: {} matches [comedi] of {}", info.path.display(), a.config.display())?;
    print!("{out}");
    Ok(())
}

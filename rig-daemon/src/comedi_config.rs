//! `[comedi]`: the comedi DAQ backend's config (docs/daq.md): the device, the control period, and per
//! signal its channel (subdevice, channel, range index, aref) and its calibration to SI. Omitted tables
//! take the Sensoray 626 wiring of docs/daq.md; a table that is given must name its `channel`.
//!
//! [`ComediConfig::to_spec`] checks everything that can be checked without the device; the device
//! itself (channel counts, range tables, whether I_max fits the AO range) is checked when the backend
//! opens it ([`hal::comedi::ComediSpec::check`]) and by `rig daq-check`.

use std::path::PathBuf;

use hal::comedi::{AiSpec, AoSpec, Aref, ChannelRef, ComediSpec};
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::safety::LimitsConfig;

/// Standard gravity, m/s^2 (sensitivities are quoted per g).
pub const G: f64 = 9.80665;

/// A channel's analog reference as in config.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ArefConfig {
    /// Single-ended, referenced to analog ground.
    Ground,
    /// Referenced to analog common.
    Common,
    /// Differential (the s626's analog inputs are differential only).
    Diff,
    /// Driver-defined.
    Other,
}

impl From<ArefConfig> for Aref {
    fn from(a: ArefConfig) -> Aref {
        match a {
            ArefConfig::Ground => Aref::Ground,
            ArefConfig::Common => Aref::Common,
            ArefConfig::Diff => Aref::Diff,
            ArefConfig::Other => Aref::Other,
        }
    }
}

fn ai_subdevice() -> u32 {
    0
}
fn ao_subdevice() -> u32 {
    1
}
fn zero_u32() -> u32 {
    0
}
fn zero() -> f64 {
    0.0
}
fn diff() -> ArefConfig {
    ArefConfig::Diff
}
fn ground() -> ArefConfig {
    ArefConfig::Ground
}
fn accel_sensitivity() -> f64 {
    0.1 / G
}
fn string_pot_m_per_v() -> f64 {
    1.0 / 33.0
}
fn amc_amps_per_volt() -> f64 {
    0.04
}

/// An accelerometer on an analog input: a = (V - offset_v) / sensitivity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelChannel {
    /// AI subdevice (default 0).
    #[serde(default = "ai_subdevice")]
    pub subdevice: u32,
    /// Channel on it (required when the table is given).
    pub channel: u32,
    /// Index into the channel's range table (default 0; s626: 0 = +/-10 V, 1 = +/-5 V).
    #[serde(default = "zero_u32")]
    pub range: u32,
    /// Analog reference (default "diff").
    #[serde(default = "diff")]
    pub aref: ArefConfig,
    /// Sensitivity, V/(m/s^2) (default 100 mV/g = 0.010197).
    #[serde(default = "accel_sensitivity")]
    pub sensitivity_v_per_mps2: f64,
    /// Output at 0 m/s^2, V (default 0).
    #[serde(default = "zero")]
    pub offset_v: f64,
}

/// The displacement sensor (string pot): x = m_per_v V + offset_m.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisplacementChannel {
    /// AI subdevice (default 0).
    #[serde(default = "ai_subdevice")]
    pub subdevice: u32,
    /// Channel on it (required when the table is given).
    pub channel: u32,
    /// Range index (default 0).
    #[serde(default = "zero_u32")]
    pub range: u32,
    /// Analog reference (default "diff").
    #[serde(default = "diff")]
    pub aref: ArefConfig,
    /// Scale, m/V (default 1 / 33 V/m: about 33 mV/mm).
    #[serde(default = "string_pot_m_per_v")]
    pub m_per_v: f64,
    /// Displacement at 0 V, m (default 0; set it so that the static position reads 0).
    #[serde(default = "zero")]
    pub offset_m: f64,
}

/// An optional load cell: F = n_per_v V + offset_n.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceChannel {
    /// AI subdevice (default 0).
    #[serde(default = "ai_subdevice")]
    pub subdevice: u32,
    /// Channel on it.
    pub channel: u32,
    /// Range index (default 0).
    #[serde(default = "zero_u32")]
    pub range: u32,
    /// Analog reference (default "diff").
    #[serde(default = "diff")]
    pub aref: ArefConfig,
    /// Scale, N/V (required: from the load cell's calibration sheet and its amplifier).
    pub n_per_v: f64,
    /// Force at 0 V, N (default 0).
    #[serde(default = "zero")]
    pub offset_n: f64,
}

/// The damper amplifier's command input on an analog output: V = I / amps_per_volt + offset_v.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DamperOutput {
    /// AO subdevice (default 1).
    #[serde(default = "ao_subdevice")]
    pub subdevice: u32,
    /// Channel on it (required when the table is given).
    pub channel: u32,
    /// Range index (default 0; s626: +/-10 V).
    #[serde(default = "zero_u32")]
    pub range: u32,
    /// Analog reference (default "ground"; ignored by AO subdevices that declare none).
    #[serde(default = "ground")]
    pub aref: ArefConfig,
    /// Amplifier gain in current mode, A/V (default 0.04: 0.4 A at 10 V).
    #[serde(default = "amc_amps_per_volt")]
    pub amps_per_volt: f64,
    /// Command voltage that gives 0 A (the amplifier's offset), V (default 0).
    #[serde(default = "zero")]
    pub offset_v: f64,
}

/// An optional shaker drive on an analog output: V = volts_per_m y + offset_v, y = demanded table
/// displacement (`hal::Command::shaker`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShakerOutput {
    /// AO subdevice (default 1).
    #[serde(default = "ao_subdevice")]
    pub subdevice: u32,
    /// Channel on it.
    pub channel: u32,
    /// Range index (default 0).
    #[serde(default = "zero_u32")]
    pub range: u32,
    /// Analog reference (default "ground").
    #[serde(default = "ground")]
    pub aref: ArefConfig,
    /// Shaker amplifier input per metre of table displacement, V/m (required).
    pub volts_per_m: f64,
    /// Volts for the table at rest, V (default 0).
    #[serde(default = "zero")]
    pub offset_v: f64,
}

/// `[comedi]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ComediConfig {
    /// The device node (default `/dev/comedi0`).
    pub device: PathBuf,
    /// Control period, ns (default 500000: 2 kHz).
    pub period_ns: u64,
    /// Base accelerometer (default AI 0 channel 0, diff, +/-10 V, 100 mV/g).
    pub a_base: AccelChannel,
    /// Mass accelerometer (default AI 0 channel 1).
    pub a_mass: AccelChannel,
    /// String pot (default AI 0 channel 2, 33 mV/mm).
    pub x_rel: DisplacementChannel,
    /// Load cell (default none).
    pub force: Option<ForceChannel>,
    /// Damper amplifier command (default AO 1 channel 0, +/-10 V, 0.04 A/V).
    pub damper: DamperOutput,
    /// Shaker drive (default none).
    pub shaker: Option<ShakerOutput>,
}

fn accel(channel: u32) -> AccelChannel {
    AccelChannel {
        subdevice: 0,
        channel,
        range: 0,
        aref: ArefConfig::Diff,
        sensitivity_v_per_mps2: accel_sensitivity(),
        offset_v: 0.0,
    }
}

impl Default for ComediConfig {
    fn default() -> Self {
        Self {
            device: PathBuf::from("/dev/comedi0"),
            period_ns: 500_000,
            a_base: accel(0),
            a_mass: accel(1),
            x_rel: DisplacementChannel {
                subdevice: 0,
                channel: 2,
                range: 0,
                aref: ArefConfig::Diff,
                m_per_v: string_pot_m_per_v(),
                offset_m: 0.0,
            },
            force: None,
            damper: DamperOutput {
                subdevice: 1,
                channel: 0,
                range: 0,
                aref: ArefConfig::Ground,
                amps_per_volt: amc_amps_per_volt(),
                offset_v: 0.0,
            },
            shaker: None,
        }
    }
}

/// Smallest and largest `comedi.period_ns` (100 us .. 1 s).
pub const PERIOD_RANGE_NS: (u64, u64) = (100_000, 1_000_000_000);

fn finite(field: &str, v: f64) -> Result<f64, ConfigError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ConfigError::field(field, v, "must be a finite number"))
    }
}

fn nonzero(field: &str, v: f64, what: &str) -> Result<f64, ConfigError> {
    if v.is_finite() && v != 0.0 {
        Ok(v)
    } else {
        Err(ConfigError::field(field, v, format!("must be a finite, non-zero {what}")))
    }
}

fn chan(subdevice: u32, channel: u32, range: u32, aref: ArefConfig) -> ChannelRef {
    ChannelRef { subdevice, channel, range, aref: aref.into() }
}

impl ComediConfig {
    /// Check what can be checked without the device and build the backend's spec (`limits` gives
    /// I_max and the fail-safe current, whose volts are checked against the AO range at open).
    pub fn to_spec(&self, limits: &LimitsConfig) -> Result<ComediSpec, ConfigError> {
        if self.device.as_os_str().is_empty() {
            return Err(ConfigError::field("comedi.device", "\"\"", "must name the device node, e.g. /dev/comedi0"));
        }
        let (lo, hi) = PERIOD_RANGE_NS;
        if !(lo..=hi).contains(&self.period_ns) {
            return Err(ConfigError::field(
                "comedi.period_ns",
                self.period_ns,
                format!("must be in {lo}..={hi} ns (10 kHz to 1 Hz)"),
            ));
        }
        let accel = |name: &str, a: &AccelChannel| -> Result<AiSpec, ConfigError> {
            let s = nonzero(
                &format!("{name}.sensitivity_v_per_mps2"),
                a.sensitivity_v_per_mps2,
                "sensitivity in V/(m/s^2)",
            )?;
            let o = finite(&format!("{name}.offset_v"), a.offset_v)?;
            Ok(AiSpec { chan: chan(a.subdevice, a.channel, a.range, a.aref), scale: 1.0 / s, offset: -o / s })
        };
        let x = &self.x_rel;
        let x_rel = AiSpec {
            chan: chan(x.subdevice, x.channel, x.range, x.aref),
            scale: nonzero("comedi.x_rel.m_per_v", x.m_per_v, "scale in m/V")?,
            offset: finite("comedi.x_rel.offset_m", x.offset_m)?,
        };
        let force = match &self.force {
            Some(f) => Some(AiSpec {
                chan: chan(f.subdevice, f.channel, f.range, f.aref),
                scale: nonzero("comedi.force.n_per_v", f.n_per_v, "scale in N/V")?,
                offset: finite("comedi.force.offset_n", f.offset_n)?,
            }),
            None => None,
        };
        let d = &self.damper;
        let gain = nonzero("comedi.damper.amps_per_volt", d.amps_per_volt, "amplifier gain in A/V")?;
        let damper = AoSpec {
            chan: chan(d.subdevice, d.channel, d.range, d.aref),
            volts_per_unit: 1.0 / gain,
            offset_v: finite("comedi.damper.offset_v", d.offset_v)?,
        };
        let shaker = match &self.shaker {
            Some(s) => {
                if s.subdevice == d.subdevice && s.channel == d.channel {
                    return Err(ConfigError::field(
                        "comedi.shaker.channel",
                        s.channel,
                        format!("is the damper's AO channel (subdevice {}): give the shaker its own", d.subdevice),
                    ));
                }
                Some(AoSpec {
                    chan: chan(s.subdevice, s.channel, s.range, s.aref),
                    volts_per_unit: nonzero("comedi.shaker.volts_per_m", s.volts_per_m, "gain in V/m")?,
                    offset_v: finite("comedi.shaker.offset_v", s.offset_v)?,
                })
            }
            None => None,
        };
        Ok(ComediSpec {
            device: self.device.clone(),
            period_ns: self.period_ns,
            a_base: accel("comedi.a_base", &self.a_base)?,
            a_mass: accel("comedi.a_mass", &self.a_mass)?,
            x_rel,
            force,
            damper,
            shaker,
            fail_safe_a: limits.fail_safe_a,
            i_max_a: limits.i_max_a,
        })
    }

    /// One line for `rig check-config`.
    pub fn describe(&self) -> String {
        format!(
            "comedi backend ({}: a_base AI {}/{}, a_mass AI {}/{}, x_rel AI {}/{}{}, damper AO {}/{} at {} A/V{})",
            self.device.display(),
            self.a_base.subdevice,
            self.a_base.channel,
            self.a_mass.subdevice,
            self.a_mass.channel,
            self.x_rel.subdevice,
            self.x_rel.channel,
            self.force.as_ref().map_or(String::new(), |f| format!(", force AI {}/{}", f.subdevice, f.channel)),
            self.damper.subdevice,
            self.damper.channel,
            self.damper.amps_per_volt,
            self.shaker.as_ref().map_or(String::new(), |s| format!(", shaker AO {}/{}", s.subdevice, s.channel)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_s626_wiring() {
        let spec = ComediConfig::default().to_spec(&LimitsConfig::default()).unwrap();
        assert_eq!(spec.a_base.chan, ChannelRef { subdevice: 0, channel: 0, range: 0, aref: Aref::Diff });
        assert_eq!(spec.x_rel.chan.channel, 2);
        assert_eq!(spec.damper.chan, ChannelRef { subdevice: 1, channel: 0, range: 0, aref: Aref::Ground });
        // 100 mV/g: 1 V is 10 g.
        assert!((spec.a_base.scale * 1.0 - 10.0 * G).abs() < 1e-9);
        // 0.4 A at 10 V.
        assert!((spec.damper.volts(0.4) - 10.0).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_field() {
        let err = |text: &str| {
            let text = format!("[backend]\nkind = \"comedi\"\n{text}");
            match crate::config::DaemonConfig::parse(&text, std::path::Path::new("t.toml")) {
                Ok(c) => c.validate().expect_err("config should be rejected").to_string(),
                Err(e) => e.to_string(),
            }
        };
        let e = err("[comedi.damper]\nchannel = 0\namps_per_volt = 0.0\n");
        assert!(e.starts_with("comedi.damper.amps_per_volt = 0: must be a finite, non-zero"), "{e}");
        let e = err("[comedi]\nperiod_ns = 10\n");
        assert!(e.starts_with("comedi.period_ns = 10: must be in"), "{e}");
        let e = err("[comedi.shaker]\nchannel = 0\nvolts_per_m = 1000.0\n");
        assert!(e.starts_with("comedi.shaker.channel = 0: is the damper's AO channel"), "{e}");
        let e = err("[comedi.a_base]\nsubdevice = 0\n");
        assert!(e.contains("comedi.a_base") && e.contains("missing field `channel`"), "{e}");
        let e = err("[comedi.x_rel]\nchannel = 2\naref = \"floating\"\n");
        assert!(e.starts_with("t.toml:5:8: comedi.x_rel.aref: unknown variant `floating`"), "{e}");
        let e = err("[comedi]\ndevise = \"/dev/comedi0\"\n");
        assert!(e.starts_with("t.toml:4:1: comedi.devise: unknown field"), "{e}");
        let e = err("[cycle]\nsigns = \"truth\"\n");
        assert!(e.starts_with("cycle.signs = truth: needs the sim backend"), "{e}");
    }
}

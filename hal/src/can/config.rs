//! `[can]`: the SocketCAN backend's configuration (docs/config.md, docs/can.md).

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// The CANopen SYNC identifier, the default of `sync_id`.
pub const CANOPEN_SYNC_ID: u32 = 0x80;

/// `[can]`: interface, DBC file, which DBC signals are the rig's signals, SYNC and timing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanConfig {
    /// Network interface, e.g. `can0` or `vcan0`.
    pub interface: String,
    /// The DBC file describing the frames (relative paths from the working directory).
    pub dbc: PathBuf,
    /// Control period, ns (the loop's; `rig sim-node` advances its plant by this much per SYNC).
    pub period_ns: u64,
    /// Send a SYNC frame each cycle (right after the command frame) so nodes sample together.
    pub sync: bool,
    /// SYNC identifier (11-bit), default 0x80 (CANopen).
    pub sync_id: u32,
    /// Default staleness limit of every signal, ns; 0 = 1.5 control periods.
    pub stale_after_ns: u64,
    /// Which DBC signal carries each rig signal.
    pub signals: SignalsConfig,
    /// Per message, the DBC signal that is its rolling frame counter: `{ Message = "Signal" }`. A frame
    /// whose counter did not move since the last read brings nothing new (its signals go stale).
    pub counters: BTreeMap<String, String>,
    /// The command frame.
    pub command: CommandConfig,
}

impl Default for CanConfig {
    fn default() -> Self {
        Self {
            interface: "can0".into(),
            dbc: PathBuf::from("config/can/rig-sensor-node.dbc"),
            period_ns: 500_000,
            sync: true,
            sync_id: CANOPEN_SYNC_ID,
            stale_after_ns: 0,
            signals: SignalsConfig::default(),
            counters: BTreeMap::from([("SensorNode_Data".to_string(), "Counter".to_string())]),
            command: CommandConfig::default(),
        }
    }
}

impl CanConfig {
    /// The staleness limit that applies to `s`, ns.
    pub fn stale_limit_ns(&self, s: &SignalRef) -> u64 {
        match (s.stale_after_ns, self.stale_after_ns) {
            (Some(n), _) if n > 0 => n,
            (_, n) if n > 0 => n,
            _ => self.period_ns + self.period_ns / 2,
        }
    }
}

/// `[can.signals]`: the rig's inputs. `force` is optional (absent: the sample's force is `Missing`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SignalsConfig {
    /// Base (table) acceleration.
    pub a_base: Option<SignalRef>,
    /// Sprung-mass acceleration.
    pub a_mass: Option<SignalRef>,
    /// Relative displacement.
    pub x_rel: Option<SignalRef>,
    /// Damper force (optional load cell).
    pub force: Option<SignalRef>,
}

impl Default for SignalsConfig {
    fn default() -> Self {
        let r = |signal: &str| Some(SignalRef::new("SensorNode_Data", signal));
        Self { a_base: r("BaseAccel"), a_mass: r("MassAccel"), x_rel: r("RelDisp"), force: None }
    }
}

impl SignalsConfig {
    /// (rig signal name, mapping) in sample order: a_base, a_mass, x_rel, force.
    pub fn entries(&self) -> [(&'static str, Option<&SignalRef>); 4] {
        [
            ("a_base", self.a_base.as_ref()),
            ("a_mass", self.a_mass.as_ref()),
            ("x_rel", self.x_rel.as_ref()),
            ("force", self.force.as_ref()),
        ]
    }
}

/// One DBC signal standing for a rig signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalRef {
    /// DBC message (BO_) name.
    pub message: String,
    /// DBC signal (SG_) name in that message.
    pub signal: String,
    /// SI units per DBC unit; absent: derived from the signal's DBC unit ("m/s^2", "g", "mm", "N", ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<f64>,
    /// Staleness limit of this signal, ns (absent: `[can] stale_after_ns`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stale_after_ns: Option<u64>,
}

impl SignalRef {
    /// A mapping with the defaults.
    pub fn new(message: &str, signal: &str) -> SignalRef {
        SignalRef { message: message.into(), signal: signal.into(), scale: None, stale_after_ns: None }
    }
}

/// `[can.command]`: the frame the damper current (and the shaker drive) go out in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandConfig {
    /// DBC message name of the command frame.
    pub message: String,
    /// Signal carrying the damper current.
    pub current: String,
    /// Signal carrying the shaker drive (base displacement setpoint). Left out: the default
    /// `"ShakerDrive"`; `""`: no shaker drive is sent (a shaker with its own controller).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shaker: Option<String>,
    /// SI units per DBC unit of the current signal (absent: from its DBC unit, "A" or "mA").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub current_scale: Option<f64>,
    /// SI units per DBC unit of the shaker signal (absent: from its DBC unit, "m", "mm", "um").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shaker_scale: Option<f64>,
}

impl Default for CommandConfig {
    fn default() -> Self {
        Self {
            message: "Rig_Command".into(),
            current: "DamperCurrent".into(),
            shaker: Some("ShakerDrive".into()),
            current_scale: None,
            shaker_scale: None,
        }
    }
}

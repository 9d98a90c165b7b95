//! The DBC compiled against `[can]`: which frames carry which rig signals, with their codecs, checked
//! once before the loop (every error names the DBC item or config key and the fix).

use std::path::Path;

use can_dbc::{Dbc, Message, MessageId, MultiplexIndicator, SignalExtendedValueType};

use super::codec::SignalCodec;
use super::config::{CanConfig, SignalRef};

/// A DBC or mapping that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CanConfigError {
    /// The DBC file could not be read.
    #[error("can.dbc = {path}: cannot read the DBC file: {reason} (check the path; relative paths start at the working directory)")]
    Read {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The DBC file does not parse.
    #[error("can.dbc = {path}: not a valid DBC file: {reason}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (with line and column).
        reason: String,
    },
    /// A config key names something the DBC does not have, or cannot be used as asked.
    #[error("{field} = {value}: {reason}")]
    Mapping {
        /// Dotted config path, e.g. `can.signals.a_base.signal`.
        field: String,
        /// The value given.
        value: String,
        /// What is wrong and how to fix it.
        reason: String,
    },
}

fn mapping(field: impl Into<String>, value: impl std::fmt::Display, reason: impl Into<String>) -> CanConfigError {
    CanConfigError::Mapping { field: field.into(), value: value.to_string(), reason: reason.into() }
}

/// A DBC signal compiled for use: codec, SI scale, name.
#[derive(Debug, Clone, PartialEq)]
pub struct CompiledSignal {
    /// The DBC signal name.
    pub name: String,
    /// Its DBC unit string.
    pub unit: String,
    /// Bit layout and scaling (DBC units).
    pub codec: SignalCodec,
    /// SI units per DBC unit.
    pub scale: f64,
    /// The DBC's [min, max] in SI, when it gives one (min < max).
    pub limits: Option<(f64, f64)>,
}

impl CompiledSignal {
    /// The SI value in `data`.
    #[inline]
    pub fn decode_si(&self, data: &[u8; 8]) -> f64 {
        self.codec.decode(data) * self.scale
    }

    /// Encode SI `value`; returns the raw value written.
    #[inline]
    pub fn encode_si(&self, value: f64, data: &mut [u8; 8]) -> i64 {
        self.codec.encode(value / self.scale, data)
    }

    /// The SI value of raw value `raw`.
    #[inline]
    pub fn raw_to_si(&self, raw: i64) -> f64 {
        self.codec.physical(raw) * self.scale
    }

    /// The resolution in SI units.
    pub fn resolution_si(&self) -> f64 {
        self.codec.resolution() * self.scale.abs()
    }
}

/// A received message that carries rig signals.
#[derive(Debug, Clone, PartialEq)]
pub struct RxMessage {
    /// DBC message name.
    pub name: String,
    /// CAN identifier (without flags).
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// DLC the DBC gives.
    pub dlc: u8,
    /// Its counter signal, if `[can] counters` names one.
    pub counter: Option<CompiledSignal>,
    /// (rig signal index 0..4 in sample order, signal).
    pub targets: Vec<(usize, CompiledSignal)>,
}

/// The command frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TxMessage {
    /// DBC message name.
    pub name: String,
    /// CAN identifier.
    pub id: u32,
    /// 29-bit identifier.
    pub extended: bool,
    /// DLC the DBC gives.
    pub dlc: u8,
    /// Damper current signal (SI: A).
    pub current: CompiledSignal,
    /// Shaker drive signal (SI: m), if mapped.
    pub shaker: Option<CompiledSignal>,
}

/// Everything the backend and the simulated node need, compiled from the DBC and `[can]`.
#[derive(Debug, Clone, PartialEq)]
pub struct CanLayout {
    /// Messages carrying rig signals, in the order first mapped.
    pub rx: Vec<RxMessage>,
    /// The command frame.
    pub tx: TxMessage,
    /// Per rig signal (a_base, a_mass, x_rel, force): (index into `rx`, index into its targets), and
    /// the staleness limit in ns.
    pub slots: [Option<(usize, usize, u64)>; 4],
    /// Every message in the DBC: (id, extended, name), for `rig can-check`.
    pub all_messages: Vec<(u32, bool, String)>,
}

/// The rig signal names in sample order.
pub const RIG_SIGNALS: [&str; 4] = ["a_base", "a_mass", "x_rel", "force"];

/// SI units per unit for the unit strings a DBC commonly gives, per rig quantity.
fn unit_scale(unit: &str, quantity: Quantity) -> Option<f64> {
    let u = unit.trim();
    let g = 9.80665;
    match quantity {
        Quantity::Accel => match u {
            "m/s^2" | "m/s2" | "m/s²" | "m s-2" => Some(1.0),
            "g" | "G" => Some(g),
            "mg" => Some(g * 1e-3),
            _ => None,
        },
        Quantity::Length => match u {
            "m" => Some(1.0),
            "mm" => Some(1e-3),
            "um" | "µm" | "μm" => Some(1e-6),
            _ => None,
        },
        Quantity::Force => match u {
            "N" => Some(1.0),
            "kN" => Some(1e3),
            _ => None,
        },
        Quantity::Current => match u {
            "A" => Some(1.0),
            "mA" => Some(1e-3),
            _ => None,
        },
    }
}

#[derive(Debug, Clone, Copy)]
enum Quantity {
    Accel,
    Length,
    Force,
    Current,
}

impl Quantity {
    fn si(self) -> &'static str {
        match self {
            Quantity::Accel => "m/s^2 (or g, mg)",
            Quantity::Length => "m (or mm, um)",
            Quantity::Force => "N (or kN)",
            Quantity::Current => "A (or mA)",
        }
    }
}

const QUANTITIES: [Quantity; 4] = [Quantity::Accel, Quantity::Accel, Quantity::Length, Quantity::Force];

/// Read and parse the DBC file `path`.
pub fn load_dbc(path: &Path) -> Result<Dbc, CanConfigError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| CanConfigError::Read { path: shown.clone(), reason: e.to_string() })?;
    let text = String::from_utf8_lossy(&bytes);
    parse_dbc(&text, &shown)
}

/// Parse DBC `text` (from `path`, for messages).
pub fn parse_dbc(text: &str, path: &str) -> Result<Dbc, CanConfigError> {
    Dbc::try_from(text)
        .map_err(|e| CanConfigError::Parse { path: path.into(), reason: e.to_string().trim().replace('\n', "; ") })
}

fn id_parts(id: MessageId) -> (u32, bool) {
    match id {
        MessageId::Standard(i) => (u32::from(i), false),
        MessageId::Extended(i) => (i, true),
    }
}

fn names(items: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = items.collect();
    if v.is_empty() {
        "(none)".into()
    } else {
        v.join(", ")
    }
}

fn find_message<'a>(dbc: &'a Dbc, field: &str, name: &str) -> Result<&'a Message, CanConfigError> {
    dbc.messages.iter().find(|m| m.name == name).ok_or_else(|| {
        mapping(
            field,
            format!("\"{name}\""),
            format!(
                "the DBC has no message of that name; use one of: {}",
                names(dbc.messages.iter().map(|m| m.name.clone()))
            ),
        )
    })
}

fn compile_signal(
    dbc: &Dbc,
    msg: &Message,
    field: &str,
    name: &str,
    scale: Option<f64>,
    quantity: Option<Quantity>,
) -> Result<CompiledSignal, CanConfigError> {
    let s = msg.signals.iter().find(|s| s.name == name).ok_or_else(|| {
        mapping(
            field,
            format!("\"{name}\""),
            format!(
                "message {} has no signal of that name; use one of: {}",
                msg.name,
                names(msg.signals.iter().map(|s| s.name.clone()))
            ),
        )
    })?;
    if !matches!(s.multiplexer_indicator, MultiplexIndicator::Plain) {
        return Err(mapping(
            field,
            format!("\"{name}\""),
            "is multiplexed (or a multiplexer); map a plain signal (multiplexed frames are not supported)",
        ));
    }
    if let Some(t) = dbc.extended_value_type_for_signal(msg.id, name) {
        if !matches!(t, SignalExtendedValueType::SignedOrUnsignedInteger) {
            return Err(mapping(
                field,
                format!("\"{name}\""),
                "is an IEEE float signal (SIG_VALTYPE_); map an integer signal with factor and offset",
            ));
        }
    }
    let codec = SignalCodec::new(s.start_bit, s.size, s.byte_order, s.value_type, s.factor, s.offset, msg.size)
        .map_err(|e| mapping(field, format!("\"{name}\""), format!("in message {}: {e}; fix the DBC", msg.name)))?;
    let scale = match (scale, quantity) {
        (Some(k), _) => {
            if !(k.is_finite() && k != 0.0) {
                return Err(mapping(
                    field.rsplit_once('.').map_or(field.to_string(), |(p, _)| format!("{p}.scale")),
                    k,
                    "must be a finite, non-zero number of SI units per DBC unit",
                ));
            }
            k
        }
        (None, None) => 1.0,
        (None, Some(q)) => unit_scale(&s.unit, q).ok_or_else(|| {
            mapping(
                field,
                format!("\"{name}\""),
                format!(
                    "its DBC unit \"{}\" is not one rig knows for this quantity ({}); give the SI units per \
                     DBC unit with `scale` (for the command: current_scale / shaker_scale)",
                    s.unit,
                    q.si()
                ),
            )
        })?,
    };
    let as_f = |v: &can_dbc::NumericValue| match *v {
        can_dbc::NumericValue::Uint(u) => u as f64,
        can_dbc::NumericValue::Int(i) => i as f64,
        can_dbc::NumericValue::Double(d) => d,
    };
    let (lo, hi) = (as_f(&s.min), as_f(&s.max));
    // A signal whose bits cannot hold the range its DBC declares would saturate inside that range.
    let (a, b) = codec.range();
    let slack = codec.resolution() * 0.5;
    if lo < hi && (lo < a - slack || hi > b + slack) {
        return Err(mapping(
            field,
            format!("\"{name}\""),
            format!(
                "in message {}: its DBC range [{lo}, {hi}] {unit} needs more than its {} bits, which hold [{a}, {b}] \
                 with factor {} and offset {}; widen the signal or narrow its range in the DBC",
                msg.name,
                s.size,
                codec.resolution(),
                codec.physical(0),
                unit = s.unit,
            ),
        ));
    }
    let limits = (lo < hi).then(|| {
        let (a, b) = (lo * scale, hi * scale);
        (a.min(b), a.max(b))
    });
    Ok(CompiledSignal { name: name.into(), unit: s.unit.clone(), codec, scale, limits })
}

impl CanLayout {
    /// Compile `cfg`'s mapping against `dbc`. Checks every name, the layouts, the units and the
    /// config's own values (period, SYNC id, limits); touches no interface.
    pub fn new(cfg: &CanConfig, dbc: &Dbc) -> Result<CanLayout, CanConfigError> {
        if cfg.interface.is_empty() || cfg.interface.len() >= libc::IFNAMSIZ {
            return Err(mapping(
                "can.interface",
                format!("\"{}\"", cfg.interface),
                format!("must be a network interface name of 1 to {} characters, e.g. \"can0\"", libc::IFNAMSIZ - 1),
            ));
        }
        if !(10_000..=1_000_000_000).contains(&cfg.period_ns) {
            return Err(mapping("can.period_ns", cfg.period_ns, "must be in 10000..=1000000000 (100 kHz to 1 Hz)"));
        }
        if cfg.sync_id > 0x7FF {
            return Err(mapping("can.sync_id", cfg.sync_id, "must be an 11-bit identifier (0..=0x7FF; CANopen: 0x80)"));
        }
        let mut rx: Vec<RxMessage> = Vec::new();
        let mut slots = [None; 4];
        for (i, (rig_name, r)) in cfg.signals.entries().into_iter().enumerate() {
            let Some(r) = r else {
                if i < 3 {
                    return Err(mapping(
                        format!("can.signals.{rig_name}"),
                        "(absent)",
                        format!(
                            "a_base, a_mass and x_rel are required; add {rig_name} = {{ message = \"...\", signal = \"...\" }}"
                        ),
                    ));
                }
                continue;
            };
            let field = format!("can.signals.{rig_name}");
            let msg = find_message(dbc, &format!("{field}.message"), &r.message)?;
            let sig = compile_signal(dbc, msg, &format!("{field}.signal"), &r.signal, r.scale, Some(QUANTITIES[i]))?;
            let limit = stale_limit(cfg, r, &field)?;
            let (id, extended) = id_parts(msg.id);
            if !extended && id == cfg.sync_id && cfg.sync {
                return Err(mapping(
                    format!("{field}.message"),
                    format!("\"{}\"", r.message),
                    format!("its id {id:#x} is the SYNC id; change can.sync_id or the DBC"),
                ));
            }
            let mi = match rx.iter().position(|m| m.name == msg.name) {
                Some(mi) => mi,
                None => {
                    rx.push(RxMessage {
                        name: msg.name.clone(),
                        id,
                        extended,
                        dlc: msg.size as u8,
                        counter: None,
                        targets: Vec::new(),
                    });
                    rx.len() - 1
                }
            };
            rx[mi].targets.push((i, sig));
            slots[i] = Some((mi, rx[mi].targets.len() - 1, limit));
        }
        for (m, c) in &cfg.counters {
            let field = format!("can.counters.{m}");
            let msg = find_message(dbc, &field, m).map_err(|e| match e {
                CanConfigError::Mapping { reason, .. } => mapping("can.counters", format!("\"{m}\""), reason),
                other => other,
            })?;
            let sig = compile_signal(dbc, msg, &field, c, None, None)?;
            match rx.iter_mut().find(|r| r.name == msg.name) {
                Some(r) => r.counter = Some(sig),
                None => {
                    return Err(mapping(
                        "can.counters",
                        format!("\"{m}\""),
                        "no rig signal is mapped to this message; remove the entry or map a signal from it",
                    ))
                }
            }
        }
        let c = &cfg.command;
        let msg = find_message(dbc, "can.command.message", &c.message)?;
        let current =
            compile_signal(dbc, msg, "can.command.current", &c.current, c.current_scale, Some(Quantity::Current))?;
        // `shaker = ""` unmaps it: a field left out takes the default mapping (serde default).
        let shaker = match c.shaker.as_deref().filter(|s| !s.is_empty()) {
            Some(s) => Some(compile_signal(dbc, msg, "can.command.shaker", s, c.shaker_scale, Some(Quantity::Length))?),
            None => None,
        };
        let (id, extended) = id_parts(msg.id);
        if rx.iter().any(|r| r.id == id && r.extended == extended) {
            return Err(mapping(
                "can.command.message",
                format!("\"{}\"", c.message),
                "the command frame is also mapped as a sensor frame; use separate messages",
            ));
        }
        let tx = TxMessage { name: msg.name.clone(), id, extended, dlc: msg.size as u8, current, shaker };
        let all_messages = dbc
            .messages
            .iter()
            .map(|m| {
                let (id, ext) = id_parts(m.id);
                (id, ext, m.name.clone())
            })
            .collect();
        Ok(CanLayout { rx, tx, slots, all_messages })
    }

    /// The compiled signal standing for rig signal `i` (0..4, sample order).
    pub fn signal(&self, i: usize) -> Option<&CompiledSignal> {
        let (m, t, _) = self.slots.get(i).copied().flatten()?;
        Some(&self.rx[m].targets[t].1)
    }
}

fn stale_limit(cfg: &CanConfig, r: &SignalRef, field: &str) -> Result<u64, CanConfigError> {
    let n = cfg.stale_limit_ns(r);
    if n > 60_000_000_000 {
        return Err(mapping(format!("{field}.stale_after_ns"), n, "must be at most 60 s (60000000000 ns)"));
    }
    Ok(n)
}

/// The DBC of the unit tests (the reference node's frames and a few odd signals).
#[cfg(test)]
pub(crate) fn tests_dbc() -> &'static str {
    tests::DBC
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) const DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: Node Rig

BO_ 385 SensorNode_Data: 8 Node
 SG_ BaseAccel : 0|16@1- (0.005,0) [-163.84|163.835] "m/s^2" Rig
 SG_ MassAccel : 16|16@1- (0.005,0) [-163.84|163.835] "m/s^2" Rig
 SG_ RelDisp : 39|24@0- (1E-007,0) [-0.8388608|0.8388607] "m" Rig
 SG_ Counter : 56|8@1+ (1,0) [0|255] "" Rig

BO_ 386 SensorNode_Force: 2 Node
 SG_ LoadCell : 0|16@1- (0.1,0) [-3276.8|3276.7] "N" Rig

BO_ 512 Rig_Command: 4 Rig
 SG_ DamperCurrent : 0|16@1+ (1E-005,0) [0|0.65535] "A" Node
 SG_ ShakerDrive : 16|16@1- (1E-006,0) [-0.032768|0.032767] "m" Node
 SG_ Weird : 16|16@1- (1,0) [0|0] "furlong" Node
"#;

    fn dbc() -> Dbc {
        parse_dbc(DBC, "t.dbc").unwrap()
    }

    fn err(f: impl FnOnce(&mut CanConfig)) -> String {
        let mut cfg = CanConfig::default();
        f(&mut cfg);
        CanLayout::new(&cfg, &dbc()).expect_err("should be rejected").to_string()
    }

    #[test]
    fn default_mapping_compiles() {
        let l = CanLayout::new(&CanConfig::default(), &dbc()).unwrap();
        assert_eq!(l.rx.len(), 1);
        assert_eq!(l.rx[0].id, 385);
        assert_eq!(l.rx[0].targets.len(), 3);
        assert!(l.rx[0].counter.is_some());
        assert_eq!(l.tx.id, 512);
        assert!(l.slots[3].is_none());
        assert_eq!(l.slots[0].unwrap().2, 750_000, "1.5 periods by default");
        assert!((l.signal(2).unwrap().resolution_si() - 1e-7).abs() < 1e-20);
        assert!(l.tx.shaker.is_some(), "the shaker drive is mapped by default");
        // `shaker = ""` in the config: no shaker drive in the command frame.
        let cfg: CanConfig = toml::from_str("[command]\nshaker = \"\"\n").unwrap();
        assert!(CanLayout::new(&cfg, &dbc()).unwrap().tx.shaker.is_none());
    }

    #[test]
    fn bad_names_name_the_item_and_the_fix() {
        let e = err(|c| c.signals.a_base.as_mut().unwrap().signal = "BaseAcc".into());
        assert!(e.starts_with("can.signals.a_base.signal = \"BaseAcc\": message SensorNode_Data has no signal"), "{e}");
        assert!(e.contains("use one of: BaseAccel, MassAccel, RelDisp, Counter"), "{e}");
        let e = err(|c| c.signals.x_rel.as_mut().unwrap().message = "Nope".into());
        assert!(e.starts_with("can.signals.x_rel.message = \"Nope\": the DBC has no message"), "{e}");
        assert!(e.contains("SensorNode_Data, SensorNode_Force, Rig_Command"), "{e}");
        let e = err(|c| c.command.current = "Current".into());
        assert!(e.starts_with("can.command.current = \"Current\""), "{e}");
        let e = err(|c| c.signals.a_mass = None);
        assert!(e.contains("can.signals.a_mass = (absent): a_base, a_mass and x_rel are required"), "{e}");
        let e = err(|c| {
            c.counters.insert("SensorNode_Force".into(), "LoadCell".into());
        });
        assert!(e.contains("can.counters = \"SensorNode_Force\": no rig signal is mapped"), "{e}");
        let e = err(|c| c.command.shaker = Some("Weird".into()));
        assert!(e.contains("can.command.shaker = \"Weird\": its DBC unit \"furlong\""), "{e}");
        assert!(e.contains("shaker_scale"), "{e}");
        let e = err(|c| c.signals.a_base.as_mut().unwrap().signal = "RelDisp".into());
        assert!(e.contains("its DBC unit \"m\" is not one rig knows for this quantity (m/s^2"), "{e}");
        let e = err(|c| c.sync_id = 0x800);
        assert!(e.starts_with("can.sync_id = 2048"), "{e}");
        let e = err(|c| c.interface = String::new());
        assert!(e.starts_with("can.interface = \"\""), "{e}");
        let e = err(|c| c.signals.a_base.as_mut().unwrap().scale = Some(0.0));
        assert!(e.starts_with("can.signals.a_base.scale = 0"), "{e}");
    }

    #[test]
    fn a_bad_dbc_is_a_parse_error_naming_the_file() {
        let e = parse_dbc("BO_ 385 Broken: x Node\n", "bad.dbc").unwrap_err().to_string();
        assert!(e.starts_with("can.dbc = bad.dbc: not a valid DBC file:"), "{e}");
        let e = load_dbc(Path::new("/nonexistent/x.dbc")).unwrap_err().to_string();
        assert!(e.starts_with("can.dbc = /nonexistent/x.dbc: cannot read the DBC file"), "{e}");
    }

    #[test]
    fn a_signal_too_short_for_its_dbc_range_is_refused() {
        // 8 bits at 0.1 hold [-12.8, 12.7]; the DBC claims [-50, 50] (a real DBC slip: the size edited,
        // the range not).
        let text = tests_dbc()
            .replace("SG_ BaseAccel : 0|16@1- (0.005,0) [-163.84|163.835]", "SG_ BaseAccel : 0|8@1- (0.1,0) [-50|50]");
        assert_ne!(text, tests_dbc(), "the test DBC changed");
        let dbc = parse_dbc(&text, "short.dbc").unwrap();
        let e = CanLayout::new(&CanConfig::default(), &dbc).unwrap_err().to_string();
        assert!(
            e.starts_with("can.signals.a_base.signal = \"BaseAccel\"")
                && e.contains("SensorNode_Data")
                && e.contains("8 bits"),
            "{e}"
        );
    }

    #[test]
    fn units_convert_to_si() {
        let mut cfg = CanConfig::default();
        cfg.signals.force = Some(SignalRef::new("SensorNode_Force", "LoadCell"));
        let l = CanLayout::new(&cfg, &dbc()).unwrap();
        assert_eq!(l.rx.len(), 2);
        let f = l.signal(3).unwrap();
        let mut d = [0u8; 8];
        f.encode_si(-123.44, &mut d);
        assert!((f.decode_si(&d) - -123.4).abs() < 1e-9);
        assert_eq!(f.limits, Some((-3276.8, 3276.7)));
    }
}

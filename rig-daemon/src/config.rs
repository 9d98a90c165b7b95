//! The daemon config (`rig run --config FILE`, `rig check-config FILE`): TOML read with serde, every
//! table refusing unknown keys, every error naming the field's path and what is allowed
//! (docs/config.md, "Daemon config").
//!
//! [`DaemonConfig::build`] constructs the cycle and the backend from the config, which is the only way to
//! be sure a config runs (the sim, the estimator and the current map check relations between fields).
//! It touches no hardware, starts no thread and writes no file, so `rig check-config` can call it.

use std::fmt::Display;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use sim_hal::SimConfig;

use crate::backend::Backend;
use crate::cycle::{Cycle, CycleConfig};
use crate::log::LogConfig;

/// A config that cannot be used. Every variant names where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{}: cannot read: {source}", file.display())]
    Read {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key or a value of the wrong type, at a line of the file.
    #[error("{}:{line}:{column}: {message}", file.display())]
    Toml {
        /// The file.
        file: PathBuf,
        /// Line, 1-based.
        line: usize,
        /// Column, 1-based.
        column: usize,
        /// What is wrong, starting with the field path when there is one.
        message: String,
    },
    /// A field outside its allowed range or set (found after parsing).
    #[error("{field} = {value}: {allowed}")]
    Field {
        /// Dotted path, e.g. `rt.priority`.
        field: String,
        /// The value given, as text.
        value: String,
        /// What is accepted.
        allowed: String,
    },
}

impl ConfigError {
    /// A [`ConfigError::Field`].
    pub fn field(field: impl Into<String>, value: impl Display, allowed: impl Into<String>) -> ConfigError {
        ConfigError::Field { field: field.into(), value: value.to_string(), allowed: allowed.into() }
    }
}

/// The backends `[backend] kind` accepts.
pub const BACKEND_KINDS: &[&str] = &["sim", "comedi", "can"];

/// Which rig the daemon drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendKind {
    /// The simulated test bed (`[sim]`).
    #[default]
    Sim,
    /// A comedi DAQ (`[comedi]`, docs/daq.md).
    Comedi,
    /// SocketCAN nodes described by a DBC file (`[can]`, docs/can.md).
    Can,
}

impl BackendKind {
    /// The name as in config.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Sim => "sim",
            BackendKind::Comedi => "comedi",
            BackendKind::Can => "can",
        }
    }
}

impl Serialize for BackendKind {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for BackendKind {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        match name.as_str() {
            "sim" => Ok(BackendKind::Sim),
            "comedi" => Ok(BackendKind::Comedi),
            "can" => Ok(BackendKind::Can),
            other => Err(serde::de::Error::custom(format!(
                "unknown backend \"{other}\": must be one of {}",
                quoted(BACKEND_KINDS)
            ))),
        }
    }
}

/// `[backend]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BackendConfig {
    /// Which rig: `"sim"` (the only one so far).
    pub kind: BackendKind,
}

/// What to do when the OS refuses real-time scheduling or memory locking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnRefused {
    /// Say so in one line and run with ordinary scheduling.
    #[default]
    BestEffort,
    /// Say so and stop with exit code 4 before the loop starts.
    Fail,
}

impl OnRefused {
    /// The name as in config.
    pub fn name(self) -> &'static str {
        match self {
            OnRefused::BestEffort => "best-effort",
            OnRefused::Fail => "fail",
        }
    }
}

/// `[rt]`: how the real-time thread runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RtConfig {
    /// SCHED_FIFO priority, 1..=99.
    pub priority: i64,
    /// CPU core to pin the RT thread to; none = wherever the scheduler puts it.
    pub cpu: Option<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) before the loop.
    pub lock_memory: bool,
    /// What to do if SCHED_FIFO, the CPU pinning or mlockall is refused.
    pub on_refused: OnRefused,
    /// Stop after this long, s; 0 = run until signalled.
    pub duration_s: f64,
    /// Bytes of the RT thread's stack to touch before the loop (page faults happen now, not later).
    pub stack_prefault_bytes: usize,
    /// Hold /dev/cpu_dma_latency at 0 while running (keeps the CPUs out of deep idle states).
    pub cpu_dma_latency: bool,
}

impl Default for RtConfig {
    fn default() -> Self {
        Self {
            priority: 80,
            cpu: None,
            lock_memory: true,
            on_refused: OnRefused::BestEffort,
            duration_s: 0.0,
            stack_prefault_bytes: 256 * 1024,
            cpu_dma_latency: true,
        }
    }
}

/// Largest `rt.stack_prefault_bytes`.
pub const MAX_STACK_PREFAULT: usize = 64 << 20;

/// `[overrun]`: what the loop does about cycles that end after the next deadline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OverrunConfig {
    /// Overruns in this window after the first deadline are counted but ignored by the policy, s.
    pub startup_window_s: f64,
    /// Enter fail-safe after this many consecutive overruns (0 = never).
    pub failsafe_after_consecutive: u64,
    /// Stop the run (exit code 3) after this many overruns in total, outside the window (0 = never).
    pub stop_after_total: u64,
    /// Leave the overrun fail-safe after this long without an overrun, s.
    pub recover_after_s: f64,
}

impl Default for OverrunConfig {
    fn default() -> Self {
        Self { startup_window_s: 1.0, failsafe_after_consecutive: 3, stop_after_total: 0, recover_after_s: 1.0 }
    }
}

/// One injected stall (`[test] stalls`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StallConfig {
    /// The cycle (deadline index k) whose `read` stalls.
    pub at_cycle: u64,
    /// How long it stalls, in periods (>= 1). The cycle then misses exactly this many deadlines (when its
    /// wake latency plus execution time stays under one period) and the next cycle is `at_cycle + periods + 1`.
    pub periods: u64,
}

/// Largest `[test] stalls` `periods`.
pub const MAX_STALL_PERIODS: u64 = 100_000;

/// `[test]`: hooks of the sim backend for tests.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TestConfig {
    /// Stalls injected into the sim backend's `read`.
    pub stalls: Vec<StallConfig>,
}

/// `[hal]`: the HAL error policy. A failed read or write always puts the cycle in fail-safe (and
/// the next cycle tries again: that is the retry); this says when to give up.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HalPolicyConfig {
    /// Stop the run (exit 5) after this many consecutive cycles with a HAL error; 0 = never (hold the
    /// fail-safe current and keep retrying every cycle).
    pub stop_after_consecutive_errors: u64,
}

/// Everything `rig run` needs.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// `[backend]`: which rig.
    pub backend: BackendConfig,
    /// `[sim]`: the simulated rig (with `backend.kind = "sim"`).
    pub sim: SimConfig,
    /// `[cycle]`: the control cycle.
    pub cycle: CycleConfig,
    /// `[rt]`: the real-time thread.
    pub rt: RtConfig,
    /// `[overrun]`: the overrun policy.
    pub overrun: OverrunConfig,
    /// `[hal]`: what the loop does when the HAL keeps failing.
    pub hal: HalPolicyConfig,
    /// `[control]`: the operator's control socket (docs/control.md).
    pub control: crate::control::ControlConfig,
    /// `[log]`: the MCAP logger.
    pub log: LogConfig,
    /// `[test]`: test hooks (sim only).
    pub test: TestConfig,
    /// `[comedi]`: the comedi DAQ (with `backend.kind = "comedi"`).
    pub comedi: crate::comedi_config::ComediConfig,
    /// `[can]`: the SocketCAN backend (with `backend.kind = "can"`; `rig sim-node`, `rig can-check`).
    pub can: hal::can::CanConfig,
}

/// With `kind = "damper-map"` and `file` set: read the map (JSON, as `rig damper-map` writes it) into
/// `map` and clear `file`. `field` names the table in errors.
pub fn read_current_map_file(
    current_map: &mut controllers::current_map::CurrentMapConfig,
    field: &str,
) -> Result<(), ConfigError> {
    let controllers::current_map::CurrentMapConfig::DamperMap { file, map, .. } = current_map else {
        return Ok(());
    };
    let Some(path) = file.clone().filter(|_| map.is_none()) else { return Ok(()) };
    let bad = |allowed: String| ConfigError::Field { field: format!("{field}.file"), value: path.clone(), allowed };
    let text = std::fs::read_to_string(&path).map_err(|e| {
        bad(format!(
            "cannot be read ({e}): give a map written by `rig damper-map --out`, relative to the working directory"
        ))
    })?;
    let parsed: controllers::DamperMapConfig = serde_json::from_str(&text)
        .map_err(|e| bad(format!("is not a damper map (the JSON `rig damper-map` writes): {e}")))?;
    *map = Some(Box::new(parsed));
    *file = None;
    Ok(())
}

impl DaemonConfig {
    /// Read and parse `path`, and the files it names ([`DaemonConfig::read_referenced_files`]); no
    /// validation beyond types and known keys: see [`DaemonConfig::validate`].
    pub fn load(path: &Path) -> Result<DaemonConfig, ConfigError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| ConfigError::Read { file: path.to_path_buf(), source })?;
        let mut cfg = DaemonConfig::parse(&text, path)?;
        cfg.read_referenced_files()?;
        Ok(cfg)
    }

    /// Read the files a config names by path into the config itself, so that it (and a log's copy of
    /// it) is self-contained: today `cycle.current_map.file` (a damper map). Paths are relative to
    /// the working directory, as every path in a config is.
    pub fn read_referenced_files(&mut self) -> Result<(), ConfigError> {
        read_current_map_file(&mut self.cycle.current_map, "cycle.current_map")
    }

    /// Parse TOML `text` read from `file` (the name is only used in messages).
    pub fn parse(text: &str, file: &Path) -> Result<DaemonConfig, ConfigError> {
        toml::from_str::<DaemonConfig>(text).map_err(|e| toml_error(text, file, &e))
    }

    /// Check everything, including building the backend and the cycle (no hardware is touched).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.build().map(drop)
    }

    /// Check everything and build the backend and the cycle the config describes.
    pub fn build(&self) -> Result<(Backend, Cycle), ConfigError> {
        self.check_rt()?;
        self.check_overrun()?;
        self.check_control()?;
        self.check_log()?;
        self.check_test()?;
        let backend = Backend::new(self)?;
        let period_s = hal::Rig::period_ns(&backend) as f64 * 1e-9;
        let cycle = Cycle::new(&self.cycle, period_s).map_err(|e| ConfigError::Field {
            field: format!("cycle.{}", e.param),
            value: e.value,
            allowed: e.allowed,
        })?;
        Ok((backend, cycle))
    }

    /// The control period, ns (the backend's).
    pub fn period_ns(&self) -> u64 {
        match self.backend.kind {
            BackendKind::Sim => self.sim.period_ns,
            BackendKind::Comedi => self.comedi.period_ns,
            BackendKind::Can => self.can.period_ns,
        }
    }

    /// One line saying what this config would run (for `rig check-config`).
    pub fn describe(&self) -> String {
        let period = self.period_ns();
        let backend = match self.backend.kind {
            BackendKind::Comedi => self.comedi.describe(),
            BackendKind::Can => crate::can::CanBackend::describe(self),
            BackendKind::Sim => {
                let s = &self.sim;
                let plant = match s.model {
                    sim_hal::SimModel::Bed => format!("{} kg / {} N/m bed", s.plant.mass_kg, s.plant.stiffness_n_per_m),
                    sim_hal::SimModel::QuarterCar => {
                        let q = &s.quarter_car;
                        format!(
                            "quarter car {} / {} kg, {} / {} N/m",
                            q.sprung_mass_kg,
                            q.unsprung_mass_kg,
                            q.suspension_stiffness_n_per_m,
                            q.tyre_stiffness_n_per_m
                        )
                    }
                };
                format!(
                    "sim backend ({plant}, {} damper, {} sensors, {} excitation)",
                    s.damper.model_name(),
                    if s.sensors.ideal { "ideal" } else { "realistic" },
                    excitation_name(&s.excitation)
                )
            }
        };
        let law = &self.cycle.law;
        let params: Vec<String> = law
            .param_names()
            .iter()
            .filter_map(|p| controllers::LawKind::param(law, p).map(|v| format!("{p} {v}")))
            .collect();
        let rt = &self.rt;
        let cpu = rt.cpu.map_or("any CPU".to_string(), |c| format!("CPU {c}"));
        let duration =
            if rt.duration_s > 0.0 { format!("for {} s", rt.duration_s) } else { "until signalled".to_string() };
        let log = if self.log.enabled { format!("log to {}", self.log.dir.display()) } else { "no log".to_string() };
        format!(
            "{backend} at {} Hz ({period} ns), law {} ({}), SCHED_FIFO {} on {cpu}{}, {} if refused, {duration}, {log}",
            1e9 / period as f64,
            law.name(),
            params.join(", "),
            rt.priority,
            if rt.lock_memory { ", memory locked" } else { "" },
            rt.on_refused.name(),
        )
    }

    fn check_rt(&self) -> Result<(), ConfigError> {
        let rt = &self.rt;
        if !(1..=99).contains(&rt.priority) {
            return Err(ConfigError::field("rt.priority", rt.priority, "must be in 1..=99 (SCHED_FIFO priority)"));
        }
        if let Some(cpu) = rt.cpu {
            let allowed = allowed_cpus();
            if !allowed.is_empty() && !allowed.contains(&cpu) {
                let list: Vec<String> = allowed.iter().map(|c| c.to_string()).collect();
                return Err(ConfigError::field(
                    "rt.cpu",
                    cpu,
                    format!("must be a CPU this process may run on: one of {}", list.join(", ")),
                ));
            }
        }
        if !(rt.duration_s.is_finite() && rt.duration_s >= 0.0 && rt.duration_s <= 1e9) {
            return Err(ConfigError::field(
                "rt.duration_s",
                rt.duration_s,
                "must be a finite number of seconds in [0, 1e9] (0 = until signalled)",
            ));
        }
        if rt.stack_prefault_bytes > MAX_STACK_PREFAULT {
            return Err(ConfigError::field(
                "rt.stack_prefault_bytes",
                rt.stack_prefault_bytes,
                format!("must be at most {MAX_STACK_PREFAULT} (64 MiB)"),
            ));
        }
        Ok(())
    }

    fn check_control(&self) -> Result<(), ConfigError> {
        self.control.validate().map_err(|e| ConfigError::field("control", "", e.to_string()))
    }

    fn check_overrun(&self) -> Result<(), ConfigError> {
        let o = &self.overrun;
        for (name, v) in
            [("overrun.startup_window_s", o.startup_window_s), ("overrun.recover_after_s", o.recover_after_s)]
        {
            if !(v.is_finite() && (0.0..=1e6).contains(&v)) {
                return Err(ConfigError::field(name, v, "must be a finite number of seconds in [0, 1e6]"));
            }
        }
        Ok(())
    }

    fn check_log(&self) -> Result<(), ConfigError> {
        match self.log.validate() {
            Ok(()) => Ok(()),
            Err(crate::log::LogError::Config { field, value, reason }) => {
                Err(ConfigError::field(format!("log.{field}"), value, reason))
            }
            Err(e) => Err(ConfigError::field("log", "", e.to_string())),
        }
    }

    fn check_test(&self) -> Result<(), ConfigError> {
        let mut prev: Option<(usize, StallConfig)> = None;
        for (i, s) in self.test.stalls.iter().enumerate() {
            if !(1..=MAX_STALL_PERIODS).contains(&s.periods) {
                return Err(ConfigError::field(
                    format!("test.stalls[{i}].periods"),
                    s.periods,
                    format!("must be in 1..={MAX_STALL_PERIODS}"),
                ));
            }
            if let Some((j, p)) = prev {
                let first_free = p.at_cycle + p.periods + 1;
                if s.at_cycle < first_free {
                    return Err(ConfigError::field(
                        format!("test.stalls[{i}].at_cycle"),
                        s.at_cycle,
                        format!(
                            "must be at least {first_free}: stalls must be in order and after the cycles test.stalls[{j}] \
                             skips (the next cycle after a stall of p periods at k is k + p + 1)"
                        ),
                    ));
                }
            }
            prev = Some((i, *s));
        }
        Ok(())
    }
}

/// The CPUs this process may run on (empty if the OS does not say).
pub fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; sched_getaffinity fills it for this thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&c| libc::CPU_ISSET(c, &set)).collect()
    }
}

fn quoted(names: &[&str]) -> String {
    names.iter().map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", ")
}

fn excitation_name(e: &sim_hal::Excitation) -> String {
    use sim_hal::Excitation as E;
    match e {
        E::None => "no".into(),
        E::Sine { amplitude_m, freq_hz } => format!("{} mm {freq_hz} Hz sine", amplitude_m * 1e3),
        E::SteppedSine { freqs_hz, .. } => format!("{}-step stepped-sine", freqs_hz.len()),
        E::LinearSweep { f_start_hz, f_end_hz, duration_s, .. } => {
            format!("{f_start_hz} to {f_end_hz} Hz linear sweep over {duration_s} s")
        }
        E::LogSweep { f_start_hz, f_end_hz, duration_s, .. } => {
            format!("{f_start_hz} to {f_end_hz} Hz log sweep over {duration_s} s")
        }
        E::Triangle { .. } => "triangle".into(),
    }
}

/// Turn a toml error into file:line:column and a message that starts with the field path.
///
/// The parser reports byte spans, not paths, so the path is rebuilt from the text: the enclosing
/// `[table]` header and the keys on the span's line. Tables that serde buffers (internally tagged ones
/// such as `[sim.damper]` and `[cycle.law]`, and `[sim.plant]`) come back with a span covering the whole
/// document; those are deserialised again one by one to find which one fails and, from the value the
/// message quotes, which key.
fn toml_error(text: &str, file: &Path, e: &toml::de::Error) -> ConfigError {
    let at = |offset: usize| {
        let offset = offset.min(text.len());
        let line = text[..offset].matches('\n').count() + 1;
        let line_start = text[..offset].rfind('\n').map_or(0, |i| i + 1);
        (line, text[line_start..offset].chars().count() + 1)
    };
    let message = e.message().trim().replace('\n', "; ");
    let span = e.span().unwrap_or(0..0);
    let root = match text.parse::<toml::Table>() {
        Ok(t) => t,
        Err(_) => {
            let (line, column) = at(span.start);
            return ConfigError::Toml {
                file: file.to_path_buf(),
                line,
                column,
                message: format!("TOML syntax error: {message}"),
            };
        }
    };
    let on_one_line = span.end > span.start && !text[span.clone()].trim_end().contains('\n');
    if on_one_line {
        let (line, column) = at(span.start);
        let message = match field_path(text, span.start, span.end) {
            Some(p) => format!("{p}: {message}"),
            None => message,
        };
        return ConfigError::Toml { file: file.to_path_buf(), line, column, message };
    }
    match locate_buffered(&root) {
        Some((path, inner)) => {
            let (line, column) = key_line(text, &path).unwrap_or_else(|| at(span.start));
            ConfigError::Toml { file: file.to_path_buf(), line, column, message: inner }
        }
        None => {
            let (line, column) = at(span.start);
            ConfigError::Toml { file: file.to_path_buf(), line, column, message }
        }
    }
}

/// The dotted path of the key whose span starts at `start`: the enclosing `[table]` header, the
/// outermost key on the line and, inside inline tables, the innermost one.
fn field_path(text: &str, start: usize, end: usize) -> Option<String> {
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let mut header = String::new();
    for l in text[..line_start].lines() {
        if let Some(h) = header_of(l) {
            header = h;
        }
    }
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let line = &text[line_start..line_end];
    if let Some(h) = header_of(line) {
        // The span is the table itself.
        return Some(h);
    }
    // Every `key =` before the span on this line, outermost first.
    let mut keys: Vec<String> = Vec::new();
    let mut rest = &text[line_start..start];
    while let Some(eq) = rest.find('=') {
        let key = rest[..eq].rsplit(['{', ',', '[']).next().unwrap_or("").trim().trim_matches('"');
        if !key.is_empty() && !key.contains(char::is_whitespace) {
            keys.push(key.to_string());
        }
        rest = &rest[eq + 1..];
    }
    // An unknown field's span is the key itself.
    let spanned = text[start..end].trim();
    if !spanned.is_empty() && text.get(end.min(line_end)..line_end).is_some_and(|r| r.trim_start().starts_with('=')) {
        keys.push(spanned.trim_matches('"').to_string());
    }
    if keys.len() > 2 {
        keys.drain(1..keys.len() - 1);
    }
    let parts: Vec<String> = std::iter::once(header).filter(|h| !h.is_empty()).chain(keys).collect();
    (!parts.is_empty()).then(|| parts.join("."))
}

/// `[a.b]` or `[[a.b]]` -> `a.b`.
fn header_of(line: &str) -> Option<String> {
    let t = line.trim();
    if !t.starts_with('[') {
        return None;
    }
    let end = t.find(']')?;
    Some(t[..end].trim_start_matches('[').trim().to_string())
}

/// The line and column of `path`'s key (or its table header) in `text`.
fn key_line(text: &str, path: &str) -> Option<(usize, usize)> {
    let (table, key) = path.rsplit_once('.').unwrap_or(("", path));
    let mut header = String::new();
    let mut header_line = None;
    for (i, l) in text.lines().enumerate() {
        if let Some(h) = header_of(l) {
            header = h;
            if header == path {
                header_line = Some((i + 1, 1));
            }
            continue;
        }
        let t = l.trim_start();
        if header == table && t.starts_with(key) && t[key.len()..].trim_start().starts_with('=') {
            return Some((i + 1, l.len() - t.len() + 1));
        }
    }
    header_line.or_else(|| {
        text.lines().enumerate().find(|(_, l)| header_of(l).as_deref() == Some(table)).map(|(i, _)| (i + 1, 1))
    })
}

/// Deserialise the tables serde buffers one at a time, innermost first; the first that fails gives its
/// path (refined to the key whose value the message quotes) and the message, starting with that path.
fn locate_buffered(root: &toml::Table) -> Option<(String, String)> {
    use controllers::current_map::CurrentMapConfig;
    use controllers::estimator::EstimatorConfig;
    use controllers::shaping::ShapingConfig;
    use controllers::LawKind;
    use sim_hal::{DamperConfig, Excitation, PlantConfig, SensorsConfig};

    fn check<T: serde::de::DeserializeOwned>(v: &toml::Value) -> Result<(), String> {
        T::deserialize(v.clone()).map(drop).map_err(|e| e.message().trim().replace('\n', "; "))
    }
    type Check = fn(&toml::Value) -> Result<(), String>;
    let checks: [(&str, Check); 23] = [
        ("sim.plant", check::<PlantConfig>),
        ("sim.damper", check::<DamperConfig>),
        ("sim.excitation", check::<Excitation>),
        ("sim.sensors", check::<SensorsConfig>),
        ("cycle.law", check::<LawKind>),
        ("cycle.current_map", check::<CurrentMapConfig>),
        ("cycle.estimator", check::<EstimatorConfig>),
        ("cycle.shaping", check::<ShapingConfig>),
        ("cycle.limits", check::<crate::safety::LimitsConfig>),
        ("sim", check::<SimConfig>),
        ("cycle", check::<CycleConfig>),
        ("backend", check::<BackendConfig>),
        ("rt", check::<RtConfig>),
        ("overrun", check::<OverrunConfig>),
        ("log", check::<LogConfig>),
        ("test", check::<TestConfig>),
        ("comedi.a_base", check::<crate::comedi_config::AccelChannel>),
        ("comedi.a_mass", check::<crate::comedi_config::AccelChannel>),
        ("comedi.x_rel", check::<crate::comedi_config::DisplacementChannel>),
        ("comedi.force", check::<crate::comedi_config::ForceChannel>),
        ("comedi.damper", check::<crate::comedi_config::DamperOutput>),
        ("comedi.shaker", check::<crate::comedi_config::ShakerOutput>),
        ("comedi", check::<crate::comedi_config::ComediConfig>),
    ];
    for (path, check) in checks {
        let mut v = Some(root);
        let mut value = None;
        for (i, part) in path.split('.').enumerate() {
            let t = v?;
            match t.get(part) {
                Some(toml::Value::Table(sub)) => {
                    v = Some(sub);
                    if i == path.matches('.').count() {
                        value = t.get(part);
                    }
                }
                _ => {
                    v = None;
                    break;
                }
            }
        }
        let (Some(table), Some(value)) = (v, value) else { continue };
        let Err(msg) = check(value) else { continue };
        // "plant.preset = ...": the sim's own relative path.
        let last = path.rsplit('.').next().unwrap_or(path);
        if let Some(parent) = path.strip_suffix(last).filter(|p| !p.is_empty()) {
            if msg.starts_with(&format!("{last}.")) {
                return Some((format!("{parent}{}", msg.split(' ').next().unwrap_or(last)), format!("{parent}{msg}")));
            }
        }
        for field in ["missing field", "unknown field"] {
            if let Some(name) = msg.strip_prefix(field).and_then(|r| r.trim().split('`').nth(1)) {
                return Some((format!("{path}.{name}"), format!("{path}.{name}: {msg}")));
            }
        }
        let quoted: Vec<&String> = table
            .iter()
            .filter(|(_, v)| {
                let shown = match v {
                    toml::Value::Boolean(b) => format!("boolean `{b}`"),
                    toml::Value::String(s) => format!("string {s:?}"),
                    toml::Value::Integer(i) => format!("integer `{i}`"),
                    toml::Value::Float(f) => format!("floating point `{f}`"),
                    _ => return false,
                };
                msg.contains(&shown)
            })
            .map(|(k, _)| k)
            .collect();
        let at = match quoted.as_slice() {
            [key] => format!("{path}.{key}"),
            _ => path.to_string(),
        };
        return Some((at.clone(), format!("{at}: {msg}")));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<DaemonConfig, ConfigError> {
        DaemonConfig::parse(text, Path::new("t.toml"))
    }

    fn err(text: &str) -> String {
        match parse(text) {
            Ok(c) => c.validate().expect_err("config should be rejected").to_string(),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn defaults_build() {
        let cfg = parse("").unwrap();
        assert_eq!(cfg, DaemonConfig::default());
        cfg.validate().unwrap();
        assert!(cfg.describe().contains("nrs"), "{}", cfg.describe());
    }

    #[test]
    fn errors_name_the_field() {
        let e = err("[rt]\npriority = 120\n");
        assert!(e.contains("rt.priority = 120") && e.contains("1..=99"), "{e}");
        let e = err("[rt]\nprio = 1\n");
        assert!(e.starts_with("t.toml:2:1: rt.prio: unknown field `prio`"), "{e}");
        let e = err("[rt]\npriority = \"high\"\n");
        assert!(e.starts_with("t.toml:2:12: rt.priority: invalid type"), "{e}");
        let e = err("[test]\nstalls = [{ at_cycle = 10, periods = \"x\" }]\n");
        assert!(e.contains("test.stalls.periods: invalid type"), "{e}");
        // Tagged tables are buffered by serde: the path is found by deserialising them one by one.
        let e = err("[sim.damper]\nmodel = \"mr\"\nc0 = true\n");
        assert!(e.starts_with("t.toml:3:1: sim.damper.c0: invalid type: boolean `true`"), "{e}");
        let e = err("[cycle.law]\nlaw = \"lrd\"\n");
        assert!(e.starts_with("t.toml:1:1: cycle.law.delta_m: missing field"), "{e}");
        let e = err("[sim.plant]\npreset = \"nope\"\n");
        assert!(e.contains("sim.plant.preset = nope: must be one of test-bed"), "{e}");
        let e = err("[cycle.law]\nlaw = \"nrs\"\nbeta = 0.9\ngamma = 0.7\n");
        assert!(e.contains("cycle.law.beta = 0.9"), "{e}");
        let e = err("[rt\npriority = 1\n");
        assert!(e.starts_with("t.toml:1:4: TOML syntax error"), "{e}");
        let e = err("[test]\nstalls = [{ at_cycle = 10, periods = 2 }, { at_cycle = 12, periods = 1 }]\n");
        assert!(e.contains("test.stalls[1].at_cycle = 12") && e.contains("at least 13"), "{e}");
        let e = err("[log]\nzstd_level = 99\n");
        assert!(e.starts_with("log.zstd_level = 99"), "{e}");
        let e = err("[overrun]\nrecover_after_s = -1\n");
        assert!(e.starts_with("overrun.recover_after_s = -1"), "{e}");
        let e = err("[rt]\ncpu = 100000\n");
        assert!(e.starts_with("rt.cpu = 100000: must be a CPU this process may run on"), "{e}");
    }

    #[test]
    fn round_trips_through_toml() {
        let cfg = DaemonConfig::default();
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(parse(&text).unwrap(), cfg);
    }
}

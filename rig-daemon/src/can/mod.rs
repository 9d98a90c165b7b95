//! The SocketCAN backend as the daemon uses it (`[backend] kind = "can"`, `[can]`, docs/can.md), and
//! the two CAN tools: `rig sim-node` (the simulated bed as a CAN node, [`node`]) and `rig can-check`
//! (commissioning, [`check`]).
//!
//! [`CanBackend`] wraps [`hal::can::CanRig`] with the shaker drive: the excitation (`[sim.excitation]`,
//! or an experiment step's) is generated on the daemon's clock and sent in the command frame through
//! [`hal::Command::shaker`], so a real shaker controller and the simulated node see the same setpoint.

pub mod check;
pub mod node;

use hal::can::{CanConfigError, CanRig, CompiledSignal};
use hal::{Command, HalError, Rig, Sample};
use sim_hal::{DriveLimit, Excitation, PreparedExcitation, SimConfig, SimError, SimRig};

use crate::config::{ConfigError, DaemonConfig};

/// The `[sim]` table with the CAN control period: what `rig sim-node` simulates and what the shaker
/// drive's excitation is validated against.
pub fn node_sim_config(cfg: &DaemonConfig) -> SimConfig {
    let mut s = cfg.sim.clone();
    s.period_ns = cfg.can.period_ns;
    s
}

/// A [`CanConfigError`] as the daemon's [`ConfigError`] (same field path, value and fix).
pub fn config_error(e: CanConfigError) -> ConfigError {
    match e {
        CanConfigError::Mapping { field, value, reason } => ConfigError::Field { field, value, allowed: reason },
        other => {
            let text = other.to_string();
            let (field, rest) = text.split_once(" = ").unwrap_or(("can.dbc", text.as_str()));
            let (value, allowed) = rest.split_once(": ").unwrap_or((rest, ""));
            ConfigError::Field { field: field.into(), value: value.into(), allowed: allowed.into() }
        }
    }
}

/// What a command signal can carry, SI units: (lowest, highest, half a resolution step). Its raw
/// width bounds it, and so does its DBC `[min|max]` when the DBC gives one.
fn si_range(sig: &CompiledSignal) -> (f64, f64, f64) {
    let (a, b) = sig.codec.range();
    let (mut lo, mut hi) = ((a * sig.scale).min(b * sig.scale), (a * sig.scale).max(b * sig.scale));
    if let Some((l, h)) = sig.limits {
        (lo, hi) = (lo.max(l), hi.min(h));
    }
    (lo, hi, sig.codec.resolution() * sig.scale.abs() * 0.5)
}

/// The shaker drive goes out as y in [-peak, peak]: the largest peak the drive signal carries, and
/// the error text (signal, message, DBC, range, fix) for an excitation beyond it.
fn shaker_limit(cfg: &DaemonConfig, message: &str, sig: &CompiledSignal) -> DriveLimit {
    let (lo, hi, half_step) = si_range(sig);
    DriveLimit {
        max_m: (-lo).min(hi).max(0.0) + half_step,
        why: format!(
            "the shaker drive signal {} (can.command.shaker, message {message}, DBC {}) carries only [{lo}, {hi}] m, \
             and the drive swings to +/- the amplitude; lower the amplitude or widen the signal (bits or factor) in \
             the DBC",
            sig.name,
            cfg.can.dbc.display()
        ),
    }
}

/// Every current the loop can command (0 ..= I_max, and the fail-safe current) must be a value of
/// the command signal: the frame would otherwise carry a saturated, wrong current.
fn check_current_range(cfg: &DaemonConfig, sig: &CompiledSignal) -> Result<(), ConfigError> {
    let (lo, hi, half_step) = si_range(sig);
    let limits = &cfg.cycle.limits;
    for (field, v) in [
        ("cycle.limits.i_max_a", limits.i_max_a),
        ("cycle.limits.fail_safe_a", limits.fail_safe_a),
        ("cycle.limits (0 A)", 0.0),
    ] {
        if v < lo - half_step || v > hi + half_step {
            return Err(ConfigError::field(
                field,
                v,
                format!(
                    "the command signal {} (can.command.current, DBC {}) carries only [{lo}, {hi}] A; lower the \
                     limit or widen the signal in the DBC",
                    sig.name,
                    cfg.can.dbc.display()
                ),
            ));
        }
    }
    Ok(())
}

fn sim_error(e: SimError) -> ConfigError {
    match e {
        SimError::Param { param, value, allowed } => {
            let field = if param == "period_ns" { "can.period_ns".to_string() } else { format!("sim.{param}") };
            ConfigError::Field { field, value, allowed }
        }
    }
}

/// The SocketCAN rig plus the shaker drive it generates.
pub struct CanBackend {
    rig: CanRig,
    /// Validates and prepares excitations for the CAN period (never advanced).
    exc_rig: SimRig,
    /// The running excitation, when the command frame has a shaker signal.
    drive: Option<PreparedExcitation>,
    /// Monotonic time the running excitation started, ns (0: at the next write).
    exc_t0_ns: u64,
    last: Command,
}

impl CanBackend {
    /// Compile the DBC and the mapping of `cfg` (no socket is opened).
    pub fn new(cfg: &DaemonConfig) -> Result<CanBackend, ConfigError> {
        let rig = CanRig::new(&cfg.can).map_err(config_error)?;
        check_current_range(cfg, &rig.receiver().layout().tx.current)?;
        let tx = &rig.receiver().layout().tx;
        let mut exc_rig = SimRig::new(&node_sim_config(cfg)).map_err(sim_error)?;
        // Every excitation the drive generates (the config's, an experiment step's) must fit the
        // signal: a larger one would go out saturated in the frame, silently.
        if let Some(s) = &tx.shaker {
            exc_rig = exc_rig.with_drive_limit(shaker_limit(cfg, &tx.name, s)).map_err(sim_error)?;
        }
        let drive = match tx.shaker {
            Some(_) => Some(exc_rig.prepare_excitation(cfg.sim.excitation.clone()).map_err(sim_error)?),
            None => None,
        };
        Ok(CanBackend { rig, exc_rig, drive, exc_t0_ns: 0, last: Command::default() })
    }

    /// Open the socket.
    pub fn open(&mut self) -> Result<(), HalError> {
        self.rig.open()
    }

    /// The CAN rig.
    pub fn rig(&self) -> &CanRig {
        &self.rig
    }

    /// The event of the interface opened again after it vanished, once (see [`CanRig::take_reopened`]).
    pub fn take_reopened(&mut self) -> Option<crate::events::EventKind> {
        let device = self.rig.interface();
        self.rig.take_reopened().map(|(attempts, gone_ms)| crate::events::EventKind::HalReopened {
            device,
            attempts,
            gone_ms,
        })
    }

    /// The last command written, with the shaker drive that went out.
    pub fn last(&self) -> Command {
        self.last
    }

    /// One line for `rig check-config`.
    pub fn describe(cfg: &DaemonConfig) -> String {
        let c = &cfg.can;
        let sync = if c.sync { format!("SYNC {:#x} each cycle", c.sync_id) } else { "no SYNC".into() };
        format!("can backend ({}, DBC {}, {sync})", c.interface, c.dbc.display())
    }

    /// Prepare excitation `e` for the shaker drive.
    pub fn prepare_excitation(&self, e: &Excitation) -> Result<PreparedExcitation, SimError> {
        self.exc_rig.prepare_excitation(e.clone())
    }

    /// The excitation the shaker drive generates, when the config maps a drive signal.
    pub fn drive_excitation(&self) -> Option<&Excitation> {
        self.drive.as_ref().map(|d| d.excitation())
    }

    /// The rig that prepares the drive's excitations (timing only; its plant is not used).
    pub fn drive_generator(&self) -> &SimRig {
        &self.exc_rig
    }

    /// Switch the shaker drive to `p` now (its clock starts at the next write).
    pub fn switch_excitation(&mut self, p: &mut PreparedExcitation) {
        if let Some(d) = self.drive.as_mut() {
            std::mem::swap(d, p);
            self.exc_t0_ns = 0;
        }
    }
}

impl Rig for CanBackend {
    #[inline]
    fn read(&mut self) -> Result<Sample, HalError> {
        self.rig.read()
    }

    #[inline]
    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        let mut cmd = *cmd;
        if cmd.shaker.is_none() {
            if let Some(d) = &self.drive {
                let now = hal::can::rig::monotonic_ns();
                if self.exc_t0_ns == 0 {
                    self.exc_t0_ns = now;
                }
                cmd.shaker = Some(d.excitation().motion((now - self.exc_t0_ns) as f64 * 1e-9).y);
            }
        }
        self.last = cmd;
        self.rig.write(&cmd)
    }

    fn period_ns(&self) -> u64 {
        self.rig.period_ns()
    }
}

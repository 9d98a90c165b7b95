//! Fault injection (docs/faults.md): a schedule of sensor and HAL faults, given explicitly
//! (`[[sim.faults]]`) and/or drawn from a seed (`[sim.random_faults]`), applied in `read` and `write`.
//!
//! Sensor faults change what a signal reports, not the plant: dropout (no new value: `Stale`, the last
//! value held), stuck (the value frozen but reported `Fresh`), spike (an offset added), NaN, infinity,
//! drift (a bias ramp), rail (saturated: `OutOfRange`), delay (the value from `magnitude` seconds ago).
//! HAL faults make `read` or `write` fail (a failed write leaves the damper on its previous command;
//! the plant still advances, time does not stop for a broken amplifier link). Each start and end is
//! queued as a [`FaultTransition`] for the runner to log. Allocation-free once built.

use serde::{Deserialize, Serialize};

use crate::error::SimError;
use hal::{Signal, SignalStatus};

/// Which signal a sensor fault hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultSignal {
    /// Base accelerometer.
    ABase,
    /// Mass accelerometer.
    AMass,
    /// Displacement sensor.
    XRel,
    /// Load cell.
    Force,
    /// All four.
    All,
}

impl FaultSignal {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            FaultSignal::ABase => "a-base",
            FaultSignal::AMass => "a-mass",
            FaultSignal::XRel => "x-rel",
            FaultSignal::Force => "force",
            FaultSignal::All => "all",
        }
    }

    fn hits(self, i: usize) -> bool {
        match self {
            FaultSignal::All => true,
            s => s as usize == i,
        }
    }
}

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// No new value: `Stale`, the last value held.
    Dropout,
    /// The value freezes but is reported `Fresh` (only a plausibility check can tell).
    Stuck,
    /// `magnitude` (SI units of the signal) is added.
    Spike,
    /// The value is NaN.
    Nan,
    /// The value is +infinity.
    Infinite,
    /// A bias ramping at `magnitude` SI units per second from the fault's start.
    Drift,
    /// The reading sits at a rail: `OutOfRange`.
    Rail,
    /// The value is `magnitude` seconds old (a slow filter, a buffering node).
    Delay,
    /// `read` fails.
    ReadError,
    /// `write` fails (the damper keeps its previous command).
    WriteError,
}

impl FaultKind {
    /// Config name.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Dropout => "dropout",
            FaultKind::Stuck => "stuck",
            FaultKind::Spike => "spike",
            FaultKind::Nan => "nan",
            FaultKind::Infinite => "infinite",
            FaultKind::Drift => "drift",
            FaultKind::Rail => "rail",
            FaultKind::Delay => "delay",
            FaultKind::ReadError => "read-error",
            FaultKind::WriteError => "write-error",
        }
    }

    /// The sensor kinds (the rest fail the HAL call).
    pub const SENSOR: [FaultKind; 8] = [
        FaultKind::Dropout,
        FaultKind::Stuck,
        FaultKind::Spike,
        FaultKind::Nan,
        FaultKind::Infinite,
        FaultKind::Drift,
        FaultKind::Rail,
        FaultKind::Delay,
    ];
}

/// One scheduled fault (`[[sim.faults]]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultConfig {
    /// Start, s of simulated time.
    pub at_s: f64,
    /// Length, s; 0 = one sample.
    #[serde(default)]
    pub duration_s: f64,
    /// What goes wrong.
    pub kind: FaultKind,
    /// The signal (sensor kinds only; default all).
    #[serde(default = "all")]
    pub signal: FaultSignal,
    /// Spike size, drift rate per s or delay in s (SI units of the signal); unused by the others.
    #[serde(default)]
    pub magnitude: f64,
}

fn all() -> FaultSignal {
    FaultSignal::All
}

/// A seeded random schedule (`[sim.random_faults]`), for soak runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomFaults {
    /// Seed of the draw (independent of the sensor noise seed).
    pub seed: u64,
    /// Number of faults.
    pub count: usize,
    /// Faults start between `from_s` and `to_s`.
    pub from_s: f64,
    /// See `from_s`.
    pub to_s: f64,
    /// Longest fault, s (lengths are uniform in [0, max_duration_s]).
    pub max_duration_s: f64,
    /// Kinds to draw from (default: every kind); magnitudes: spike 50 (m/s^2, or 0.05 m on x-rel),
    /// drift 2 per s, delay 0.01 s.
    #[serde(default)]
    pub kinds: Vec<FaultKind>,
}

/// Most faults a schedule may hold.
pub const MAX_FAULTS: usize = 100_000;
/// Longest delay fault, s.
pub const MAX_DELAY_S: f64 = 1.0;

/// A fault starting or ending, for the runner's log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultTransition {
    /// Index in the compiled schedule (explicit faults first, in config order, then the random ones).
    pub index: usize,
    /// The kind.
    pub kind: FaultKind,
    /// The signal.
    pub signal: FaultSignal,
    /// True at the start, false at the end.
    pub start: bool,
}

#[derive(Debug, Clone, Copy)]
struct Compiled {
    start: u64,
    /// Exclusive end cycle.
    end: u64,
    kind: FaultKind,
    signal: FaultSignal,
    magnitude: f64,
    delay: usize,
}

/// The compiled schedule and its state.
#[derive(Debug, Clone)]
pub(crate) struct Faults {
    list: Vec<Compiled>,
    /// Index of the next fault to start (the list is sorted by start).
    next: usize,
    active: Vec<usize>,
    /// Values held by dropout / stuck faults and the value at each fault's start, per fault.
    held: Vec<[f64; 4]>,
    /// Ring of the last samples, for delay faults.
    ring: Vec<[f64; 4]>,
    ring_pos: usize,
    queue: Vec<FaultTransition>,
    period_s: f64,
}

/// Transitions kept for the runner; more in one cycle are dropped (the runner drains every cycle).
const QUEUE: usize = 64;

fn check(cond: bool, param: String, value: impl std::fmt::Display, allowed: &str) -> Result<(), SimError> {
    if cond {
        Ok(())
    } else {
        Err(SimError::param(param, value, allowed))
    }
}

/// Check the configured faults.
pub fn validate(faults: &[FaultConfig], random: Option<&RandomFaults>) -> Result<(), SimError> {
    check(faults.len() <= MAX_FAULTS, "faults".into(), faults.len(), "at most 100000 entries")?;
    for (i, f) in faults.iter().enumerate() {
        let p = |field: &str| format!("faults[{i}].{field}");
        check(f.at_s.is_finite() && f.at_s >= 0.0, p("at_s"), f.at_s, "must be >= 0 s")?;
        check(f.duration_s.is_finite() && f.duration_s >= 0.0, p("duration_s"), f.duration_s, "must be >= 0 s")?;
        check(f.magnitude.is_finite(), p("magnitude"), f.magnitude, "must be finite")?;
        if f.kind == FaultKind::Delay {
            check(
                f.magnitude > 0.0 && f.magnitude <= MAX_DELAY_S,
                p("magnitude"),
                f.magnitude,
                "a delay fault's magnitude is its delay: in (0, 1] s",
            )?;
        }
    }
    if let Some(r) = random {
        check(r.count <= MAX_FAULTS, "random_faults.count".into(), r.count, "at most 100000")?;
        check(r.from_s.is_finite() && r.from_s >= 0.0, "random_faults.from_s".into(), r.from_s, "must be >= 0 s")?;
        check(r.to_s.is_finite() && r.to_s >= r.from_s, "random_faults.to_s".into(), r.to_s, "must be >= from_s")?;
        check(
            r.max_duration_s.is_finite() && r.max_duration_s >= 0.0,
            "random_faults.max_duration_s".into(),
            r.max_duration_s,
            "must be >= 0 s",
        )?;
    }
    Ok(())
}

/// splitmix64: a tiny, well-known seeded generator for the draw (the sensor noise has its own).
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn uniform(state: &mut u64) -> f64 {
    (splitmix(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// The explicit faults followed by the random draw, in that order.
pub fn schedule(faults: &[FaultConfig], random: Option<&RandomFaults>) -> Vec<FaultConfig> {
    let mut out = faults.to_vec();
    if let Some(r) = random {
        let kinds: Vec<FaultKind> = if r.kinds.is_empty() {
            FaultKind::SENSOR.iter().copied().chain([FaultKind::ReadError, FaultKind::WriteError]).collect()
        } else {
            r.kinds.clone()
        };
        let signals = [FaultSignal::ABase, FaultSignal::AMass, FaultSignal::XRel, FaultSignal::Force, FaultSignal::All];
        let mut s = r.seed;
        for _ in 0..r.count {
            let at_s = r.from_s + uniform(&mut s) * (r.to_s - r.from_s);
            let duration_s = uniform(&mut s) * r.max_duration_s;
            let kind = kinds[(splitmix(&mut s) % kinds.len() as u64) as usize];
            let signal = signals[(splitmix(&mut s) % signals.len() as u64) as usize];
            let magnitude = match kind {
                FaultKind::Spike if signal == FaultSignal::XRel => 0.05,
                FaultKind::Spike => 50.0,
                FaultKind::Drift => 2.0,
                FaultKind::Delay => 0.01,
                _ => 0.0,
            };
            out.push(FaultConfig { at_s, duration_s, kind, signal, magnitude });
        }
    }
    out
}

impl Faults {
    /// Compile `list` for a control period of `period_ns` (validated configs only).
    pub(crate) fn new(list: &[FaultConfig], period_ns: u64) -> Faults {
        let period_s = period_ns as f64 * 1e-9;
        let cycle = |s: f64| (s / period_s).round().max(0.0) as u64;
        let mut compiled: Vec<Compiled> = list
            .iter()
            .map(|f| {
                let start = cycle(f.at_s);
                Compiled {
                    start,
                    end: start + cycle(f.duration_s).max(1),
                    kind: f.kind,
                    signal: f.signal,
                    magnitude: f.magnitude,
                    delay: if f.kind == FaultKind::Delay { cycle(f.magnitude).max(1) as usize } else { 0 },
                }
            })
            .collect();
        // Stable: faults starting together keep config order (their indices are positions after sorting).
        compiled.sort_by_key(|c| c.start);
        let ring_len = compiled.iter().map(|c| c.delay).max().unwrap_or(0) + 1;
        Faults {
            held: vec![[0.0; 4]; compiled.len()],
            active: Vec::with_capacity(compiled.len()),
            list: compiled,
            next: 0,
            ring: vec![[0.0; 4]; ring_len],
            ring_pos: 0,
            queue: Vec::with_capacity(QUEUE),
            period_s,
        }
    }

    /// True when no fault is configured (the read path then skips everything).
    pub(crate) fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    fn push(&mut self, index: usize, start: bool) {
        if self.queue.len() < QUEUE {
            let c = &self.list[index];
            self.queue.push(FaultTransition { index, kind: c.kind, signal: c.signal, start });
        }
    }

    /// Start and end faults for cycle `k`; `values` are this cycle's raw sensor values.
    fn advance(&mut self, k: u64, values: [f64; 4]) {
        let mut i = 0;
        while i < self.active.len() {
            let idx = self.active[i];
            if self.list[idx].end <= k {
                self.active.swap_remove(i);
                self.push(idx, false);
            } else {
                i += 1;
            }
        }
        while self.next < self.list.len() && self.list[self.next].start <= k {
            let idx = self.next;
            self.next += 1;
            if self.list[idx].end <= k {
                continue; // skipped over entirely (deadline skips)
            }
            // Dropout and stuck hold the last value before the fault.
            let prev = self.ring[(self.ring_pos + self.ring.len() - 1) % self.ring.len()];
            self.held[idx] = if k == 0 { values } else { prev };
            self.active.push(idx);
            self.push(idx, true);
        }
    }

    /// Apply the active sensor faults to `sig` at cycle `k`; true if a read error is active.
    pub(crate) fn on_read(&mut self, k: u64, sig: &mut [Signal; 4]) -> bool {
        let values = [sig[0].value, sig[1].value, sig[2].value, sig[3].value];
        self.advance(k, values);
        let len = self.ring.len();
        let mut read_error = false;
        for &idx in &self.active {
            let c = self.list[idx];
            if c.kind == FaultKind::ReadError {
                read_error = true;
                continue;
            }
            for (i, s) in sig.iter_mut().enumerate() {
                if !c.signal.hits(i) || s.status == SignalStatus::Missing {
                    continue;
                }
                match c.kind {
                    FaultKind::Dropout => *s = Signal { value: self.held[idx][i], status: SignalStatus::Stale },
                    FaultKind::Stuck => s.value = self.held[idx][i],
                    FaultKind::Spike => s.value += c.magnitude,
                    FaultKind::Nan => s.value = f64::NAN,
                    FaultKind::Infinite => s.value = f64::INFINITY,
                    FaultKind::Drift => s.value += c.magnitude * (k - c.start) as f64 * self.period_s,
                    FaultKind::Rail => s.status = SignalStatus::OutOfRange,
                    FaultKind::Delay => {
                        let d = c.delay.min(len - 1);
                        s.value = self.ring[(self.ring_pos + len - d) % len][i];
                    }
                    FaultKind::ReadError | FaultKind::WriteError => {}
                }
            }
        }
        self.ring[self.ring_pos] = values;
        self.ring_pos = (self.ring_pos + 1) % len;
        read_error
    }

    /// True if a write error is active at cycle `k` (the write of the cycle read at `k`).
    pub(crate) fn write_fails(&self, k: u64) -> bool {
        self.active.iter().any(|&i| self.list[i].kind == FaultKind::WriteError && self.list[i].start <= k)
    }

    /// The oldest queued transition.
    pub(crate) fn take_transition(&mut self) -> Option<FaultTransition> {
        if self.queue.is_empty() {
            None
        } else {
            Some(self.queue.remove(0))
        }
    }
}

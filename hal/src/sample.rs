//! One cycle's worth of sensor data and the command sent back.

/// Quality of one signal in a [`Sample`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum SignalStatus {
    /// A new, plausible value from this cycle.
    #[default]
    Fresh = 0,
    /// No new value within the signal's staleness limit; `value` is the last one seen.
    Stale = 1,
    /// The raw reading sat at a rail or outside the plausible range.
    OutOfRange = 2,
    /// The backend has no such signal (or never received it).
    Missing = 3,
}

/// One measured quantity in SI units with its status.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Signal {
    /// Value in SI units. Only meaningful when `status` is `Fresh` (and finite).
    pub value: f64,
    /// Quality of `value`.
    pub status: SignalStatus,
}

impl Signal {
    /// A fresh reading.
    pub const fn fresh(value: f64) -> Self {
        Self { value, status: SignalStatus::Fresh }
    }
    /// A signal the backend does not provide.
    pub const fn missing() -> Self {
        Self { value: 0.0, status: SignalStatus::Missing }
    }
    /// True when the value is fresh and finite: the only case a law may use it.
    pub fn usable(&self) -> bool {
        self.status == SignalStatus::Fresh && self.value.is_finite()
    }
}

/// Everything the rig measured at one sampling instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Sampling instant, ns on the backend's monotonic clock.
    pub t_ns: u64,
    /// Base (shaker table) absolute acceleration, m/s^2.
    pub a_base: Signal,
    /// Sprung mass absolute acceleration, m/s^2.
    pub a_mass: Signal,
    /// Relative displacement x - y from the displacement sensor ("LVDT"), m.
    pub x_rel: Signal,
    /// Damper force, N (optional load cell; `Missing` when absent).
    pub force: Signal,
}

impl Sample {
    /// True when the three signals the laws need are usable.
    pub fn core_usable(&self) -> bool {
        self.a_base.usable() && self.a_mass.usable() && self.x_rel.usable()
    }
}

/// What the runner sends to the rig each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Damper amplifier current command, A (already clamped by the safety stage).
    pub current: f64,
    /// Optional shaker drive in SI units of the base motion (m); `None` leaves the excitation alone.
    pub shaker: Option<f64>,
}

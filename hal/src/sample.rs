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

/// The sensor frame a sample came from, on backends that receive frames (SocketCAN): what a log
/// needs to match each logged sample with the frame a node sent, and how long the node took.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameInfo {
    /// The frame's rolling counter, raw as received; `None` when the message has no counter.
    pub counter: Option<i64>,
    /// The frame's kernel receive time minus the send time of the last SYNC before it, ns; `None`
    /// when no SYNC is sent (or none went out before the frame).
    pub sync_latency_ns: Option<u64>,
}

/// Everything the rig measured at one sampling instant.
#[derive(Debug, Clone, Copy, PartialEq)]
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
    /// Unsprung mass absolute acceleration, m/s^2: the accelerometer on the axle of a 2-DOF rig
    /// (the damper's lower end). `Missing` on backends without one (the 1-DOF bed, where the
    /// damper's lower end is the base).
    pub a_unsprung: Signal,
    /// The frame carrying x_rel, when one arrived since the previous read (`None` otherwise, and
    /// always on backends without frames: the simulated bed, comedi).
    pub frame: Option<FrameInfo>,
}

impl Default for Sample {
    /// Time 0, every 1-DOF signal a fresh 0, `a_unsprung` missing (a default sample is a 1-DOF one), no frame.
    fn default() -> Self {
        Sample {
            t_ns: 0,
            a_base: Signal::default(),
            a_mass: Signal::default(),
            x_rel: Signal::default(),
            force: Signal::default(),
            a_unsprung: Signal::missing(),
            frame: None,
        }
    }
}

impl Sample {
    /// The absolute acceleration of the damper's lower end: `a_unsprung` when the backend has that
    /// sensor (any status but `Missing`), else `a_base`. What the relative and "base" states are
    /// estimated from; a 2-DOF rig whose axle accelerometer is stale or out of range gives that
    /// signal, never silently the road's.
    pub fn lower_accel(&self) -> Signal {
        if self.a_unsprung.status == SignalStatus::Missing {
            self.a_base
        } else {
            self.a_unsprung
        }
    }

    /// True when the three signals the laws need are usable: the lower end's acceleration
    /// ([`Sample::lower_accel`]), the mass's acceleration and the relative displacement.
    pub fn core_usable(&self) -> bool {
        self.lower_accel().usable() && self.a_mass.usable() && self.x_rel.usable()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lower_accel_is_the_unsprung_mass_when_the_backend_has_it() {
        let one_dof = Sample { a_base: Signal::fresh(1.0), ..Sample::default() };
        assert_eq!(one_dof.lower_accel(), Signal::fresh(1.0));
        assert!(one_dof.core_usable());
        let two_dof = Sample { a_unsprung: Signal::fresh(2.0), ..one_dof };
        assert_eq!(two_dof.lower_accel(), Signal::fresh(2.0));
        // A stale axle accelerometer makes the sample unusable even with a fresh road signal.
        let stale = Sample { a_unsprung: Signal { value: 2.0, status: SignalStatus::Stale }, ..one_dof };
        assert_eq!(stale.lower_accel().status, SignalStatus::Stale);
        assert!(!stale.core_usable());
        // ...and a bad road signal does not, when the axle's is fine (nothing on the car reads it).
        let bad_road = Sample { a_base: Signal { value: 0.0, status: SignalStatus::OutOfRange }, ..two_dof };
        assert!(bad_road.core_usable());
    }
}

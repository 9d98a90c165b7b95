//! What the estimator hands to a law, and what a law hands back.

/// Estimated states of the bed at one sample, as the laws see them.
///
/// Signs carry hysteresis against noise (see `estimator`); laws decide on the signs, not on the raw values,
/// so that a noisy zero crossing does not chatter the damper.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct States {
    /// Sample time, ns.
    pub t_ns: u64,
    /// High-pass filtered relative displacement x_r = x - y (offset removed), m.
    pub x_rel: f64,
    /// Relative velocity x_r', m/s.
    pub v_rel: f64,
    /// Absolute velocity of the sprung mass x', m/s.
    pub v_mass: f64,
    /// Absolute velocity of the base (or of the unsprung mass on a 2-DOF rig) y', m/s.
    pub v_base: f64,
    /// Absolute acceleration of the sprung mass x'', m/s^2: the mass accelerometer with its lag
    /// compensated (the estimator's), or the plant's (truth). Only the fuzzy law reads it.
    pub a_mass: f64,
    /// Sign of `x_rel` with hysteresis: +1 or -1.
    pub sx: i8,
    /// Sign of `v_rel` with hysteresis: +1 or -1.
    pub sv: i8,
    /// Sign of `v_mass` with hysteresis: +1 or -1.
    pub s_vmass: i8,
    /// Sign of `v_base` with hysteresis: +1 or -1.
    pub s_vbase: i8,
    /// False while filters settle; a law's output is not used then (the fail-safe current is).
    pub valid: bool,
}

impl States {
    /// These states with the sprung mass's absolute acceleration set to `a_mass` (m/s^2).
    pub fn with_a_mass(mut self, a_mass: f64) -> Self {
        self.a_mass = a_mass;
        self
    }
}

/// Which rule of a law fired; logged with every cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Branch {
    /// Constant damping (passive law).
    #[default]
    Constant = 0,
    /// Very high / maximum damping (zeta_max).
    Max = 1,
    /// High damping (Gamma * zeta_max), N-R-S.
    High = 2,
    /// Low damping (beta * zeta_max).
    Low = 3,
    /// Very low damping (Gamma * beta * zeta_max), N-R-S.
    VeryLow = 4,
    /// A continuous output (the fuzzy law's centroid): no single rule fired.
    Fuzzy = 5,
}

impl Branch {
    /// Short name for logs and tables.
    pub fn name(self) -> &'static str {
        match self {
            Branch::Constant => "constant",
            Branch::Max => "max",
            Branch::High => "high",
            Branch::Low => "low",
            Branch::VeryLow => "very-low",
            Branch::Fuzzy => "fuzzy",
        }
    }
}

/// A law's decision: the damping as a fraction of zeta_max (0..=1) and the branch that fired.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Demand {
    /// Damping fraction of zeta_max, in [0, 1].
    pub fraction: f64,
    /// The rule that fired.
    pub branch: Branch,
}

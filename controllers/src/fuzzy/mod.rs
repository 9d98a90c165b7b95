//! The hybrid neuro-fuzzy law of thesis 6.2: a Mamdani fuzzy controller that blends skyhook, groundhook
//! and an acceleration rule into a damping coefficient C in [C_min, C_max] N s/m.
//!
//! - Inputs ([`FuzzyInputs`]): the four variables the rule tables use: the sprung mass's absolute velocity
//!   V_abs (Table 14) and acceleration a_abs (Table 16), the unsprung mass's absolute velocity V_abs-w
//!   (Table 15), each paired with the relative velocity V_rel = x2' - x1'. (6.2.1 lists the controller's
//!   inputs as "absolute acceleration ... relative displacement and velocity", but no rule uses the
//!   relative displacement and Tables 14 and 15 use both absolute velocities; we follow the tables.)
//! - Three trapezoidal sets per variable ([`InputSets`], [`OutputSets`]), 27 rules ([`rules::RULES`]),
//!   min for AND, max for aggregation, clipping (min) implication, centroid defuzzification, computed
//!   exactly ([`centroid`]) with fixed-size arrays: no allocation, no panic, never NaN.
//! - Centroid defuzzification never reaches the universe's ends: with the default output sets the
//!   output lies in [0.1296, 0.8704] of [C_min, C_max] ([`FuzzyLaw::output_range`]).
//!
//! The "neuro" half of 6.2 (the damper's inverse map from desired force to current) is
//! [`crate::damper_map`]. See docs/fuzzy.md.

mod centroid;
mod config;
mod membership;
pub mod rules;
#[cfg(test)]
mod tests;

pub use centroid::centroid;
pub use config::{FuzzyConfig, RuleSets};
pub use membership::{InputSets, OutputSets};

use crate::{ParamError, States};

/// One sample of the fuzzy law's inputs, SI units, signs as in thesis eq. 1-18 (x2 the sprung mass,
/// x1 the unsprung mass, positive up).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FuzzyInputs {
    /// Absolute velocity of the sprung mass x2', m/s.
    pub v_mass: f64,
    /// Absolute velocity of the unsprung mass x1', m/s.
    pub v_unsprung: f64,
    /// Absolute acceleration of the sprung mass x2'', m/s^2.
    pub a_mass: f64,
    /// Relative velocity x2' - x1', m/s.
    pub v_rel: f64,
}

impl FuzzyInputs {
    /// From the estimator's states (`v_mass`, `v_base` as the unsprung mass's velocity, `v_rel`) and the
    /// sprung mass's acceleration, which [`States`] does not carry.
    pub fn from_states(s: &States, a_mass: f64) -> Self {
        FuzzyInputs { v_mass: s.v_mass, v_unsprung: s.v_base, a_mass, v_rel: s.v_rel }
    }
}

/// The validated fuzzy law. Stateless: the output depends on the current sample only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FuzzyLaw {
    cfg: FuzzyConfig,
    enabled: [bool; 3],
}

impl FuzzyLaw {
    /// Validate `cfg` and build the law.
    pub fn new(cfg: &FuzzyConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        Ok(FuzzyLaw { cfg: *cfg, enabled: cfg.rule_sets.as_array() })
    }

    /// The law's configuration.
    pub fn config(&self) -> &FuzzyConfig {
        &self.cfg
    }

    /// Output-term strengths `[small, medium, large]` in [0, 1] for one sample (for logging and tests).
    /// NaN inputs count as 0.
    #[inline]
    pub fn strengths(&self, x: &FuzzyInputs) -> [f64; 3] {
        let c = &self.cfg;
        let firsts = [c.v_mass.grades(x.v_mass), c.v_unsprung.grades(x.v_unsprung), c.a_mass.grades(x.a_mass)];
        rules::strengths(&firsts, &c.v_rel.grades(x.v_rel), &self.enabled)
    }

    /// The damping coefficient C for one sample, N s/m, in [`FuzzyLaw::output_range`] (inside
    /// [C_min, C_max]). Allocation-free; never NaN for any input (NaN inputs count as 0).
    #[inline]
    pub fn damping(&self, x: &FuzzyInputs) -> f64 {
        let u = centroid(&self.cfg.output, &self.strengths(x));
        self.coefficient(u)
    }

    /// `c` as a fraction of C_max, clamped to [0, 1] (NaN gives 0): a [`crate::Demand`] fraction for a
    /// current map whose fraction 1 is the damper's C_max.
    #[inline]
    pub fn fraction_of_max(&self, c: f64) -> f64 {
        let f = c / self.cfg.c_max_nspm;
        if f.is_nan() {
            0.0
        } else {
            f.clamp(0.0, 1.0)
        }
    }

    /// The smallest and largest C the law can output, N s/m: the centroids of small alone and of large
    /// alone.
    pub fn output_range(&self) -> (f64, f64) {
        let o = &self.cfg.output;
        (self.coefficient(centroid(o, &[1.0, 0.0, 0.0])), self.coefficient(centroid(o, &[0.0, 0.0, 1.0])))
    }

    fn coefficient(&self, u: f64) -> f64 {
        let (lo, hi) = (self.cfg.c_min_nspm, self.cfg.c_max_nspm);
        (lo + u * (hi - lo)).clamp(lo, hi)
    }
}

//! The fuzzy law's configuration.

use serde::{Deserialize, Serialize};

use super::membership::{InputSets, OutputSets};
use crate::error::check_range;
use crate::ParamError;

/// Which of the thesis's three rule sets take part in the inference. All three by default: 6.2 presents
/// them as one rule base "categorized in three different sets".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RuleSets {
    /// Table 14: sprung-mass absolute velocity with V_rel (skyhook-like).
    pub sprung_velocity: bool,
    /// Table 15: unsprung-mass absolute velocity with V_rel (groundhook-like).
    pub unsprung_velocity: bool,
    /// Table 16: sprung-mass absolute acceleration with V_rel.
    pub sprung_acceleration: bool,
}

impl Default for RuleSets {
    fn default() -> Self {
        RuleSets { sprung_velocity: true, unsprung_velocity: true, sprung_acceleration: true }
    }
}

impl RuleSets {
    /// As `[Table 14, Table 15, Table 16]`.
    pub fn as_array(&self) -> [bool; 3] {
        [self.sprung_velocity, self.unsprung_velocity, self.sprung_acceleration]
    }
}

/// The hybrid neuro-fuzzy law of thesis 6.2: membership functions, output range, rule sets.
///
/// Defaults: `c_min_nspm = 0`, `c_max_nspm = 12000` are the thesis's (6.2.2 and 6.2.3: "C_min,max =
/// 0, 12000 (Ns/m)"). The membership breakpoints are our choice: Figures 95-97 show three trapezoids per
/// variable but their numbers are not in the text. They are scaled to the thesis's simulation (Table 17
/// quarter car, 0.1 m harmonic base input up to 10 Hz): velocities neutral within 0.05 m/s, fully
/// negative/positive beyond 0.5 m/s; acceleration neutral within 0.5 m/s^2, full beyond 5 m/s^2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FuzzyConfig {
    /// Smallest damping coefficient of the output universe, N s/m (finite, >= 0).
    pub c_min_nspm: f64,
    /// Largest damping coefficient of the output universe, N s/m (finite, > `c_min_nspm`).
    pub c_max_nspm: f64,
    /// Sets of the sprung mass's absolute velocity V_abs (x2'), m/s.
    pub v_mass: InputSets,
    /// Sets of the unsprung mass's absolute velocity V_abs-w (x1'), m/s.
    pub v_unsprung: InputSets,
    /// Sets of the sprung mass's absolute acceleration a_abs (x2''), m/s^2.
    pub a_mass: InputSets,
    /// Sets of the relative velocity V_rel = x2' - x1', m/s.
    pub v_rel: InputSets,
    /// Output sets small, medium, large on the normalised universe.
    pub output: OutputSets,
    /// Which rule tables are used.
    pub rule_sets: RuleSets,
}

impl Default for FuzzyConfig {
    fn default() -> Self {
        let v = InputSets { core: 0.05, support: 0.5 };
        FuzzyConfig {
            c_min_nspm: 0.0,
            c_max_nspm: 12000.0,
            v_mass: v,
            v_unsprung: v,
            a_mass: InputSets { core: 0.5, support: 5.0 },
            v_rel: v,
            output: OutputSets::default(),
            rule_sets: RuleSets::default(),
        }
    }
}

impl FuzzyConfig {
    /// Check every field; errors name the parameter as `fuzzy.<field>`.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("fuzzy.c_min_nspm", self.c_min_nspm, 0.0, f64::MAX)?;
        check_range("fuzzy.c_max_nspm", self.c_max_nspm, 0.0, f64::MAX)?;
        if self.c_max_nspm <= self.c_min_nspm {
            return Err(ParamError::new(
                "fuzzy.c_max_nspm",
                self.c_max_nspm,
                format!("must exceed fuzzy.c_min_nspm = {}", self.c_min_nspm),
            ));
        }
        self.v_mass.validate("fuzzy.v_mass")?;
        self.v_unsprung.validate("fuzzy.v_unsprung")?;
        self.a_mass.validate("fuzzy.a_mass")?;
        self.v_rel.validate("fuzzy.v_rel")?;
        self.output.validate("fuzzy.output")?;
        if !self.rule_sets.as_array().contains(&true) {
            return Err(ParamError::new("fuzzy.rule_sets", "none enabled", "must enable at least one rule set"));
        }
        Ok(())
    }
}

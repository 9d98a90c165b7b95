//! The expanded form of an experiment plan: a flat list of [`StepSpec`]s. Runners execute it, the
//! logger writes it into the log (the `experiment` metadata record, as JSON) and analysis and replay
//! read it back, so all of them agree on what each step was.

use controllers::current_map::CurrentMapConfig;
use controllers::LawKind;
use serde::{Deserialize, Serialize};
use sim_hal::Excitation;

/// What analysis computes for a step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum StepAnalysis {
    /// Steady-state response to a sine of `freq_hz` and amplitude `amplitude_m` (Max-Max eta and
    /// lambda, harmonics, offset), measured after the step's `settle_s`.
    Sine {
        /// Excitation frequency, Hz.
        freq_hz: f64,
        /// Base amplitude Y, m.
        amplitude_m: f64,
        /// Also compute an FFT spectrum of x'' (the `harmonics` plan).
        spectrum: bool,
    },
    /// The commanded current steps from `from_a` to `to_a` at the step's start: measure the damper
    /// force's 90 % response time (thesis 5.2.3).
    CurrentStep {
        /// Current before the step, A.
        from_a: f64,
        /// Current after the step, A.
        to_a: f64,
    },
    /// Nothing beyond the basic per-step statistics.
    None,
}

/// One step of an expanded plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    /// Position in the plan, from 0.
    pub index: usize,
    /// Name of the block the step came from (analysis groups sweep curves by block and settings).
    pub block: String,
    /// Human-readable label, e.g. `transmissibility: rakheja-sankar beta 0, 0.3 A, 7.5 Hz`.
    pub label: String,
    /// The law in force during the step.
    pub law: LawKind,
    /// The current map in force during the step.
    pub current_map: CurrentMapConfig,
    /// The excitation switched in at the step's start; `None` keeps the running one (its clock runs on).
    pub excitation: Option<Excitation>,
    /// Nominal start, s after the plan's start (the runner starts it at the first cycle at or after it).
    pub start_s: f64,
    /// Nominal length, s.
    pub duration_s: f64,
    /// Time from the step's start before analysis measures, s.
    pub settle_s: f64,
    /// What analysis computes for it.
    pub analysis: StepAnalysis,
}

impl StepSpec {
    /// Maximum current of the step's map, A (`i_max_a` of a linear map, the table's top current else).
    pub fn i_max_a(&self) -> f64 {
        controllers::current_map::CurrentMap::new(&self.current_map).map_or(f64::NAN, |m| m.i_max())
    }

    /// Nominal end, s after the plan's start.
    pub fn end_s(&self) -> f64 {
        self.start_s + self.duration_s
    }
}

/// A whole expanded plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSpec {
    /// Plan name.
    pub name: String,
    /// What it is for.
    pub description: String,
    /// Natural frequency used to normalise eta (w_n^2 Y), Hz; `None`: the config's `sim.plant`.
    pub natural_freq_hz: Option<f64>,
    /// The steps in order.
    pub steps: Vec<StepSpec>,
}

impl PlanSpec {
    /// Nominal length of the whole plan, s.
    pub fn duration_s(&self) -> f64 {
        self.steps.last().map_or(0.0, |s| s.end_s())
    }
}

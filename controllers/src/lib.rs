//! Pure control math for rig.
//!
//! Everything here is a deterministic, allocation-free state machine once constructed: no I/O, no clock
//! (time enters only as sample timestamps), no heap use in any `update`/`decide`. The same code runs in
//! the real-time loop, in lockstep simulation and in log replay, and gives bit-identical outputs for
//! identical inputs.
//!
//! The cycle these pieces form: `Estimator` -> [`States`] -> [`Law`] -> [`Demand`] -> `CurrentMap`
//! (-> optional `ShapingFilter`) -> current.

pub mod averaging;
pub mod current_map;
pub mod damper_map;
pub mod error;
pub mod estimator;
pub mod filters;
pub mod fuzzy;
pub mod laws;
mod rng;
pub mod shaping;
mod states;

pub use error::ParamError;
pub use laws::{Law, LawKind};
pub use states::{Branch, Demand, States};

// Estimator, current map and shaping filter.
pub use current_map::{CurrentMap, CurrentMapConfig, DamperTable};
pub use estimator::{truth_states, Estimator, EstimatorConfig, EstimatorKind};
pub use shaping::{ShapingConfig, ShapingFilter};

// The hybrid neuro-fuzzy law (thesis 6.2).
pub use fuzzy::{FuzzyConfig, FuzzyInputs, FuzzyLaw};

// Damper forward/inverse maps (thesis 2.3).
pub use damper_map::{DamperMap, DamperMapConfig, DamperMapKind, ForceGrid, Inverse, Saturation};

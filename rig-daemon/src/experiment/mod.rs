//! Experiments (docs/experiments.md): plans of steps, each an excitation, a law, a current map and a
//! duration, run by the real-time runner (`rig run --experiment`) and the lockstep runner
//! (`rig sim --experiment`) through the same [`Schedule`], with every step's start logged on
//! `/rig/experiment` and the expanded plan in the log's `experiment` metadata record.

pub mod lockstep;
mod plan;
mod schedule;
mod spec;

pub use plan::{law_label, load, parse, PlanError, MAX_PLAN_S, MAX_STEPS};
pub use schedule::{cycle_at, Applied, Home, Schedule, ScheduleError};
pub use spec::{PlanSpec, StepAnalysis, StepSpec};

#[cfg(test)]
mod tests;

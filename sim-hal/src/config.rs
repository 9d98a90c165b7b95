//! The whole simulation setup: plant, damper, sensors, excitation, timing and seed.

use serde::{Deserialize, Serialize};

use crate::damper::DamperConfig;
use crate::error::{finite, SimError};
use crate::excitation::Excitation;
use crate::faults::{FaultConfig, RandomFaults};
use crate::plant::PlantConfig;
use crate::sensors::SensorsConfig;

/// Smallest number of physics sub-steps per control period (reference.md section 6).
pub const MIN_SUBSTEPS: u64 = 10;
/// Largest number of physics sub-steps per control period (bounds the per-period buffer).
pub const MAX_SUBSTEPS: u64 = 100_000;

/// Everything [`crate::SimRig::new`] needs. `Default` is the thesis test bed with the MR damper,
/// realistic sensors and a 2 mm, 10 Hz sine, at 2 kHz with 10 sub-steps per period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// The bed (`[plant]`, accepts `preset = "..."`).
    pub plant: PlantConfig,
    /// The damper model (`[damper]`, `model = "ideal" | "mr" | "bouc-wen"`).
    pub damper: DamperConfig,
    /// Sensors and DAQ.
    pub sensors: SensorsConfig,
    /// Base motion (`[excitation]`, `kind = "..."`).
    pub excitation: Excitation,
    /// Control period, ns (500 000 = 2 kHz).
    pub period_ns: u64,
    /// Physics sub-step, ns; must divide `period_ns` into 10 to 100 000 sub-steps.
    pub physics_step_ns: u64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Initial relative displacement x_r, m.
    pub initial_x_rel_m: f64,
    /// Initial relative velocity x_r', m/s.
    pub initial_v_rel_mps: f64,
    /// Scheduled faults (`[[sim.faults]]`, docs/faults.md).
    pub faults: Vec<FaultConfig>,
    /// A seeded random fault schedule added to `faults` (`[sim.random_faults]`).
    pub random_faults: Option<RandomFaults>,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            plant: PlantConfig::default(),
            damper: DamperConfig::default(),
            sensors: SensorsConfig::default(),
            excitation: Excitation::default(),
            period_ns: 500_000,
            physics_step_ns: 50_000,
            seed: 1,
            initial_x_rel_m: 0.0,
            initial_v_rel_mps: 0.0,
            faults: Vec::new(),
            random_faults: None,
        }
    }
}

impl SimConfig {
    /// Check every field; the first problem found is returned, naming its parameter.
    pub fn validate(&self) -> Result<(), SimError> {
        if !(1_000..=1_000_000_000).contains(&self.period_ns) {
            return Err(SimError::param("period_ns", self.period_ns, "must be in 1000..=1000000000 (1 us to 1 s)"));
        }
        let step = self.physics_step_ns;
        let n = self.period_ns.checked_div(step).unwrap_or(0);
        if step == 0 || !self.period_ns.is_multiple_of(step) || !(MIN_SUBSTEPS..=MAX_SUBSTEPS).contains(&n) {
            let examples: Vec<String> = (MIN_SUBSTEPS..=MAX_SUBSTEPS)
                .filter(|k| self.period_ns.is_multiple_of(*k))
                .take(5)
                .map(|k| (self.period_ns / k).to_string())
                .collect();
            return Err(SimError::param(
                "physics_step_ns",
                step,
                format!(
                    "must divide period_ns = {} into {MIN_SUBSTEPS} to {MAX_SUBSTEPS} sub-steps (e.g. {})",
                    self.period_ns,
                    examples.join(", ")
                ),
            ));
        }
        self.plant.validate()?;
        self.damper.validate()?;
        self.sensors.validate()?;
        self.excitation.validate(self.period_ns)?;
        finite("initial_x_rel_m", self.initial_x_rel_m)?;
        finite("initial_v_rel_mps", self.initial_v_rel_mps)?;
        crate::faults::validate(&self.faults, self.random_faults.as_ref())
    }

    /// Physics sub-steps per control period (valid configs only).
    pub fn substeps(&self) -> u64 {
        self.period_ns / self.physics_step_ns.max(1)
    }
}

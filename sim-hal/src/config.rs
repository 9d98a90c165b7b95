//! The whole simulation setup: plant, damper, sensors, excitation, timing and seed.

use serde::{Deserialize, Serialize};

use crate::damper::DamperConfig;
use crate::error::{finite, SimError};
use crate::excitation::Excitation;
use crate::faults::{FaultConfig, RandomFaults};
use crate::plant::{PlantConfig, QuarterCarConfig};
use crate::quarter_car::QuarterCarSimConfig;
use crate::sensors::SensorsConfig;

/// Which plant `[sim]` simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SimModel {
    /// The 1-DOF base-excited test bed ([`crate::SimRig`], `[sim.plant]`).
    #[default]
    Bed,
    /// The 2-DOF quarter car ([`crate::QuarterCarRig`], `[sim.quarter_car]`), built from this config
    /// by [`SimConfig::quarter_car_config`].
    QuarterCar,
}

impl SimModel {
    /// The name as in config.
    pub fn name(self) -> &'static str {
        match self {
            SimModel::Bed => "bed",
            SimModel::QuarterCar => "quarter-car",
        }
    }
}

/// Smallest number of physics sub-steps per control period (reference.md section 6).
pub const MIN_SUBSTEPS: u64 = 10;
/// Largest number of physics sub-steps per control period (bounds the per-period buffer).
pub const MAX_SUBSTEPS: u64 = 100_000;

/// Everything [`crate::SimRig::new`] needs. `Default` is the thesis test bed with the MR damper,
/// realistic sensors and a 2 mm, 10 Hz sine, at 2 kHz with 10 sub-steps per period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Which plant: `"bed"` (default) or `"quarter-car"`. The damper, sensors, excitation, timing,
    /// seed and initial x_r (the stroke, on the car) are shared; the plant is `plant` or `quarter_car`.
    pub model: SimModel,
    /// The quarter car's masses and springs (`[sim.quarter_car]`, accepts
    /// `preset = "quarter-car-table17"`); used with `model = "quarter-car"` only.
    pub quarter_car: QuarterCarConfig,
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
            model: SimModel::Bed,
            quarter_car: QuarterCarConfig::default(),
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
        crate::faults::validate(&self.faults, self.random_faults.as_ref())?;
        if self.model == SimModel::QuarterCar {
            self.validate_quarter_car()?;
        }
        Ok(())
    }

    /// What `model = "quarter-car"` adds to the checks: the car's plant, and no section that only
    /// the bed implements.
    fn validate_quarter_car(&self) -> Result<(), SimError> {
        // The car's own messages name `plant.*` (its own config's section): name ours.
        self.quarter_car.validate().map_err(|e| match e {
            SimError::Param { param, value, allowed } => SimError::Param {
                param: format!("quarter_car.{}", param.strip_prefix("plant.").unwrap_or(&param)),
                value,
                allowed,
            },
        })?;
        if !self.faults.is_empty() {
            return Err(SimError::param(
                "faults",
                format!("[{} fault(s)]", self.faults.len()),
                "fault injection is not implemented on model = \"quarter-car\": remove [[sim.faults]] \
                 or run them on model = \"bed\"",
            ));
        }
        if self.random_faults.is_some() {
            return Err(SimError::param(
                "random_faults",
                "[sim.random_faults]",
                "fault injection is not implemented on model = \"quarter-car\": remove [sim.random_faults] \
                 or run it on model = \"bed\"",
            ));
        }
        if self.plant != PlantConfig::default() {
            return Err(SimError::param(
                "plant",
                "[sim.plant]",
                "is the 1-DOF bed's plant and is not used by model = \"quarter-car\": remove it and give \
                 the car under [sim.quarter_car]",
            ));
        }
        Ok(())
    }

    /// The quarter car's own config from this one: `quarter_car` as its plant, the shared damper,
    /// sensors, excitation, timing and seed, `initial_x_rel_m` / `initial_v_rel_mps` as the initial
    /// stroke and its rate, the tyre at static equilibrium.
    pub fn quarter_car_config(&self) -> QuarterCarSimConfig {
        QuarterCarSimConfig {
            plant: self.quarter_car.clone(),
            damper: self.damper.clone(),
            sensors: self.sensors.clone(),
            excitation: self.excitation.clone(),
            period_ns: self.period_ns,
            physics_step_ns: self.physics_step_ns,
            seed: self.seed,
            initial_stroke_m: self.initial_x_rel_m,
            initial_stroke_velocity_mps: self.initial_v_rel_mps,
            initial_tyre_deflection_m: 0.0,
            initial_tyre_deflection_velocity_mps: 0.0,
        }
    }

    /// The viscous coefficient of damping ratio `zeta` on the configured plant, N s/m: the bed's
    /// 2 zeta sqrt(k m), the car's 2 zeta m_b w_b; what the ideal damper's zeta refers to.
    pub fn damping_coeff(&self, zeta: f64) -> f64 {
        match self.model {
            SimModel::Bed => self.plant.damping_coeff(zeta),
            SimModel::QuarterCar => self.quarter_car.damping_coeff(zeta),
        }
    }

    /// Physics sub-steps per control period (valid configs only).
    pub fn substeps(&self) -> u64 {
        self.period_ns / self.physics_step_ns.max(1)
    }
}

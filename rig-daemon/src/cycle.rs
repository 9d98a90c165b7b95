//! The one control cycle every runner drives (design.md, "The cycle"):
//!
//! ```text
//! Sample -> Estimator -> States -> Law -> Demand -> CurrentMap -> (Shaping) -> Safety -> current
//! ```
//!
//! The real-time runner, the lockstep simulation and log replay all call [`Cycle::step`] and get
//! bit-identical outputs for identical inputs. `step` allocates nothing and never panics.

use controllers::current_map::{CurrentMap, CurrentMapConfig};
use controllers::estimator::{Estimator, EstimatorConfig};
use controllers::shaping::{ShapingConfig, ShapingFilter};
use controllers::{Demand, Law, LawKind, ParamError, States};
use hal::{Sample, SignalStatus};

use crate::safety::{FailCause, LimitsConfig, Safety, SafetyEvent};

/// Where the laws get their signs from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SignSource {
    /// The high-pass sign estimator on the measured signals (the only choice on a real rig).
    #[default]
    Estimator,
    /// The simulated plant's true states (lockstep simulation only; the thesis's idealised analysis).
    Truth,
}

/// Plausibility limits on the measured signals (`[cycle.plausibility]`; 0 switches a limit off).
/// A sample beyond one is rejected like a bad one (fail-safe `implausible`, estimator re-settles):
/// this is what catches a spike that is still inside the sensor's range. Off by default: the
/// estimator bounds what a spike can do, and the right limits depend on the rig.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlausibilityConfig {
    /// Largest |a_base| and |a_mass|, m/s^2 (a_base: the damper's lower end, `a_unsprung` on a 2-DOF
    /// rig, see [`Sample::lower_accel`]).
    pub accel_abs_max_mps2: f64,
    /// Largest change of a_base or a_mass from one sample to the next, m/s^2.
    pub accel_step_max_mps2: f64,
    /// Largest |x_rel|, m.
    pub x_rel_abs_max_m: f64,
    /// Largest change of x_rel from one sample to the next, m.
    pub x_rel_step_max_m: f64,
    /// A signal repeating the bit-identical value for more than this many samples is stuck (a live,
    /// noisy sensor through a DAQ never does that for long); 0 = off. Off by default: a rig at rest with
    /// exact (simulated) sensors repeats its values legitimately.
    pub stuck_max_samples: u32,
}

impl PlausibilityConfig {
    fn validate(&self) -> Result<(), ParamError> {
        for (name, v) in [
            ("plausibility.accel_abs_max_mps2", self.accel_abs_max_mps2),
            ("plausibility.accel_step_max_mps2", self.accel_step_max_mps2),
            ("plausibility.x_rel_abs_max_m", self.x_rel_abs_max_m),
            ("plausibility.x_rel_step_max_m", self.x_rel_step_max_m),
            ("plausibility.stuck_max_samples", f64::from(self.stuck_max_samples)),
        ] {
            controllers::error::check_range(name, v, 0.0, f64::MAX)?;
        }
        Ok(())
    }

    fn enabled(&self) -> bool {
        self.accel_abs_max_mps2 > 0.0
            || self.accel_step_max_mps2 > 0.0
            || self.x_rel_abs_max_m > 0.0
            || self.x_rel_step_max_m > 0.0
            || self.stuck_max_samples > 0
    }

    /// True when `s` is within every limit (against the previous accepted values `prev`).
    fn ok(&self, s: &Sample, prev: Option<[f64; 3]>) -> bool {
        let v = [s.lower_accel().value, s.a_mass.value, s.x_rel.value];
        let over = |x: f64, max: f64| max > 0.0 && x.abs() > max;
        if over(v[0], self.accel_abs_max_mps2)
            || over(v[1], self.accel_abs_max_mps2)
            || over(v[2], self.x_rel_abs_max_m)
        {
            return false;
        }
        match prev {
            Some(p) => {
                !(over(v[0] - p[0], self.accel_step_max_mps2)
                    || over(v[1] - p[1], self.accel_step_max_mps2)
                    || over(v[2] - p[2], self.x_rel_step_max_m))
            }
            None => true,
        }
    }
}

/// Everything the cycle is built from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CycleConfig {
    /// The law and its parameters.
    pub law: LawKind,
    /// Estimator settings.
    pub estimator: EstimatorConfig,
    /// Damping fraction -> current.
    pub current_map: CurrentMapConfig,
    /// Optional response-time shaping of the command (thesis 3.3).
    pub shaping: ShapingConfig,
    /// Current limits and fail-safe.
    pub limits: LimitsConfig,
    /// Sign source for the laws.
    pub signs: SignSource,
    /// Plausibility limits on the measured signals.
    pub plausibility: PlausibilityConfig,
}

impl Default for CycleConfig {
    fn default() -> Self {
        let limits = LimitsConfig::default();
        Self {
            law: LawKind::Nrs { beta: 0.0, gamma: 0.7 },
            estimator: EstimatorConfig::default(),
            current_map: CurrentMapConfig::Linear { i_max_a: limits.i_max_a },
            shaping: ShapingConfig::default(),
            limits,
            signs: SignSource::Estimator,
            plausibility: PlausibilityConfig::default(),
        }
    }
}

/// What one cycle decided, for the record and the HAL.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CycleOutput {
    /// The states the law saw.
    pub states: States,
    /// The law's demand (before mapping and safety).
    pub demand: Demand,
    /// Current requested by map and shaping, before the safety stage, A.
    pub requested_a: f64,
    /// Final current command written to the HAL, A.
    pub current_a: f64,
    /// Why the cycle is in fail-safe, if it is.
    pub fail_safe: Option<FailCause>,
    /// Safety transition this cycle, if any.
    pub event: Option<SafetyEvent>,
}

/// The cycle's state: estimator, law, map, shaping and safety.
#[derive(Debug, Clone)]
pub struct Cycle {
    estimator: Estimator,
    law: Law,
    map: CurrentMap,
    shaping: Option<ShapingFilter>,
    safety: Safety,
    signs: SignSource,
    plausibility: PlausibilityConfig,
    /// The last sample that passed the plausibility check (a_base, a_mass, x_rel).
    last_plausible: Option<[f64; 3]>,
    /// Per signal (a_base, a_mass, x_rel): its last value and how many samples in a row repeated it.
    repeats: [(u64, u32); 3],
    /// Samples rejected as implausible so far.
    implausible: u64,
}

impl Cycle {
    /// Validate `cfg` and build the cycle for a nominal period of `period_s`.
    pub fn new(cfg: &CycleConfig, period_s: f64) -> Result<Cycle, ParamError> {
        let safety = Safety::new(cfg.limits)?;
        let map = CurrentMap::new(&cfg.current_map)?;
        if map.i_max() > cfg.limits.i_max_a * (1.0 + 1e-12) {
            return Err(ParamError::new(
                "current_map.i_max_a",
                map.i_max(),
                format!("must not exceed limits.i_max_a = {}", cfg.limits.i_max_a),
            ));
        }
        let shaping = if cfg.shaping.enabled { Some(ShapingFilter::new(&cfg.shaping)?) } else { None };
        cfg.plausibility.validate()?;
        Ok(Cycle {
            estimator: Estimator::new(&cfg.estimator, period_s)?,
            law: Law::new(cfg.law)?,
            map,
            shaping,
            safety,
            signs: cfg.signs,
            plausibility: cfg.plausibility,
            last_plausible: None,
            repeats: [(0, 0); 3],
            implausible: 0,
        })
    }

    /// The law in force.
    pub fn law(&self) -> &Law {
        &self.law
    }

    /// Replace the law at a cycle boundary; the estimator keeps its state (bumpless switch).
    pub fn set_law(&mut self, law: Law) {
        self.law = law;
    }

    /// Swap the current map at a cycle boundary without allocating: `map` receives the old one. The
    /// caller has checked it against the limits (see `experiment::Schedule::new`).
    pub fn swap_current_map(&mut self, map: &mut CurrentMap) {
        std::mem::swap(&mut self.map, map);
    }

    /// The current map in force.
    pub fn current_map(&self) -> &CurrentMap {
        &self.map
    }

    /// The plausibility check, with the stuck-signal counters (updated for every usable sample).
    fn plausible(&mut self, s: &Sample) -> bool {
        let mut stuck = false;
        let max = self.plausibility.stuck_max_samples;
        for (slot, v) in self.repeats.iter_mut().zip([s.lower_accel().value, s.a_mass.value, s.x_rel.value]) {
            let bits = v.to_bits();
            *slot = if slot.0 == bits { (bits, slot.1.saturating_add(1)) } else { (bits, 0) };
            stuck |= max > 0 && slot.1 >= max;
        }
        !stuck && self.plausibility.ok(s, self.last_plausible)
    }

    /// Samples rejected by the plausibility check so far.
    pub fn implausible_samples(&self) -> u64 {
        self.implausible
    }

    /// The safety stage (limits, current fail-safe cause).
    pub fn safety(&self) -> &Safety {
        &self.safety
    }

    /// Run one cycle. `sample` is what the HAL read (or `None` if the read failed); `truth` are the true
    /// states from a simulated plant, used only when the sign source is [`SignSource::Truth`];
    /// `external_fault` lets the runner force fail-safe (overrun policy, operator).
    pub fn step(
        &mut self,
        sample: Option<&Sample>,
        truth: Option<&States>,
        external_fault: Option<FailCause>,
    ) -> CycleOutput {
        let mut out = CycleOutput::default();
        let t_ns = sample.map_or(0, |s| s.t_ns);
        let mut fault = external_fault;
        match sample {
            None => {
                fault = fault.or(Some(FailCause::HalError));
                self.estimator.reset();
            }
            Some(s) if !s.core_usable() => {
                fault = fault.or(Some(FailCause::BadSample));
                // A gap in the data invalidates the filters' memory: re-settle before trusting them.
                self.estimator.reset();
            }
            Some(s) if self.plausibility.enabled() && !self.plausible(s) => {
                self.implausible += 1;
                fault = fault.or(Some(FailCause::Implausible));
                self.estimator.reset();
            }
            Some(s) => {
                self.last_plausible = Some([s.lower_accel().value, s.a_mass.value, s.x_rel.value]);
                out.states = match (self.signs, truth) {
                    // The estimator's output would be ignored: skip its cost in idealised runs.
                    (SignSource::Truth, Some(t)) => *t,
                    (SignSource::Truth, None) => States { valid: false, ..Default::default() },
                    (SignSource::Estimator, _) => {
                        // A 2-DOF rig's axle accelerometer is the damper's lower end (core_usable
                        // checked it); the 1-DOF path is the plain update, bit for bit.
                        let a_unsprung = (s.a_unsprung.status != SignalStatus::Missing).then_some(s.a_unsprung.value);
                        self.estimator.update_with_unsprung(
                            s.t_ns,
                            s.a_base.value,
                            a_unsprung,
                            s.a_mass.value,
                            s.x_rel.value,
                        )
                    }
                };
                if !out.states.valid {
                    fault = fault.or(Some(FailCause::EstimatorSettling));
                }
            }
        }
        out.demand = self.law.decide(&out.states);
        let fraction = out.demand.fraction.clamp(0.0, 1.0);
        let mut requested = self.map.current(fraction, out.states.v_rel);
        if let Some(f) = self.shaping.as_mut() {
            requested = f.apply(t_ns, requested / self.map.i_max()) * self.map.i_max();
        }
        out.requested_a = requested;
        let (current, event) = self.safety.apply(t_ns, requested, fault);
        out.current_a = current;
        out.event = event;
        out.fail_safe = self.safety.cause();
        out
    }
}

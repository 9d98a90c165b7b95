//! Damper models, selected by `model = "..."` in the `[damper]` table.
//!
//! - `ideal` ([`IdealDamperConfig`]): the thesis's switched viscous damper, linear in x_r', with an
//!   optional lag on zeta. The plant integrates it through its fast linear path.
//! - `mr` ([`MrDamperConfig`], the default): algebraic MR model behind a current driver and a field lag.
//! - `bouc-wen` ([`BoucWenConfig`]): Spencer et al.'s modified Bouc-Wen model behind a current driver.
//!
//! Sign convention: F > 0 opposes positive relative velocity; the bed obeys m x'' + F + k x_r = 0.

mod bouc_wen;
mod ideal;
pub(crate) mod mr;

use serde::{Deserialize, Serialize};

pub use bouc_wen::BoucWenConfig;
pub use ideal::IdealDamperConfig;
pub use mr::MrDamperConfig;

pub(crate) use bouc_wen::BoucWenDamper;
#[cfg(test)]
pub(crate) use bouc_wen::RefBoucWen;
pub(crate) use ideal::IdealDamper;
pub(crate) use mr::MrDamper;

use crate::driver::{t90_cascade, tau2_for_t90};
use crate::error::{in_range, non_negative, SimError};

/// Which damper the bed carries, and its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "kebab-case")]
pub enum DamperConfig {
    /// The ideal switched viscous damper.
    Ideal(IdealDamperConfig),
    /// The algebraic MR model (default).
    Mr(MrDamperConfig),
    /// The modified Bouc-Wen MR model.
    BoucWen(BoucWenConfig),
}

impl Default for DamperConfig {
    fn default() -> Self {
        DamperConfig::Mr(MrDamperConfig::default())
    }
}

/// The model names accepted by [`DamperConfig::from_name`] and `model = "..."`.
pub const DAMPER_MODELS: [&str; 3] = ["ideal", "mr", "bouc-wen"];

impl DamperConfig {
    /// The default parameters of a model by name (`ideal`, `mr`, `bouc-wen`).
    pub fn from_name(name: &str) -> Result<DamperConfig, SimError> {
        match name {
            "ideal" => Ok(DamperConfig::Ideal(IdealDamperConfig::default())),
            "mr" => Ok(DamperConfig::Mr(MrDamperConfig::default())),
            "bouc-wen" => Ok(DamperConfig::BoucWen(BoucWenConfig::default())),
            other => {
                Err(SimError::param("damper.model", other, format!("must be one of {}", DAMPER_MODELS.join(", "))))
            }
        }
    }

    /// The model's name as in config.
    pub fn model_name(&self) -> &'static str {
        match self {
            DamperConfig::Ideal(_) => "ideal",
            DamperConfig::Mr(_) => "mr",
            DamperConfig::BoucWen(_) => "bouc-wen",
        }
    }

    /// Check the parameters of the selected model.
    pub fn validate(&self) -> Result<(), SimError> {
        match self {
            DamperConfig::Ideal(c) => c.validate(),
            DamperConfig::Mr(c) => c.validate(),
            DamperConfig::BoucWen(c) => c.validate(),
        }
    }

    /// The current at which the damper saturates, A (ideal: `i_max`; others: the driver's `i_max`).
    pub fn i_max(&self) -> f64 {
        match self {
            DamperConfig::Ideal(c) => c.i_max,
            DamperConfig::Mr(c) => c.driver.i_max,
            DamperConfig::BoucWen(c) => c.driver.i_max,
        }
    }

    /// Set the saturation current (see [`DamperConfig::i_max`]); checked by `validate`.
    pub fn set_i_max(&mut self, i_max: f64) {
        match self {
            DamperConfig::Ideal(c) => c.i_max = i_max,
            DamperConfig::Mr(c) => c.driver.i_max = i_max,
            DamperConfig::BoucWen(c) => c.driver.i_max = i_max,
        }
    }

    /// The steady force, N (positive opposing positive `v`), at constant relative velocity `v` (m/s) and
    /// a current `i` (A, clamped to [0, `i_max`]) held long enough for every lag to settle: a damper
    /// map's data set. `c_crit` = 2 m w_n (N s/m), what the ideal damper's zeta refers to. The MR
    /// model's displacement-sign term is averaged over both signs (the map's velocity is its only
    /// kinematic input). `None` for bouc-wen, whose force has no algebraic steady state: characterise
    /// it by experiment.
    pub fn steady_force(&self, v: f64, i: f64, c_crit: f64) -> Option<f64> {
        let i = i.clamp(0.0, self.i_max());
        match self {
            DamperConfig::Ideal(c) => Some(c.zeta_max * (i / c.i_max) * c_crit * v),
            DamperConfig::Mr(c) => {
                let arg = c.v_gain * v;
                let t = 0.5 * ((arg + c.x_sign_term).tanh() + (arg - c.x_sign_term).tanh());
                Some((c.c0 + c.c1 * i) * v + (c.f0 + c.f1 * i) * t)
            }
            DamperConfig::BoucWen(_) => None,
        }
    }

    /// Set zeta_max of the ideal damper; an error for the MR models, whose damping is not a ratio.
    pub fn set_zeta_max(&mut self, zeta_max: f64) -> Result<(), SimError> {
        match self {
            DamperConfig::Ideal(c) => {
                in_range("damper.zeta_max", zeta_max, 0.0, 100.0)?;
                c.zeta_max = zeta_max;
                Ok(())
            }
            other => Err(SimError::param(
                "damper.zeta_max",
                zeta_max,
                format!("applies to the ideal damper only (this one is {})", other.model_name()),
            )),
        }
    }

    /// Set the 90 % step response time, s. Ideal: `response_time_s`. MR models: the field lag
    /// (`field_tau_s`, or `eta` for bouc-wen) is solved so driver + field reach 90 % at `t90_s`, which
    /// must exceed the driver's own 90 % time.
    pub fn set_response_time(&mut self, t90_s: f64) -> Result<(), SimError> {
        non_negative("damper.response_time_s", t90_s)?;
        let too_fast = |tau1: f64| {
            SimError::param(
                "damper.response_time_s",
                t90_s,
                format!("must exceed the driver's own 90 % time of {} s", t90_cascade(tau1, 0.0)),
            )
        };
        match self {
            DamperConfig::Ideal(c) => c.response_time_s = t90_s,
            DamperConfig::Mr(c) => {
                c.field_tau_s = tau2_for_t90(c.driver.tau_s, t90_s).ok_or_else(|| too_fast(c.driver.tau_s))?;
            }
            DamperConfig::BoucWen(c) => {
                let tau2 = tau2_for_t90(c.driver.tau_s, t90_s).ok_or_else(|| too_fast(c.driver.tau_s))?;
                if tau2 <= 0.0 {
                    return Err(too_fast(c.driver.tau_s));
                }
                c.eta = 1.0 / tau2;
            }
        }
        Ok(())
    }
}

/// A damper model with internal state advanced once per plant sub-step.
///
/// Per sub-step: `begin_substep` prepares the coefficients at the three RK4 instants (start, middle,
/// end: stage `S` = 0, 1, 2) from the lag states, the force is evaluated at the stage states
/// (`force::<S>`, used by the plain stage-by-stage RK4 the tests hold the fast integrators to), and
/// `end_substep` advances internal states given the sub-step's start and end plant states.
pub(crate) trait NonlinearForce {
    /// Prepare the stage coefficients of the next sub-step.
    fn begin_substep(&mut self);
    /// Damper force at stage `S` for stroke `x` (m) and stroke velocity `v` (m/s), N.
    #[cfg(test)]
    fn force<const S: usize>(&self, x: f64, v: f64) -> f64;
    /// Advance internal states over the sub-step that took the plant from (x0, v0) to (x1, v1).
    fn end_substep(&mut self, x0: f64, v0: f64, x1: f64, v1: f64);
    /// Damper force with the present internal states, N.
    fn force_now(&self, x: f64, v: f64) -> f64;
}

/// A damper model's runtime state.
#[derive(Debug, Clone)]
pub(crate) enum Damper {
    Ideal(IdealDamper),
    Mr(MrDamper),
    BoucWen(BoucWenDamper),
}

impl Damper {
    /// Build for a plant of `mass` (kg), natural frequency `wn` (rad/s), at sub-step `h` (s).
    pub(crate) fn new(cfg: &DamperConfig, mass: f64, wn: f64, h: f64) -> Self {
        match cfg {
            DamperConfig::Ideal(c) => Damper::Ideal(IdealDamper::new(c, mass, wn, h)),
            DamperConfig::Mr(c) => Damper::Mr(MrDamper::new(c, h)),
            DamperConfig::BoucWen(c) => Damper::BoucWen(BoucWenDamper::new(c, h)),
        }
    }

    /// Hold a sanitised (finite, >= 0) current command for the next period.
    #[inline]
    pub(crate) fn set_command(&mut self, i: f64) {
        match self {
            Damper::Ideal(d) => d.set_command(i),
            Damper::Mr(d) => d.lag.set_command(i),
            Damper::BoucWen(d) => d.lag.set_command(i),
        }
    }

    /// Force now at stroke `x`, velocity `v`, N.
    #[inline]
    pub(crate) fn force_now(&self, x: f64, v: f64) -> f64 {
        match self {
            Damper::Ideal(d) => d.force(v),
            Damper::Mr(d) => d.force_now(x, v),
            Damper::BoucWen(d) => d.force_now(x, v),
        }
    }

    /// Current out of the driver (ideal: the clamped command), A.
    pub(crate) fn current(&self) -> f64 {
        match self {
            Damper::Ideal(d) => d.current(),
            Damper::Mr(d) => d.lag.d,
            Damper::BoucWen(d) => d.lag.d,
        }
    }

    /// Effective (field) current, A; for the ideal damper the current equivalent of the lagged zeta.
    pub(crate) fn effective_current(&self) -> f64 {
        match self {
            Damper::Ideal(d) => d.effective_current(),
            Damper::Mr(d) => d.lag.f,
            Damper::BoucWen(d) => d.lag.f,
        }
    }

    /// Effective damping ratio (ideal damper), NaN otherwise.
    pub(crate) fn zeta(&self) -> f64 {
        match self {
            Damper::Ideal(d) => d.zeta(),
            _ => f64::NAN,
        }
    }
}

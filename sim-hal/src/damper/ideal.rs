//! The thesis's ideal switched viscous damper: F = c x_r', c = 2 zeta sqrt(k m), with
//! zeta_cmd = zeta_max clamp(I / i_max, 0, 1) and an optional first-order lag on zeta (thesis ch. 5).

use serde::{Deserialize, Serialize};

use crate::error::{in_range, non_negative, positive, SimError};

/// The ideal damper's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdealDamperConfig {
    /// Damping ratio at `i_max` and above.
    pub zeta_max: f64,
    /// Current giving `zeta_max`, A.
    pub i_max: f64,
    /// Time for zeta to reach 90 % of a commanded step, s (first-order lag, tau = t90 / ln 10);
    /// 0 = instant.
    pub response_time_s: f64,
}

impl Default for IdealDamperConfig {
    /// zeta_max 0.8 at 0.4 A, instant.
    fn default() -> Self {
        Self { zeta_max: 0.8, i_max: 0.4, response_time_s: 0.0 }
    }
}

impl IdealDamperConfig {
    /// Check the fields.
    pub fn validate(&self) -> Result<(), SimError> {
        in_range("damper.zeta_max", self.zeta_max, 0.0, 100.0)?;
        positive("damper.i_max", self.i_max)?;
        non_negative("damper.response_time_s", self.response_time_s)
    }
}

/// Runtime state. The damping is carried as p = c / m (1/s), which is what the plant integrates.
#[derive(Debug, Clone)]
pub(crate) struct IdealDamper {
    /// Damping per unit mass now, 1/s (lagged).
    pub(crate) p: f64,
    /// Commanded damping per unit mass, 1/s.
    pub(crate) p_cmd: f64,
    /// Lag decay over a sub-step and over half a sub-step (0, 0 when instant).
    pub(crate) decay: (f64, f64),
    p_max: f64,
    i_max: f64,
    current: f64,
    two_wn: f64,
    mass: f64,
}

impl IdealDamper {
    /// For a plant of `mass` (kg) and natural frequency `wn` (rad/s) at sub-step `h` (s).
    pub(crate) fn new(cfg: &IdealDamperConfig, mass: f64, wn: f64, h: f64) -> Self {
        let decay = if cfg.response_time_s > 0.0 {
            let tau = cfg.response_time_s / std::f64::consts::LN_10;
            ((-h / tau).exp(), (-0.5 * h / tau).exp())
        } else {
            (0.0, 0.0)
        };
        Self {
            p: 0.0,
            p_cmd: 0.0,
            decay,
            p_max: 2.0 * cfg.zeta_max * wn,
            i_max: cfg.i_max,
            current: 0.0,
            two_wn: 2.0 * wn,
            mass,
        }
    }

    /// Hold a command (sanitised: finite, >= 0). Without a lag the damping follows at once.
    #[inline]
    pub(crate) fn set_command(&mut self, i: f64) {
        self.current = i.min(self.i_max);
        self.p_cmd = self.p_max * (self.current / self.i_max);
        if self.decay.0 == 0.0 {
            self.p = self.p_cmd;
        }
    }

    /// The largest damping per unit mass, 1/s (at i_max).
    pub(crate) fn p_max(&self) -> f64 {
        self.p_max
    }

    /// Damper force at relative velocity `v`, N.
    #[inline]
    pub(crate) fn force(&self, v: f64) -> f64 {
        self.mass * self.p * v
    }

    /// The applied current (command clamped to 0..i_max), A.
    pub(crate) fn current(&self) -> f64 {
        self.current
    }

    /// The current that would give the present (lagged) damping without a lag, A.
    pub(crate) fn effective_current(&self) -> f64 {
        if self.p_max > 0.0 {
            self.p / self.p_max * self.i_max
        } else {
            self.current
        }
    }

    /// Effective damping ratio now.
    pub(crate) fn zeta(&self) -> f64 {
        self.p / self.two_wn
    }
}

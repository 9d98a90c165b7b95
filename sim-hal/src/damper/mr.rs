//! The default MR damper: a Kwok-style algebraic model of the Lord RD-1097-01 sponge damper,
//! F = (c0 + c1 I) v + (f0 + f1 I) tanh(v_gain v + x_sign_term sgn(x_r)), with I the effective current
//! after the current driver and the field lag (reference.md section 6).

use serde::{Deserialize, Serialize};

use crate::damper::NonlinearForce;
use crate::driver::{DriverConfig, Lag2};
use crate::error::{non_negative, positive, SimError};

/// Parameters of the algebraic MR model (I in A, v in m/s, F in N).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MrDamperConfig {
    /// Viscous coefficient at 0 A, N s/m.
    pub c0: f64,
    /// Viscous coefficient per ampere, N s/(m A).
    pub c1: f64,
    /// Friction (yield) force at 0 A, N.
    pub f0: f64,
    /// Friction force per ampere, N/A.
    pub f1: f64,
    /// Velocity gain inside tanh, s/m (1 / 150 = 6.7 mm/s transition).
    pub v_gain: f64,
    /// Displacement-sign term inside tanh (the hysteresis offset).
    pub x_sign_term: f64,
    /// Field build-up lag after the driver, first-order time constant, s.
    ///
    /// The default 4.3 ms makes the driver+field 90 % step time 13.0 ms (Table 11's range). The 7 ms
    /// of reference.md section 6 gives 63 % at 9.6 ms but 90 % only at 18.9 ms: a cascade of two
    /// first-order lags cannot give both of that table's figures, and the 90 % time is the thesis's
    /// definition of the response time.
    pub field_tau_s: f64,
    /// The current driver.
    pub driver: DriverConfig,
}

impl Default for MrDamperConfig {
    fn default() -> Self {
        Self {
            c0: 40.0,
            c1: 50.0,
            f0: 3.0,
            f1: 40.0,
            v_gain: 150.0,
            x_sign_term: 0.3,
            field_tau_s: 4.3e-3,
            driver: DriverConfig::default(),
        }
    }
}

impl MrDamperConfig {
    /// Check the fields.
    pub fn validate(&self) -> Result<(), SimError> {
        non_negative("damper.c0", self.c0)?;
        non_negative("damper.c1", self.c1)?;
        non_negative("damper.f0", self.f0)?;
        non_negative("damper.f1", self.f1)?;
        positive("damper.v_gain", self.v_gain)?;
        non_negative("damper.x_sign_term", self.x_sign_term)?;
        non_negative("damper.field_tau_s", self.field_tau_s)?;
        self.driver.validate("damper.driver")
    }
}

/// sgn with sgn(0) = 0 (a damper at mid-stroke has no preferred side).
#[inline]
fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// tanh through one `exp` (libm's `tanh` costs about two and a half): (1 - t) / (1 + t) with
/// t = e^(-2|u|), the odd Taylor series below |u| = 1/16 where that difference would cancel (truncated
/// where the next term is 1e-17 of the value), and +/-1 from |u| = 20 on. Within 1e-15 relative of
/// libm; four of these per RK4 sub-step are most of the MR model's cost.
#[inline]
fn tanh(u: f64) -> f64 {
    let a = u.abs();
    let r = if a < 0.0625 {
        let a2 = a * a;
        a * (1.0
            + a2 * (-1.0 / 3.0
                + a2 * (2.0 / 15.0 + a2 * (-17.0 / 315.0 + a2 * (62.0 / 2835.0 + a2 * (-1382.0 / 155_925.0))))))
    } else if a < 20.0 {
        let t = (-2.0 * a).exp();
        (1.0 - t) / (1.0 + t)
    } else if a.is_nan() {
        return u;
    } else {
        1.0
    };
    r.copysign(u)
}

/// Runtime state of the MR model.
#[derive(Debug, Clone)]
pub(crate) struct MrDamper {
    cfg: MrDamperConfig,
    pub(crate) lag: Lag2,
    /// Viscous and friction coefficients at the three RK4 instants of the current sub-step.
    visc: [f64; 3],
    fric: [f64; 3],
}

impl MrDamper {
    /// At sub-step `h`, s.
    pub(crate) fn new(cfg: &MrDamperConfig, h: f64) -> Self {
        let lag = Lag2::new(cfg.driver.tau_s, cfg.field_tau_s, cfg.driver.i_max, h);
        Self { cfg: cfg.clone(), lag, visc: [cfg.c0; 3], fric: [cfg.f0; 3] }
    }

    #[inline]
    fn law(&self, visc: f64, fric: f64, x: f64, v: f64) -> f64 {
        visc * v + fric * tanh(self.cfg.v_gain * v + self.cfg.x_sign_term * sgn(x))
    }
}

impl NonlinearForce for MrDamper {
    #[inline]
    fn begin_substep(&mut self) {
        let i = self.lag.stages();
        self.visc = i.map(|i| self.cfg.c0 + self.cfg.c1 * i);
        self.fric = i.map(|i| self.cfg.f0 + self.cfg.f1 * i);
    }

    #[inline]
    fn force<const S: usize>(&self, x: f64, v: f64) -> f64 {
        self.law(self.visc[S], self.fric[S], x, v)
    }

    #[inline]
    fn end_substep(&mut self, _x0: f64, _v0: f64, _x1: f64, _v1: f64) {
        self.lag.advance();
    }

    #[inline]
    fn force_now(&self, x: f64, v: f64) -> f64 {
        let i = self.lag.f;
        self.law(self.cfg.c0 + self.cfg.c1 * i, self.cfg.f0 + self.cfg.f1 * i, x, v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_matches_libm() {
        let mut worst = 0.0f64;
        for k in -300_000..=300_000 {
            let u = k as f64 * 1e-4 + 1e-9;
            let (got, want) = (tanh(u), u.tanh());
            worst = worst.max(((got - want) / want).abs());
        }
        assert!(worst < 2e-15, "worst relative error {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(-25.0), -1.0);
        assert!(tanh(f64::NAN).is_nan());
    }
}

//! The default MR damper: a Kwok-style algebraic model of the Lord RD-1097-01 sponge damper,
//! F = (c0 + c1 I) v + (f0 + f1 I) tanh(v_gain v + x_sign_term sgn(x_r)), with I the effective current
//! after the current driver and the field lag (reference.md section 6).
//!
//! tanh is the table-driven [`crate::fast_tanh`] (absolute error below 6e-14, so the force is the libm
//! law's within 2e-12 N); the bed integrates this model through its own RK4 (`Plant::advance_mr`),
//! arranged so only one multiply-add separates a stage's tanh from the next stage's argument.

use serde::{Deserialize, Serialize};

use crate::driver::{DriverConfig, Lag2};
use crate::error::{non_negative, positive, SimError};
use crate::fast_tanh::{self, TanhTable, SCALE};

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

/// sgn with sgn(0) = 0 (a damper at mid-stroke has no preferred side), times `s`: branch-free.
#[inline(always)]
pub(crate) fn sgn_times(x: f64, s: f64) -> f64 {
    let p = if x > 0.0 { s } else { 0.0 };
    if x < 0.0 {
        -s
    } else {
        p
    }
}

/// Runtime state of the MR model.
#[derive(Debug, Clone)]
pub(crate) struct MrDamper {
    cfg: MrDamperConfig,
    pub(crate) lag: Lag2,
    /// 16 v_gain and 16 x_sign_term: the force law's tanh argument pre-scaled for
    /// [`TanhTable::eval16`].
    pub(crate) g16: f64,
    pub(crate) s16: f64,
    pub(crate) table: &'static TanhTable,
    /// tanh of the force law at the plant state (x, v) the last period ended on: the next period's
    /// first stage reuses it when the state is still that one.
    pub(crate) end: (f64, f64, f64),
}

impl MrDamper {
    /// At sub-step `h`, s.
    pub(crate) fn new(cfg: &MrDamperConfig, h: f64) -> Self {
        let lag = Lag2::new(cfg.driver.tau_s, cfg.field_tau_s, cfg.driver.i_max, h);
        Self {
            cfg: cfg.clone(),
            lag,
            g16: SCALE * cfg.v_gain,
            s16: SCALE * cfg.x_sign_term,
            table: fast_tanh::table(),
            end: (f64::NAN, f64::NAN, f64::NAN),
        }
    }

    /// Viscous and friction coefficients at effective current `i`.
    #[inline(always)]
    pub(crate) fn coeffs(&self, i: f64) -> (f64, f64) {
        (self.cfg.c0 + self.cfg.c1 * i, self.cfg.f0 + self.cfg.f1 * i)
    }

    /// The largest friction coefficient the lag can reach (at the driver's i_max), N.
    #[inline(always)]
    pub(crate) fn fric_max(&self) -> f64 {
        self.cfg.f0 + self.cfg.f1 * self.cfg.driver.i_max
    }

    /// tanh of the force law's argument at stroke `x`, velocity `v`.
    #[inline(always)]
    pub(crate) fn tanh_at(&self, x: f64, v: f64) -> f64 {
        self.table.eval16(self.g16 * v + sgn_times(x, self.s16))
    }

    /// Damper force with the present effective current, N.
    #[inline]
    pub(crate) fn force_now(&self, x: f64, v: f64) -> f64 {
        let (visc, fric) = self.coeffs(self.lag.f);
        visc * v + fric * self.tanh_at(x, v)
    }
}

#[cfg(test)]
pub(crate) mod reference {
    //! The force model as it was before the fast tanh: libm-grade tanh through one `exp`.

    use crate::damper::NonlinearForce;
    use crate::driver::Lag2;

    /// sgn with sgn(0) = 0.
    pub(crate) fn sgn(x: f64) -> f64 {
        if x > 0.0 {
            1.0
        } else if x < 0.0 {
            -1.0
        } else {
            0.0
        }
    }

    /// tanh through one `exp`, within 1e-15 relative of libm.
    pub(crate) fn tanh(u: f64) -> f64 {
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

    /// The previous force law.
    pub(crate) fn force(c: &super::MrDamperConfig, i: f64, x: f64, v: f64) -> f64 {
        (c.c0 + c.c1 * i) * v + (c.f0 + c.f1 * i) * tanh(c.v_gain * v + c.x_sign_term * sgn(x))
    }

    /// The previous model as the plant's generic stage-by-stage RK4 ran it.
    #[derive(Debug, Clone)]
    pub(crate) struct RefMr {
        cfg: super::MrDamperConfig,
        pub(crate) lag: Lag2,
        visc: [f64; 3],
        fric: [f64; 3],
    }

    impl RefMr {
        pub(crate) fn new(cfg: &super::MrDamperConfig, h: f64) -> Self {
            let lag = Lag2::new(cfg.driver.tau_s, cfg.field_tau_s, cfg.driver.i_max, h);
            Self { cfg: cfg.clone(), lag, visc: [cfg.c0; 3], fric: [cfg.f0; 3] }
        }
    }

    impl NonlinearForce for RefMr {
        fn begin_substep(&mut self) {
            let i = self.lag.stages();
            self.visc = i.map(|i| self.cfg.c0 + self.cfg.c1 * i);
            self.fric = i.map(|i| self.cfg.f0 + self.cfg.f1 * i);
        }

        fn force<const S: usize>(&self, x: f64, v: f64) -> f64 {
            let c = &self.cfg;
            self.visc[S] * v + self.fric[S] * tanh(c.v_gain * v + c.x_sign_term * sgn(x))
        }

        fn end_substep(&mut self, _x0: f64, _v0: f64, _x1: f64, _v1: f64) {
            self.lag.advance();
        }

        fn force_now(&self, x: f64, v: f64) -> f64 {
            force(&self.cfg, self.lag.f, x, v)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast force law is the previous one within 2e-12 N (the tanh error times f0 + f1 I) over
    /// strokes, velocities and currents (dense in v across the tanh transition and out to 0.5 m/s).
    #[test]
    fn force_law_matches_previous_model() {
        let cfg = MrDamperConfig::default();
        let mut d = MrDamper::new(&cfg, 50e-6);
        let mut worst = 0.0f64;
        for i in [0.0, 0.05, 0.2, 0.4] {
            d.lag.f = i;
            for x in [-0.1, -1e-3, 0.0, 1e-3, 0.1] {
                for k in -50_000..=50_000 {
                    let v = k as f64 * 1e-5 + 1.7e-9;
                    worst = worst.max((d.force_now(x, v) - reference::force(&cfg, i, x, v)).abs());
                }
            }
        }
        assert!(worst < 2e-12, "worst force difference {worst} N");
    }
}

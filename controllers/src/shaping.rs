//! Response-time shaping of the damper command (thesis 3.3).
//!
//! An on-off law switches the damper abruptly, and the force discontinuity puts harmonics at 3w, 5w, ...
//! into the sprung mass's acceleration. A slow damper hides them; a fast one shows them. The thesis's
//! remedy filters the command so that it approaches each new value as `1 - exp(-a t)`, the same shape as a
//! damper's own response (thesis eq. 5-2), trading some control performance for smoothness (ch. 5).
//!
//! The filter is first order, `a = ln(10) / t90` so a step reaches 90 % after `response_time_s`, and
//! exact for the real time between samples: `y_n = c_n + (y_{n-1} - c_n) exp(-a (t_n - t_{n-1}))`. Each
//! command is approached over the interval that ends at its own sample, so the filter adds no sample of
//! delay; a step issued at sample `k` is at `1 - exp(-a (t - t_{k-1}))` at time `t`, i.e. it crosses 90 %
//! within one sample of `t90` after the step.

use serde::{Deserialize, Serialize};

use crate::error::check_range;
use crate::filters::DT_REL_TOL;
use crate::ParamError;

/// Shaping filter parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShapingConfig {
    /// Shape the command at all. Default false: the thesis's tests ran without it, and it costs
    /// performance (thesis ch. 5).
    pub enabled: bool,
    /// Time for a step to reach 90 % of its change, s. Default 0.010 (10 ms, the average response time
    /// of the generic MR damper in thesis Table 11). Checked even when disabled, in [1e-4, 10].
    pub response_time_s: f64,
}

impl Default for ShapingConfig {
    fn default() -> Self {
        Self { enabled: false, response_time_s: 0.010 }
    }
}

impl ShapingConfig {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("shaping.response_time_s", self.response_time_s, 1e-4, 10.0)?;
        Ok(())
    }
}

/// The shaping filter: one `apply` per cycle.
#[derive(Debug, Clone)]
pub struct ShapingFilter {
    cfg: ShapingConfig,
    /// ln(10) / t90, 1/s.
    a: f64,
    /// dt the decay is cached for (0 = none) and `exp(-a dt)`.
    dt: f64,
    decay: f64,
    y: f64,
    t_last: u64,
    primed: bool,
}

impl ShapingFilter {
    /// A filter for `cfg` (validated).
    pub fn new(cfg: &ShapingConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        Ok(Self {
            cfg: cfg.clone(),
            a: core::f64::consts::LN_10 / cfg.response_time_s,
            dt: 0.0,
            decay: 1.0,
            y: 0.0,
            t_last: 0,
            primed: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &ShapingConfig {
        &self.cfg
    }

    /// The last output.
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Forget the history: the next command is passed through unshaped and becomes the starting point.
    pub fn reset(&mut self) {
        self.primed = false;
    }

    /// Start from `fraction` at time `t_ns` (e.g. the fail-safe command the damper is known to be at).
    pub fn reset_to(&mut self, t_ns: u64, fraction: f64) {
        if fraction.is_finite() {
            self.y = fraction;
            self.t_last = t_ns;
            self.primed = true;
        } else {
            self.primed = false;
        }
    }

    /// Shape the command `fraction` issued at `t_ns`; returns the fraction to send now.
    ///
    /// Disabled: `fraction` unchanged. Enabled: the first command after construction or [`reset`]
    /// passes unchanged; a non-finite command is ignored (the output keeps approaching the last good
    /// one); a repeated or earlier timestamp moves nothing (an earlier one becomes the new time base).
    ///
    /// [`reset`]: ShapingFilter::reset
    pub fn apply(&mut self, t_ns: u64, fraction: f64) -> f64 {
        if !self.cfg.enabled {
            return fraction;
        }
        if !fraction.is_finite() {
            return self.y;
        }
        if !self.primed {
            self.reset_to(t_ns, fraction);
            return fraction;
        }
        if t_ns <= self.t_last {
            self.t_last = t_ns;
            return self.y;
        }
        let dt = (t_ns - self.t_last) as f64 * 1e-9;
        self.t_last = t_ns;
        if (dt - self.dt).abs() > DT_REL_TOL * self.dt || self.dt == 0.0 {
            self.decay = (-self.a * dt).exp();
            self.dt = dt;
        }
        self.y = fraction + (self.y - fraction) * self.decay;
        self.y
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_NS: u64 = 500_000;

    /// Step 0 -> 1 at sample `k0`; time from the step to the first output >= 0.9, s.
    fn t90_of(f: &mut ShapingFilter, dt_ns: impl Fn(u64) -> u64) -> f64 {
        let k0 = 10;
        let mut t = 0u64;
        let mut t_step = 0;
        for k in 0..200_000u64 {
            let cmd = if k >= k0 { 1.0 } else { 0.0 };
            if k == k0 {
                t_step = t;
            }
            let y = f.apply(t, cmd);
            if k >= k0 && y >= 0.9 {
                return (t - t_step) as f64 * 1e-9;
            }
            t += dt_ns(k);
        }
        f64::INFINITY
    }

    #[test]
    fn a_step_reaches_90_percent_at_t90_within_one_sample() {
        for t90 in [0.002, 0.0073, 0.010, 0.0125, 0.1] {
            let cfg = ShapingConfig { enabled: true, response_time_s: t90 };
            let t = t90_of(&mut ShapingFilter::new(&cfg).unwrap(), |_| DT_NS);
            println!("t90 {:.4} s: 90 % after {:.4} s", t90, t);
            assert!((t - t90).abs() <= DT_NS as f64 * 1e-9 + 1e-12, "t90 {t90}: {t}");
            // With irregular sampling (missed cycles, jitter) it is still exact in real time.
            let t = t90_of(&mut ShapingFilter::new(&cfg).unwrap(), |k| {
                if k % 7 == 3 {
                    2 * DT_NS
                } else {
                    DT_NS + (k % 3) * 20_000
                }
            });
            assert!((t - t90).abs() <= 2.0 * DT_NS as f64 * 1e-9 + 1e-12, "irregular, t90 {t90}: {t}");
        }
    }

    #[test]
    fn follows_the_exact_exponential() {
        let cfg = ShapingConfig { enabled: true, response_time_s: 0.01 };
        let mut f = ShapingFilter::new(&cfg).unwrap();
        let a = core::f64::consts::LN_10 / 0.01;
        f.apply(0, 0.2);
        // Step to 0.8 issued at t = 1 ms (the previous sample was at 0): the output follows the exact
        // exponential from t = 0, sample after sample.
        for k in 2..100u64 {
            let y = f.apply(k * DT_NS, 0.8);
            let since = k as f64 * DT_NS as f64 * 1e-9;
            let exact = 0.8 - 0.6 * (-a * since).exp();
            assert!((y - exact).abs() < 1e-12, "k {k}: {y} vs {exact}");
        }
    }

    #[test]
    fn disabled_passes_through_and_edge_cases_hold() {
        let mut off = ShapingFilter::new(&ShapingConfig::default()).unwrap();
        for (k, c) in [0.0, 1.0, 0.3, f64::NAN].into_iter().enumerate() {
            let y = off.apply(k as u64 * DT_NS, c);
            assert!(y == c || (y.is_nan() && c.is_nan()));
        }
        let mut f = ShapingFilter::new(&ShapingConfig { enabled: true, response_time_s: 0.01 }).unwrap();
        assert_eq!(f.apply(1_000_000, 0.5), 0.5, "first command passes");
        let y = f.apply(1_500_000, 1.0);
        assert!(y > 0.5 && y < 1.0);
        assert_eq!(f.apply(1_500_000, 0.0), y, "repeated timestamp: no time, no change");
        assert_eq!(f.apply(1_000_000, 0.0), y, "time going back: no change");
        assert_eq!(f.apply(2_000_000, f64::NAN), y, "non-finite command ignored");
        assert_eq!(f.apply(u64::MAX, 1.0), 1.0, "an enormous gap completes the step");
        f.reset_to(0, 0.0);
        assert_eq!(f.output(), 0.0);
        assert!(f.apply(DT_NS, 1.0) > 0.0);
        f.reset();
        assert_eq!(f.apply(2 * DT_NS, 0.25), 0.25);
        assert!(ShapingFilter::new(&ShapingConfig { enabled: false, response_time_s: 0.0 }).is_err());
        let e = ShapingConfig { enabled: true, response_time_s: f64::NAN }.validate().unwrap_err();
        assert_eq!(e.param, "shaping.response_time_s");
        assert_eq!(ShapingFilter::new(&ShapingConfig::default()).unwrap().config(), &ShapingConfig::default());
    }

    #[test]
    fn config_deserialises_with_defaults_and_rejects_unknown_fields() {
        use serde::de::value::{Error, MapDeserializer};
        let de =
            |k: &'static str| ShapingConfig::deserialize(MapDeserializer::<_, Error>::new([(k, 0.005)].into_iter()));
        assert_eq!(de("response_time_s").unwrap(), ShapingConfig { enabled: false, response_time_s: 0.005 });
        assert!(de("t90").is_err());
    }
}

//! The damper current driver (AMC 12A8 PWM amplifier in current mode) and the lag that follows it.
//!
//! Both are first-order lags, integrated exactly for a command held over a sub-step (zero-order hold):
//! the decay factors exp(-h / tau) for the full and the half sub-step are precomputed, so the RK4
//! stages see the exact lagged value at their own instants. The driver's output is clamped to
//! 0..i_max by clamping its input: a first-order lag of an in-range input stays in range.

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, SimError};

/// The current driver: first-order current loop with a saturated output.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriverConfig {
    /// Current-loop time constant, s (the electrical response time is 2.3 tau to 90 %).
    pub tau_s: f64,
    /// Maximum output current, A; commands are clamped to 0..i_max.
    pub i_max: f64,
}

impl Default for DriverConfig {
    /// tau 2.3 ms, 0.4 A (reference.md section 6; the thesis tests go up to 0.4 A).
    fn default() -> Self {
        Self { tau_s: 2.3e-3, i_max: 0.4 }
    }
}

impl DriverConfig {
    /// Check the fields; `prefix` is the config path of this table (e.g. `damper.driver`).
    pub fn validate(&self, prefix: &str) -> Result<(), SimError> {
        non_negative(&format!("{prefix}.tau_s"), self.tau_s)?;
        positive(&format!("{prefix}.i_max"), self.i_max)
    }
}

/// Decay factors of one first-order lag over a sub-step `h` and half a sub-step.
fn decays(tau: f64, h: f64) -> (f64, f64) {
    if tau > 0.0 {
        ((-h / tau).exp(), (-0.5 * h / tau).exp())
    } else {
        (0.0, 0.0)
    }
}

/// How much of the first lag's initial error reaches the second lag's output after time `t`:
/// g(t) = tau1 (e2 - e1) / (tau2 - tau1), with its limits for equal or zero time constants.
fn coupling(tau1: f64, tau2: f64, t: f64, e1: f64, e2: f64) -> f64 {
    if tau1 <= 0.0 {
        0.0
    } else if tau2 <= 0.0 {
        e1
    } else if (tau2 - tau1).abs() <= 1e-9 * tau1.max(tau2) {
        t / tau1 * e1
    } else {
        tau1 * (e2 - e1) / (tau2 - tau1)
    }
}

/// Two first-order lags in cascade (driver then field), exact for a held input.
#[derive(Debug, Clone)]
pub(crate) struct Lag2 {
    /// First lag output (the driver current), A.
    pub(crate) d: f64,
    /// Second lag output (the effective current), A.
    pub(crate) f: f64,
    /// Held, clamped input, A.
    target: f64,
    i_max: f64,
    e1: (f64, f64),
    e2: (f64, f64),
    g: (f64, f64),
}

impl Lag2 {
    /// Lags `tau1` then `tau2` (s, 0 = instant) at sub-step `h` (s), input clamped to 0..`i_max`.
    pub(crate) fn new(tau1: f64, tau2: f64, i_max: f64, h: f64) -> Self {
        let e1 = decays(tau1, h);
        let e2 = decays(tau2, h);
        let g = (coupling(tau1, tau2, h, e1.0, e2.0), coupling(tau1, tau2, 0.5 * h, e1.1, e2.1));
        Self { d: 0.0, f: 0.0, target: 0.0, i_max, e1, e2, g }
    }

    /// Hold a new command (already sanitised to finite, >= 0).
    #[inline]
    pub(crate) fn set_command(&mut self, i: f64) {
        self.target = i.min(self.i_max);
    }

    /// Second-lag output at the start, middle and end of the next sub-step.
    #[inline]
    pub(crate) fn stages(&self) -> [f64; 3] {
        let u = self.target;
        let (dd, df) = (self.d - u, self.f - u);
        [self.f, u + df * self.e2.1 + dd * self.g.1, u + df * self.e2.0 + dd * self.g.0]
    }

    /// Advance both lags by one sub-step.
    #[inline]
    pub(crate) fn advance(&mut self) {
        let u = self.target;
        let (dd, df) = (self.d - u, self.f - u);
        self.f = u + df * self.e2.0 + dd * self.g.0;
        self.d = u + dd * self.e1.0;
    }
}

/// Time for the cascade of lags `tau1`, `tau2` (s) to reach 90 % of a step, s.
pub(crate) fn t90_cascade(tau1: f64, tau2: f64) -> f64 {
    let y = |t: f64| {
        let e1 = if tau1 > 0.0 { (-t / tau1).exp() } else { 0.0 };
        let e2 = if tau2 > 0.0 { (-t / tau2).exp() } else { 0.0 };
        1.0 - e2 - coupling(tau1, tau2, t, e1, e2)
    };
    let (mut lo, mut hi) = (0.0, 10.0 * (tau1 + tau2) + 1e-9);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if y(mid) < 0.9 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The second time constant that gives the cascade a 90 % time of `t90` after a first lag `tau1`, if
/// one exists (t90 must exceed the first lag's own 90 % time).
pub(crate) fn tau2_for_t90(tau1: f64, t90: f64) -> Option<f64> {
    if !(t90.is_finite() && t90 > t90_cascade(tau1, 0.0)) {
        return None;
    }
    let (mut lo, mut hi) = (0.0, t90);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if t90_cascade(tau1, mid) < t90 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stepping the exact discretisation matches the closed-form step response of the cascade.
    #[test]
    fn cascade_matches_closed_form() {
        for (t1, t2) in [(2.3e-3, 4.3e-3), (2.3e-3, 2.3e-3), (0.0, 7e-3), (2.3e-3, 0.0), (0.0, 0.0)] {
            let h = 50e-6;
            let mut lag = Lag2::new(t1, t2, 0.4, h);
            lag.set_command(0.4);
            for k in 1..=400 {
                let mid = lag.stages()[1];
                lag.advance();
                for (t, got) in [((k as f64 - 0.5) * h, mid), (k as f64 * h, lag.f)] {
                    let e1 = if t1 > 0.0 { (-t / t1).exp() } else { 0.0 };
                    let e2 = if t2 > 0.0 { (-t / t2).exp() } else { 0.0 };
                    let want = 0.4 * (1.0 - e2 - coupling(t1, t2, t, e1, e2));
                    assert!((got - want).abs() < 1e-12, "{t1} {t2} t {t}: {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn output_is_clamped() {
        let mut lag = Lag2::new(2.3e-3, 4.3e-3, 0.4, 50e-6);
        lag.set_command(3.0);
        for _ in 0..10_000 {
            lag.advance();
            assert!(lag.d <= 0.4 + 1e-15 && lag.f <= 0.4 + 1e-15);
        }
        assert!((lag.f - 0.4).abs() < 1e-12);
    }

    #[test]
    fn t90_inverse() {
        assert!((t90_cascade(1e-3, 0.0) - 1e-3 * 10f64.ln()).abs() < 1e-12);
        let tau2 = tau2_for_t90(2.3e-3, 13e-3).unwrap();
        assert!((t90_cascade(2.3e-3, tau2) - 13e-3).abs() < 1e-9);
        assert!(tau2_for_t90(2.3e-3, 4e-3).is_none());
    }
}

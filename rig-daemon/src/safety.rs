//! The safety stage: the last thing between a law and the amplifier.
//!
//! It clamps the current to [0, I_max], applies an optional slew limit, and substitutes the configured
//! fail-safe current whenever the cycle cannot trust its inputs. Every entry into and exit from fail-safe
//! is reported as a [`SafetyEvent`] so the logger can record it. Nothing here allocates.

use controllers::error::{check_positive, check_range};
use controllers::ParamError;

/// Current limits and the fail-safe current.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest current the amplifier may be commanded, A (> 0).
    pub i_max_a: f64,
    /// Current written whenever the loop cannot trust its inputs, A (in [0, i_max_a]). An MR damper at
    /// 0 A is a soft passive damper, which is the passive failure mode of a semi-active suspension.
    pub fail_safe_a: f64,
    /// Largest change of the command per second, A/s; 0 disables the slew limit.
    pub slew_a_per_s: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self { i_max_a: 0.4, fail_safe_a: 0.0, slew_a_per_s: 0.0 }
    }
}

impl LimitsConfig {
    /// Check the fields against each other.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("limits.i_max_a", self.i_max_a)?;
        check_range("limits.fail_safe_a", self.fail_safe_a, 0.0, self.i_max_a)?;
        check_range("limits.slew_a_per_s", self.slew_a_per_s, 0.0, f64::MAX)?;
        Ok(())
    }
}

/// Why the loop is in fail-safe.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum FailCause {
    /// A sensor signal was stale, missing, out of range or not finite.
    BadSample = 1,
    /// The estimator has not settled (start-up or after a reset).
    EstimatorSettling = 2,
    /// The HAL returned an error.
    HalError = 3,
    /// The overrun policy tripped.
    Overrun = 4,
    /// An operator forced it.
    Operator = 5,
    /// The law or current map produced a non-finite value.
    BadDemand = 6,
    /// A signal failed the configured plausibility check (`[cycle.plausibility]`: a spike).
    Implausible = 7,
}

impl FailCause {
    /// The cause with this discriminant (`FailCause as u8`).
    pub fn from_u8(v: u8) -> Option<FailCause> {
        Some(match v {
            1 => FailCause::BadSample,
            2 => FailCause::EstimatorSettling,
            3 => FailCause::HalError,
            4 => FailCause::Overrun,
            5 => FailCause::Operator,
            6 => FailCause::BadDemand,
            7 => FailCause::Implausible,
            _ => return None,
        })
    }

    /// Short name for logs.
    pub fn name(self) -> &'static str {
        match self {
            FailCause::BadSample => "bad-sample",
            FailCause::EstimatorSettling => "estimator-settling",
            FailCause::HalError => "hal-error",
            FailCause::Overrun => "overrun",
            FailCause::Operator => "operator",
            FailCause::BadDemand => "bad-demand",
            FailCause::Implausible => "implausible",
        }
    }
}

/// A transition of the safety stage, for the event log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyEvent {
    /// Entered fail-safe (or changed cause while in it).
    Enter(FailCause),
    /// Left fail-safe: the law drives the damper again.
    Leave,
    /// The requested current was outside [0, I_max] and was clamped (reported once per episode).
    Clamped,
}

/// The safety stage's state.
#[derive(Debug, Clone)]
pub struct Safety {
    cfg: LimitsConfig,
    cause: Option<FailCause>,
    clamping: bool,
    last: f64,
    last_t_ns: Option<u64>,
}

impl Safety {
    /// A safety stage that starts in fail-safe (settling) with the fail-safe current as its last output.
    pub fn new(cfg: LimitsConfig) -> Result<Safety, ParamError> {
        cfg.validate()?;
        Ok(Safety { cfg, cause: None, clamping: false, last: cfg.fail_safe_a, last_t_ns: None })
    }

    /// The limits in force.
    pub fn limits(&self) -> &LimitsConfig {
        &self.cfg
    }

    /// Current cause of fail-safe, if any.
    pub fn cause(&self) -> Option<FailCause> {
        self.cause
    }

    /// The final command for this cycle. `fault` is the reason the inputs cannot be trusted, if any;
    /// `requested` is what the law and map asked for. Returns the current and the transition, if any.
    pub fn apply(&mut self, t_ns: u64, requested: f64, fault: Option<FailCause>) -> (f64, Option<SafetyEvent>) {
        let fault = match fault {
            None if !requested.is_finite() => Some(FailCause::BadDemand),
            f => f,
        };
        let mut event = match (self.cause, fault) {
            (None, Some(c)) => Some(SafetyEvent::Enter(c)),
            (Some(a), Some(b)) if a != b => Some(SafetyEvent::Enter(b)),
            (Some(_), None) => Some(SafetyEvent::Leave),
            _ => None,
        };
        self.cause = fault;
        let target = if fault.is_some() {
            self.cfg.fail_safe_a
        } else {
            let clamped = requested.clamp(0.0, self.cfg.i_max_a);
            let clamping = clamped != requested;
            if clamping && !self.clamping && event.is_none() {
                event = Some(SafetyEvent::Clamped);
            }
            self.clamping = clamping;
            clamped
        };
        // The slew limit applies to law output only: fail-safe is reached within the cycle.
        let out = match (self.last_t_ns, self.cfg.slew_a_per_s > 0.0 && fault.is_none()) {
            (Some(t0), true) if t_ns > t0 => {
                let step = self.cfg.slew_a_per_s * (t_ns - t0) as f64 * 1e-9;
                target.clamp(self.last - step, self.last + step)
            }
            _ => target,
        };
        self.last = out;
        self.last_t_ns = Some(t_ns);
        (out, event)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn safety(slew: f64) -> Safety {
        Safety::new(LimitsConfig { i_max_a: 0.4, fail_safe_a: 0.1, slew_a_per_s: slew }).unwrap()
    }

    #[test]
    fn clamps_and_reports_once() {
        let mut s = safety(0.0);
        assert_eq!(s.apply(0, 0.3, None), (0.3, None));
        assert_eq!(s.apply(1, 0.9, None), (0.4, Some(SafetyEvent::Clamped)));
        assert_eq!(s.apply(2, 0.9, None), (0.4, None));
        assert_eq!(s.apply(3, -1.0, None), (0.0, None));
        assert_eq!(s.apply(4, 0.2, None), (0.2, None));
        assert_eq!(s.apply(5, -1.0, None).1, Some(SafetyEvent::Clamped));
    }

    #[test]
    fn fail_safe_enters_within_the_cycle_and_leaves() {
        let mut s = safety(1.0); // slow slew must not delay the fail-safe
        s.apply(0, 0.1, None);
        assert_eq!(
            s.apply(500_000, 0.4, Some(FailCause::BadSample)),
            (0.1, Some(SafetyEvent::Enter(FailCause::BadSample)))
        );
        assert_eq!(s.apply(1_000_000, 0.4, Some(FailCause::HalError)).1, Some(SafetyEvent::Enter(FailCause::HalError)));
        let (i, e) = s.apply(1_500_000, 0.4, None);
        assert_eq!(e, Some(SafetyEvent::Leave));
        assert!((i - 0.1005).abs() < 1e-12, "slew-limited leave: {i}");
    }

    #[test]
    fn nan_demand_is_a_fault() {
        let mut s = safety(0.0);
        assert_eq!(s.apply(0, f64::NAN, None), (0.1, Some(SafetyEvent::Enter(FailCause::BadDemand))));
    }

    #[test]
    fn bad_limits_named() {
        let e = Safety::new(LimitsConfig { i_max_a: 0.4, fail_safe_a: 0.5, slew_a_per_s: 0.0 }).unwrap_err();
        assert_eq!(e.param, "limits.fail_safe_a");
        let e = Safety::new(LimitsConfig { i_max_a: -1.0, ..Default::default() }).unwrap_err();
        assert_eq!(e.param, "limits.i_max_a");
    }
}

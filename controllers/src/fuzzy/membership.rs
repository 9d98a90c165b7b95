//! Trapezoidal membership functions: three sets per input (negative, neutral, positive) and three per
//! output (small, medium, large), each family symmetric by construction.

use serde::{Deserialize, Serialize};

use crate::error::check_range;
use crate::ParamError;

/// The three sets of one input variable, symmetric about zero.
///
/// - neutral: 1 on `[-core, core]`, falling linearly to 0 at `+-support`;
/// - negative: 1 for `x <= -support`, falling linearly to 0 at `-core`;
/// - positive: the mirror of negative.
///
/// The sets form a partition (the three memberships sum to 1 everywhere), so every input fires some rule
/// and the aggregated output set is never empty. `core = 0` makes neutral a triangle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputSets {
    /// Half-width of neutral's plateau, in the variable's unit (finite, >= 0, < `support`).
    pub core: f64,
    /// Where negative and positive reach full membership, in the variable's unit (finite, > `core`).
    pub support: f64,
}

impl InputSets {
    /// Check `0 <= core < support`, both finite; `name` prefixes the error's parameter path.
    pub fn validate(&self, name: &str) -> Result<(), ParamError> {
        core_below_support(name, self.core, self.support, f64::MAX)
    }

    /// Memberships `[negative, neutral, positive]` of `x`. NaN counts as 0 (neutral); infinities are
    /// fully negative or positive.
    #[inline]
    pub fn grades(&self, x: f64) -> [f64; 3] {
        let x = if x.is_nan() { 0.0 } else { x };
        // Shoulder rising from 0 at `core` to 1 at `support`, of |x|; the side decides which set gets it.
        let edge = ((x.abs() - self.core) / (self.support - self.core)).clamp(0.0, 1.0);
        if x < 0.0 {
            [edge, 1.0 - edge, 0.0]
        } else {
            [0.0, 1.0 - edge, edge]
        }
    }
}

/// The three output sets on the normalised universe `u` in [0, 1] (`u = (C - C_min) / (C_max - C_min)`),
/// symmetric about `u = 0.5`.
///
/// - medium: 1 on `[0.5 - core, 0.5 + core]`, falling linearly to 0 at `0.5 +- support`;
/// - small: 1 on `[0, 0.5 - support]`, falling linearly to 0 at `0.5 - core`;
/// - large: the mirror of small.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSets {
    /// Half-width of medium's plateau, fraction of the universe (finite, >= 0, < `support`).
    pub core: f64,
    /// Half-width of medium's base, fraction of the universe (finite, > `core`, <= 0.5).
    pub support: f64,
}

impl Default for OutputSets {
    /// Equal thirds: small 1 on [0, 1/6], medium 1 on [1/3, 2/3], large 1 on [5/6, 1], ramps 1/6 wide.
    /// Our choice: the thesis's Figure 97 shows three trapezoids but its breakpoints are not in the text.
    fn default() -> Self {
        OutputSets { core: 1.0 / 6.0, support: 1.0 / 3.0 }
    }
}

impl OutputSets {
    /// Check `0 <= core < support <= 0.5`.
    pub fn validate(&self, name: &str) -> Result<(), ParamError> {
        core_below_support(name, self.core, self.support, 0.5)
    }

    /// Corners of set `k` (0 small, 1 medium, 2 large) as `[a, b, c, d]`: 0 below `a`, rising to 1 at `b`,
    /// 1 to `c`, falling to 0 at `d`. Small starts at full membership (`a = b = 0`), large ends there.
    #[inline]
    pub fn corners(&self, k: usize) -> [f64; 4] {
        let (c, s) = (self.core, self.support);
        match k {
            0 => [0.0, 0.0, 0.5 - s, 0.5 - c],
            1 => [0.5 - s, 0.5 - c, 0.5 + c, 0.5 + s],
            _ => [0.5 + c, 0.5 + s, 1.0, 1.0],
        }
    }
}

/// Membership of `u` in the trapezoid with corners `[a, b, c, d]`; a zero-width ramp is a step.
#[inline]
pub(crate) fn trapezoid(t: [f64; 4], u: f64) -> f64 {
    let [a, b, c, d] = t;
    if u < b {
        if u <= a {
            0.0
        } else {
            (u - a) / (b - a)
        }
    } else if u <= c {
        1.0
    } else if u >= d {
        0.0
    } else {
        (d - u) / (d - c)
    }
}

/// `0 <= core < support <= max`, both finite; errors name `{name}.core` / `{name}.support`.
fn core_below_support(name: &str, core: f64, support: f64, max: f64) -> Result<(), ParamError> {
    check_range(&format!("{name}.core"), core, 0.0, max)?;
    check_range(&format!("{name}.support"), support, 0.0, max)?;
    if support <= core {
        return Err(ParamError::new(format!("{name}.support"), support, format!("must exceed {name}.core = {core}")));
    }
    Ok(())
}

//! The one error type of this crate: a parameter outside its allowed range.

/// A parameter that is missing, non-finite or out of range. The message names the parameter, the value
/// given and what is allowed, so that config errors can be shown to the operator as they are.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{param} = {value}: {allowed}")]
pub struct ParamError {
    /// Parameter path, e.g. `law.beta`.
    pub param: String,
    /// The value given, as text.
    pub value: String,
    /// What would be accepted, e.g. `must be in [0, 1]`.
    pub allowed: String,
}

impl ParamError {
    /// Build an error for `param` with value `value`.
    pub fn new(param: impl Into<String>, value: impl ToString, allowed: impl Into<String>) -> Self {
        Self { param: param.into(), value: value.to_string(), allowed: allowed.into() }
    }
}

/// Check that `value` is finite and in `[lo, hi]`.
pub fn check_range(param: &str, value: f64, lo: f64, hi: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(value)
    } else {
        Err(ParamError::new(param, value, format!("must be a finite number in [{lo}, {hi}]")))
    }
}

/// Check that `value` is finite and strictly positive.
pub fn check_positive(param: &str, value: f64) -> Result<f64, ParamError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ParamError::new(param, value, "must be a finite number > 0"))
    }
}

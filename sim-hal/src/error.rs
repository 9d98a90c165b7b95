//! The one error type of the simulated rig, and the small checks every config section uses.

use std::fmt::Display;

/// A simulation setup error. Messages name the offending parameter (as a dotted config path), the value
/// given and what would have been accepted, so an operator can fix the config without reading code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A parameter outside its allowed range or set.
    #[error("{param} = {value}: {allowed}")]
    Param {
        /// Dotted config path of the parameter, e.g. `plant.mass_kg`.
        param: String,
        /// The value given, as text.
        value: String,
        /// What the parameter accepts.
        allowed: String,
    },
}

impl SimError {
    /// A [`SimError::Param`] from anything printable.
    pub fn param(param: impl Into<String>, value: impl Display, allowed: impl Into<String>) -> Self {
        SimError::Param { param: param.into(), value: value.to_string(), allowed: allowed.into() }
    }
}

/// `v` must be finite and > 0.
pub(crate) fn positive(param: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(SimError::param(param, v, "must be finite and > 0"))
    }
}

/// `v` must be finite and >= 0.
pub(crate) fn non_negative(param: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(SimError::param(param, v, "must be finite and >= 0"))
    }
}

/// `v` must be finite.
pub(crate) fn finite(param: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SimError::param(param, v, "must be finite"))
    }
}

/// `lo <= v <= hi`, finite.
pub(crate) fn in_range(param: &str, v: f64, lo: f64, hi: f64) -> Result<(), SimError> {
    if v.is_finite() && v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SimError::param(param, v, format!("must be in [{lo}, {hi}]")))
    }
}

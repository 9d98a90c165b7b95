//! Damper maps (thesis 2.3 and 6.2): a forward map (velocity, current -> force) and an inverse map
//! (velocity, desired force -> current), in two kinds.
//!
//! - [`DamperMapKind::Table`] (default): a [`ForceGrid`] in signed velocity x current, bilinear forward,
//!   exact and unique inverse (piecewise linear and strictly monotone in current).
//! - [`DamperMapKind::Mlp`]: the thesis's pair of independently trained 2-40-1 perceptrons (tanh hidden,
//!   linear output, min-max normalisation), trained offline by [`train::train`] (Levenberg-Marquardt,
//!   seeded) on the same grid; the forward network also gives the reachable force band at a velocity, so
//!   that the inverse network is only asked inside it.
//!
//! The table is the default because it was both more accurate and faster on held-out data from an MR
//! damper model (docs/damper-maps.md has the figures and `cargo run --release -p controllers --example
//! damper_maps` measures them again).
//!
//! Evaluation (`force`, `current`) allocates nothing, never panics and never returns NaN. Out-of-reach
//! forces saturate at the nearer end of the current range and say so ([`Saturation`]).

mod grid;
mod mlp;
pub mod train;

pub use grid::{ForceGrid, TableMap};
pub use mlp::{Mlp, MlpWeights, HIDDEN};
pub use train::{TrainConfig, TrainReport};

use serde::{Deserialize, Serialize};

use crate::ParamError;

/// Which kind of map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DamperMapKind {
    /// The monotone table (default: more accurate and faster, see docs/damper-maps.md).
    #[default]
    Table,
    /// The thesis's MLP pair.
    Mlp,
}

/// A map as configured: the table itself, or the trained networks. Tagged with `kind`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DamperMapConfig {
    /// The monotone table.
    Table {
        /// Forces on the velocity x current grid.
        grid: ForceGrid,
    },
    /// The MLP pair.
    Mlp {
        /// Forward network: inputs (velocity m/s, current A), output force N.
        forward: MlpWeights,
        /// Inverse network: inputs (velocity m/s, force N), output current A.
        inverse: MlpWeights,
    },
}

impl DamperMapConfig {
    /// A map of `kind` from the data set `grid`: the table as it is, or both networks trained on its
    /// triples (the inverse without the zero-velocity column, where the force says nothing about the
    /// current). Offline: training allocates and takes seconds.
    pub fn fit(kind: DamperMapKind, grid: &ForceGrid, train: &TrainConfig) -> Result<Self, ParamError> {
        grid.validate()?;
        Ok(match kind {
            DamperMapKind::Table => DamperMapConfig::Table { grid: grid.clone() },
            DamperMapKind::Mlp => {
                let fwd: Vec<(f64, f64, f64)> = grid.triples().collect();
                let inv: Vec<(f64, f64, f64)> =
                    grid.triples().filter(|t| t.0 != 0.0).map(|(v, i, f)| (v, f, i)).collect();
                let (forward, _) = train::train(&fwd, train)?;
                let (inverse, _) = train::train(&inv, train)?;
                DamperMapConfig::Mlp { forward, inverse }
            }
        })
    }

    /// The kind.
    pub fn kind(&self) -> DamperMapKind {
        match self {
            DamperMapConfig::Table { .. } => DamperMapKind::Table,
            DamperMapConfig::Mlp { .. } => DamperMapKind::Mlp,
        }
    }
}

/// Whether the inverse map reached the desired force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Saturation {
    /// Reachable: the current gives the force (to the map's accuracy).
    #[default]
    None,
    /// Less force than the lowest current gives (or a force pushing with the motion, or NaN): I_min.
    Low,
    /// More force than the highest current gives: I_max.
    High,
}

/// The inverse map's answer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Inverse {
    /// The current, A, always in [I_min, I_max].
    pub current_a: f64,
    /// Whether the desired force was out of reach.
    pub saturation: Saturation,
}

impl Inverse {
    fn exact(current_a: f64) -> Self {
        Inverse { current_a, saturation: Saturation::None }
    }
}

/// Where `f` lies in the reachable band `[F(I_min), F(I_max)] = [lo, hi]` (in either order): `Ok((d, m))`
/// with the band's direction `d` = +-1 and `m = d (f - lo)` in `[0, d (hi - lo)]`, or the saturated
/// answer. A flat band (`lo == hi`, as at zero velocity) counts as increasing. NaN `f` saturates low.
#[inline]
fn reach(lo: f64, hi: f64, f: f64, i_min: f64, i_max: f64) -> Result<(f64, f64), Inverse> {
    let d = if hi >= lo { 1.0 } else { -1.0 };
    let m = d * (f - lo);
    if m.is_nan() || m < 0.0 {
        Err(Inverse { current_a: i_min, saturation: Saturation::Low })
    } else if m > d * (hi - lo) {
        Err(Inverse { current_a: i_max, saturation: Saturation::High })
    } else {
        Ok((d, m))
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Inner {
    Table(TableMap),
    Mlp { forward: Box<Mlp>, inverse: Box<Mlp>, i_min: f64, i_max: f64 },
}

/// A validated damper map, ready for the loop.
#[derive(Debug, Clone, PartialEq)]
pub struct DamperMap {
    inner: Inner,
}

impl DamperMap {
    /// Validate `cfg` and build the map.
    pub fn new(cfg: &DamperMapConfig) -> Result<Self, ParamError> {
        let inner = match cfg {
            DamperMapConfig::Table { grid } => Inner::Table(TableMap::new(grid)?),
            DamperMapConfig::Mlp { forward, inverse } => {
                let forward = Mlp::new(forward, "damper_map.forward")?;
                let inverse = Mlp::new(inverse, "damper_map.inverse")?;
                let (i_min, i_max) = forward.input_range(1);
                Inner::Mlp { forward: Box::new(forward), inverse: Box::new(inverse), i_min, i_max }
            }
        };
        Ok(DamperMap { inner })
    }

    /// The kind.
    pub fn kind(&self) -> DamperMapKind {
        match self.inner {
            Inner::Table(_) => DamperMapKind::Table,
            Inner::Mlp { .. } => DamperMapKind::Mlp,
        }
    }

    /// The current range `(I_min, I_max)`, A: the table's current axis, or the forward network's
    /// training range.
    pub fn current_range(&self) -> (f64, f64) {
        match &self.inner {
            Inner::Table(t) => t.current_range(),
            Inner::Mlp { i_min, i_max, .. } => (*i_min, *i_max),
        }
    }

    /// Forward map: the force, N, at signed velocity `v_mps` and current `i_a` (both clamped to the
    /// map's ranges; NaN as the lower end). Finite for every input.
    #[inline]
    pub fn force(&self, v_mps: f64, i_a: f64) -> f64 {
        match &self.inner {
            Inner::Table(t) => t.force(v_mps, i_a),
            Inner::Mlp { forward, .. } => forward.eval(v_mps, i_a),
        }
    }

    /// Inverse map: the current for force `f_n` at signed velocity `v_mps`, saturated (and flagged) at
    /// the nearer end of the current range when the force is out of reach. Never NaN.
    #[inline]
    pub fn current(&self, v_mps: f64, f_n: f64) -> Inverse {
        match &self.inner {
            Inner::Table(t) => t.current(v_mps, f_n),
            Inner::Mlp { forward, inverse, i_min, i_max } => {
                let (lo, hi) = (forward.eval(v_mps, *i_min), forward.eval(v_mps, *i_max));
                match reach(lo, hi, f_n, *i_min, *i_max) {
                    Ok(_) => Inverse::exact(inverse.eval(v_mps, f_n).clamp(*i_min, *i_max)),
                    Err(sat) => sat,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;

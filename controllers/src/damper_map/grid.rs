//! The table map: forces on a grid of signed velocity x current, bilinear forward, exact inverse.
//!
//! Velocity is signed so that an asymmetric damper (compression unlike extension, thesis 2.2) is mapped
//! as measured. Between grid points the force is bilinear; in current that is piecewise linear and, the
//! columns being strictly monotone, invertible exactly and uniquely: the inverse finds the current at
//! which the table's own forward map gives the desired force, to rounding.

use serde::{Deserialize, Serialize};

use super::{reach, Inverse};
use crate::ParamError;

/// A measured (or modelled) damper map: `forces_n[i][j]` is the force at `currents_a[i]` and
/// `velocities_mps[j]`. Also the data set the MLP maps are trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceGrid {
    /// Currents, A: at least 2, finite, >= 0, strictly increasing.
    pub currents_a: Vec<f64>,
    /// Signed velocities, m/s (positive extending the damper, force positive with it): at least 2,
    /// finite, strictly increasing.
    pub velocities_mps: Vec<f64>,
    /// Forces, N, `[current][velocity]`: finite; at each velocity > 0 strictly increasing with current,
    /// at each velocity < 0 strictly decreasing (more current, more force against the motion); any finite
    /// values at velocity 0.
    pub forces_n: Vec<Vec<f64>>,
}

fn axis(name: &str, xs: &[f64], lo: f64) -> Result<(), ParamError> {
    if xs.len() < 2 {
        return Err(ParamError::new(name, format!("{} values", xs.len()), "needs at least 2 values"));
    }
    for (i, &x) in xs.iter().enumerate() {
        if !x.is_finite() || x < lo {
            return Err(ParamError::new(format!("{name}[{i}]"), x, format!("must be finite and >= {lo}")));
        }
        if i > 0 && x <= xs[i - 1] {
            return Err(ParamError::new(
                format!("{name}[{i}]"),
                x,
                format!("must be greater than {name}[{}] = {} (strictly increasing)", i - 1, xs[i - 1]),
            ));
        }
    }
    Ok(())
}

impl ForceGrid {
    /// Check the grid; errors name the cell as `damper_map.grid.forces_n[i][j]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        const P: &str = "damper_map.grid";
        axis(&format!("{P}.currents_a"), &self.currents_a, 0.0)?;
        axis(&format!("{P}.velocities_mps"), &self.velocities_mps, f64::MIN)?;
        if self.forces_n.len() != self.currents_a.len() {
            return Err(ParamError::new(
                format!("{P}.forces_n"),
                format!("{} rows", self.forces_n.len()),
                format!("must have one row per current ({} rows)", self.currents_a.len()),
            ));
        }
        for (i, row) in self.forces_n.iter().enumerate() {
            if row.len() != self.velocities_mps.len() {
                return Err(ParamError::new(
                    format!("{P}.forces_n[{i}]"),
                    format!("{} columns", row.len()),
                    format!("must have one column per velocity ({} columns)", self.velocities_mps.len()),
                ));
            }
            for (j, &f) in row.iter().enumerate() {
                if !f.is_finite() {
                    return Err(ParamError::new(format!("{P}.forces_n[{i}][{j}]"), f, "must be finite"));
                }
                let v = self.velocities_mps[j];
                if i > 0 && v != 0.0 {
                    let below = self.forces_n[i - 1][j];
                    if (f - below) * v.signum() <= 0.0 {
                        return Err(ParamError::new(
                            format!("{P}.forces_n[{i}][{j}]"),
                            f,
                            format!(
                                "must be {} forces_n[{}][{j}] = {below}: at {v} m/s the force must grow in magnitude with current",
                                if v > 0.0 { "above" } else { "below" },
                                i - 1
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// The (velocity, current, force) triples of the grid, for training.
    pub fn triples(&self) -> impl Iterator<Item = (f64, f64, f64)> + '_ {
        self.currents_a
            .iter()
            .enumerate()
            .flat_map(move |(i, &c)| self.velocities_mps.iter().zip(&self.forces_n[i]).map(move |(&v, &f)| (v, c, f)))
    }
}

/// Index `j` and weight `t` with `x` between `xs[j]` and `xs[j + 1]`, clamped to the axis (no
/// extrapolation). `xs` has at least 2 values; NaN maps to the first cell.
#[inline]
fn locate(xs: &[f64], x: f64) -> (usize, f64) {
    let last = xs.len() - 1;
    if x.is_nan() || x <= xs[0] {
        return (0, 0.0);
    }
    if x >= xs[last] {
        return (last - 1, 1.0);
    }
    let j = xs.partition_point(|&v| v <= x) - 1;
    (j, (x - xs[j]) / (xs[j + 1] - xs[j]))
}

/// The validated table, stored flat (row-major by current) for the lookups.
#[derive(Debug, Clone, PartialEq)]
pub struct TableMap {
    currents: Vec<f64>,
    velocities: Vec<f64>,
    forces: Vec<f64>,
}

impl TableMap {
    /// Validate `grid` and copy it.
    pub fn new(grid: &ForceGrid) -> Result<Self, ParamError> {
        grid.validate()?;
        Ok(TableMap {
            currents: grid.currents_a.clone(),
            velocities: grid.velocities_mps.clone(),
            forces: grid.forces_n.iter().flatten().copied().collect(),
        })
    }

    /// The table's current range `(I_min, I_max)`, A.
    pub fn current_range(&self) -> (f64, f64) {
        (self.currents[0], self.currents[self.currents.len() - 1])
    }

    /// Force at current row `i`, interpolated to the velocity cell `(j, t)`.
    #[inline]
    fn column(&self, i: usize, j: usize, t: f64) -> f64 {
        let n = self.velocities.len();
        let row = &self.forces[i * n..(i + 1) * n];
        row[j] + t * (row[j + 1] - row[j])
    }

    /// Forward map: the force at velocity `v` (clamped to the velocity axis; NaN as its first value) and
    /// current `i` (clamped to the current axis; NaN as I_min), N. Bilinear.
    #[inline]
    pub fn force(&self, v: f64, i: f64) -> f64 {
        let (j, t) = locate(&self.velocities, v);
        let i = if i.is_nan() { self.currents[0] } else { i };
        let (k, s) = locate(&self.currents, i);
        let (lo, hi) = (self.column(k, j, t), self.column(k + 1, j, t));
        lo + s * (hi - lo)
    }

    /// Inverse map: the current that gives force `f` at velocity `v` on the table's own forward map,
    /// or the nearer end of the current range with the saturation flag when `f` is out of reach.
    #[inline]
    pub fn current(&self, v: f64, f: f64) -> Inverse {
        let (j, t) = locate(&self.velocities, v);
        let n = self.currents.len();
        let (i_min, i_max) = self.current_range();
        let (lo, hi) = (self.column(0, j, t), self.column(n - 1, j, t));
        let (d, m) = match reach(lo, hi, f, i_min, i_max) {
            Ok(dm) => dm,
            Err(sat) => return sat,
        };
        // d (F(I_k) - F(I_min)) increases with k: walk to the segment holding m.
        let mut below = 0.0;
        for k in 1..n {
            let above = d * (self.column(k, j, t) - lo);
            if m <= above {
                let w = if above > below { (m - below) / (above - below) } else { 0.0 };
                let (c0, c1) = (self.currents[k - 1], self.currents[k]);
                return Inverse::exact((c0 + w * (c1 - c0)).clamp(i_min, i_max));
            }
            below = above;
        }
        Inverse::exact(i_max)
    }
}

//! Whole-rig tests: physics against closed forms, lags, sensors, config. Each one can fail: the
//! tolerances are well inside what a wrong integrator, lag or sensor chain would produce.

mod alloc_count;
mod config;
mod dampers;
mod fast_models;
mod faults;
mod physics;
mod quarter_car;
mod sensors;
mod switching;

use hal::{Command, Rig};

use crate::{DamperConfig, Excitation, IdealDamperConfig, SensorsConfig, SimConfig, SimRig, Truth};

/// The test bed with the ideal damper at `zeta_max` (instant), ideal sensors and `exc`.
fn ideal_bed(zeta_max: f64, exc: Excitation) -> SimConfig {
    SimConfig {
        damper: DamperConfig::Ideal(IdealDamperConfig { zeta_max, ..IdealDamperConfig::default() }),
        sensors: SensorsConfig::ideal(),
        excitation: exc,
        ..SimConfig::default()
    }
}

/// Run `n` periods at constant `current`, calling `f` with the truth at each sampling instant.
fn run(rig: &mut SimRig, n: u64, current: f64, mut f: impl FnMut(&Truth)) {
    for _ in 0..n {
        rig.read().unwrap();
        f(&rig.truth());
        rig.write(&Command { current, shaker: None }).unwrap();
    }
}

/// Least-squares amplitude of the component at `w` rad/s (with a constant) of samples (t, y).
#[allow(clippy::needless_range_loop)] // textbook elimination reads best with indices
fn amplitude_at(w: f64, samples: &[(f64, f64)]) -> f64 {
    // Normal equations of y = a sin + b cos + c.
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for &(t, y) in samples {
        let b = [(w * t).sin(), (w * t).cos(), 1.0];
        for i in 0..3 {
            r[i] += b[i] * y;
            for j in 0..3 {
                m[i][j] += b[i] * b[j];
            }
        }
    }
    // Gaussian elimination, 3x3 (well conditioned over many cycles).
    for i in 0..3 {
        for k in i + 1..3 {
            let f = m[k][i] / m[i][i];
            for j in 0..3 {
                m[k][j] -= f * m[i][j];
            }
            r[k] -= f * r[i];
        }
    }
    let mut x = [0.0; 3];
    for i in (0..3).rev() {
        let s: f64 = (i + 1..3).map(|j| m[i][j] * x[j]).sum();
        x[i] = (r[i] - s) / m[i][i];
    }
    x[0].hypot(x[1])
}

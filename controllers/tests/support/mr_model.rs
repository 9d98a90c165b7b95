//! The MR damper model the damper-map tests and the `damper_maps` example generate their data from
//! (shared by `#[path]`; not part of the library).
//!
//! F = c0(I) v + Fy(I) tanh(v / v0) with c0(I) = 40 + 50 I N s/m, v0 = 1/150 m/s and
//! Fy(I) = 3 + 40 I_s tanh(I / I_s) N, I_s = 0.5 A: the project's reference MR damper (the sim rig's
//! default `mr` model, 40 + 50 I, 3 + 40 I, 150) with a mild field saturation added so that the force is
//! not affine in current (an affine model would make linear interpolation in current exact and flatter
//! the table). Chapter 2 of the thesis gives no coefficients of this form for its dampers. Currents
//! 0 to 0.4 A (the thesis's largest test current on this damper), velocities -0.5 to 0.5 m/s.

#![allow(dead_code)]

use controllers::ForceGrid;

/// Largest current, A.
pub const I_MAX: f64 = 0.4;
/// Largest velocity magnitude, m/s.
pub const V_MAX: f64 = 0.5;
const C0: f64 = 40.0;
const C1: f64 = 50.0;
const F0: f64 = 3.0;
const F1: f64 = 40.0;
const I_S: f64 = 0.5;
const GAIN: f64 = 150.0;

/// The force, N, at signed velocity `v` m/s and current `i` A.
pub fn force(v: f64, i: f64) -> f64 {
    (C0 + C1 * i) * v + (F0 + F1 * I_S * (i / I_S).tanh()) * (GAIN * v).tanh()
}

/// The yield force Fy(I), N.
pub fn yield_force(i: f64) -> f64 {
    F0 + F1 * I_S * (i / I_S).tanh()
}

/// d2F/dv2.
pub fn d2f_dv2(v: f64, i: f64) -> f64 {
    let t = (GAIN * v).tanh();
    (F0 + F1 * I_S * (i / I_S).tanh()) * GAIN * GAIN * (-2.0 * t * (1.0 - t * t))
}

/// d2F/dI2.
pub fn d2f_di2(v: f64, i: f64) -> f64 {
    let s = (i / I_S).tanh();
    F1 / I_S * (-2.0 * s * (1.0 - s * s)) * (GAIN * v).tanh()
}

/// The velocity axis: 0 and 30 points each side, uniform in asinh(v / 5 mm/s), so the cells are 0.9 mm/s
/// wide across tanh's knee and 90 mm/s wide at 0.5 m/s where the force is linear in velocity.
pub fn velocity_axis() -> Vec<f64> {
    let (vs, k) = (0.005, 30);
    let wmax = (V_MAX / vs).asinh();
    let pos: Vec<f64> = (1..=k).map(|n| vs * (wmax * n as f64 / k as f64).sinh()).collect();
    pos.iter().rev().map(|v| -v).chain([0.0]).chain(pos.iter().copied()).collect()
}

/// The data set: the model on `velocity_axis()` x 0, 0.05, ..., 0.4 A (61 x 9 = 549 triples).
pub fn grid() -> ForceGrid {
    let velocities_mps = velocity_axis();
    let currents_a: Vec<f64> = (0..=8).map(|k| k as f64 * 0.05).collect();
    let forces_n = currents_a.iter().map(|&i| velocities_mps.iter().map(|&v| force(v, i)).collect()).collect();
    ForceGrid { currents_a, velocities_mps, forces_n }
}

/// Held-out (velocity, current) points, seeded: half uniform in velocity over the range, half
/// log-uniform in |v| from 0.1 mm/s (the knee), random sign; current uniform in [0, I_MAX].
pub fn held_out(seed: u64, n: usize) -> Vec<(f64, f64)> {
    let mut s = seed;
    let mut unit = move || {
        // SplitMix64.
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|k| {
            let v = if k % 2 == 0 {
                V_MAX * (2.0 * unit() - 1.0)
            } else {
                let mag = 1e-4 * (V_MAX / 1e-4f64).powf(unit());
                if unit() < 0.5 {
                    -mag
                } else {
                    mag
                }
            };
            (v, I_MAX * unit())
        })
        .collect()
}

//! Offline, deterministic Levenberg-Marquardt training of the 2-40-1 network (what the thesis's Matlab
//! toolbox used). Allocates; never runs in the loop.
//!
//! Least squares on normalised targets, `sum r_n^2 + decay |theta|^2`, with the exact Jacobian of the
//! network; each iteration solves `(J'J + (mu + decay) I) delta = -(J'r + decay theta)` by Cholesky and
//! keeps the step only if the loss falls (mu / 10), else retries with mu * 10. The initial weights come
//! from a seeded SplitMix64, so the same data and config give the same weights bit for bit.

use serde::{Deserialize, Serialize};

use super::mlp::{MlpWeights, HIDDEN};
use crate::error::{check_positive, check_range};
use crate::rng::SplitMix64;
use crate::ParamError;

/// Parameters per hidden unit (two input weights, bias, output weight) and in all.
const PER: usize = 4;
const NP: usize = PER * HIDDEN + 1;

/// Trainer settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seed of the initial weights.
    pub seed: u64,
    /// Levenberg-Marquardt iterations (accepted or not), >= 1.
    pub iterations: usize,
    /// Weight decay on every parameter (>= 0): keeps the 161 parameters from fitting wiggles between
    /// the data points.
    pub weight_decay: f64,
    /// Initial damping mu (> 0).
    pub mu0: f64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig { seed: 2008, iterations: 400, weight_decay: 1e-7, mu0: 1e-2 }
    }
}

/// What training reached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainReport {
    /// RMS residual on the training data at the end, in output units.
    pub rms: f64,
    /// Largest absolute residual on the training data at the end, in output units.
    pub max_abs: f64,
    /// Iterations whose step was accepted.
    pub accepted: usize,
}

/// Train a 2-40-1 network on `(input 0, input 1, target)` samples.
pub fn train(samples: &[(f64, f64, f64)], cfg: &TrainConfig) -> Result<(MlpWeights, TrainReport), ParamError> {
    check_range("train.iterations", cfg.iterations as f64, 1.0, 1e7)?;
    check_range("train.weight_decay", cfg.weight_decay, 0.0, 1e6)?;
    check_positive("train.mu0", cfg.mu0)?;
    if samples.len() < 2 || samples.iter().any(|s| !(s.0.is_finite() && s.1.is_finite() && s.2.is_finite())) {
        return Err(ParamError::new("train.samples", samples.len(), "needs at least 2 samples, all finite"));
    }
    let span = |f: &dyn Fn(&(f64, f64, f64)) -> f64, name: &str| {
        let lo = samples.iter().map(f).fold(f64::INFINITY, f64::min);
        let hi = samples.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
        if hi > lo {
            Ok((lo, hi))
        } else {
            Err(ParamError::new(format!("train.samples.{name}"), lo, "must not be constant"))
        }
    };
    let (r0, r1, ro) = (span(&|s| s.0, "input0")?, span(&|s| s.1, "input1")?, span(&|s| s.2, "target")?);
    let norm = |x: f64, (lo, hi): (f64, f64)| 2.0 * (x - lo) / (hi - lo) - 1.0;
    let data: Vec<[f64; 3]> = samples.iter().map(|s| [norm(s.0, r0), norm(s.1, r1), norm(s.2, ro)]).collect();

    let mut rng = SplitMix64::new(cfg.seed);
    let mut theta = vec![0.0f64; NP];
    for k in 0..HIDDEN {
        theta[PER * k] = 2.0 * rng.normal();
        theta[PER * k + 1] = 2.0 * rng.normal();
        theta[PER * k + 2] = rng.range(-2.0, 2.0);
        theta[PER * k + 3] = rng.normal() / (HIDDEN as f64).sqrt();
    }

    let decay = cfg.weight_decay;
    let loss = |th: &[f64]| -> f64 {
        let fit: f64 = data.iter().map(|d| (net(th, d[0], d[1]) - d[2]).powi(2)).sum();
        fit + decay * th.iter().map(|x| x * x).sum::<f64>()
    };
    let mut jtj = vec![0.0f64; NP * NP];
    let mut a = vec![0.0f64; NP * NP];
    let mut g = vec![0.0f64; NP];
    let mut row = vec![0.0f64; NP];
    let mut step = vec![0.0f64; NP];
    let mut trial = vec![0.0f64; NP];
    let mut mu = cfg.mu0;
    let mut current = loss(&theta);
    let mut accepted = 0;
    for _ in 0..cfg.iterations {
        jtj.iter_mut().for_each(|x| *x = 0.0);
        g.iter_mut().for_each(|x| *x = 0.0);
        for d in &data {
            let r = jacobian_row(&theta, d[0], d[1], &mut row) - d[2];
            for p in 0..NP {
                let rp = row[p];
                g[p] += rp * r;
                let line = &mut jtj[p * NP..(p + 1) * NP];
                for q in p..NP {
                    line[q] += rp * row[q];
                }
            }
        }
        for p in 0..NP {
            g[p] += decay * theta[p];
        }
        let mut improved = false;
        while mu < 1e12 {
            for p in 0..NP {
                for q in p..NP {
                    a[p * NP + q] = jtj[p * NP + q];
                }
                a[p * NP + p] += mu + decay;
            }
            if cholesky_solve(&mut a, &g, &mut step) {
                for p in 0..NP {
                    trial[p] = theta[p] - step[p];
                }
                let l = loss(&trial);
                if l < current {
                    theta.copy_from_slice(&trial);
                    current = l;
                    mu = (mu / 10.0).max(1e-15);
                    improved = true;
                    accepted += 1;
                    break;
                }
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }

    let half = 0.5 * (ro.1 - ro.0);
    let (mut sq, mut max_abs) = (0.0f64, 0.0f64);
    for d in &data {
        let e = (net(&theta, d[0], d[1]) - d[2]) * half;
        sq += e * e;
        max_abs = max_abs.max(e.abs());
    }
    let weights = MlpWeights {
        in_min: [r0.0, r1.0],
        in_max: [r0.1, r1.1],
        out_range: [ro.0, ro.1],
        w_in: (0..HIDDEN).map(|k| [theta[PER * k], theta[PER * k + 1]]).collect(),
        b_in: (0..HIDDEN).map(|k| theta[PER * k + 2]).collect(),
        w_out: (0..HIDDEN).map(|k| theta[PER * k + 3]).collect(),
        b_out: theta[NP - 1],
    };
    Ok((weights, TrainReport { rms: (sq / data.len() as f64).sqrt(), max_abs, accepted }))
}

/// The network in normalised units.
fn net(th: &[f64], x0: f64, x1: f64) -> f64 {
    let mut y = th[NP - 1];
    for k in 0..HIDDEN {
        let p = &th[PER * k..PER * k + PER];
        y += p[3] * (p[0] * x0 + p[1] * x1 + p[2]).tanh();
    }
    y
}

/// The network's output and, into `row`, its gradient with respect to every parameter.
fn jacobian_row(th: &[f64], x0: f64, x1: f64, row: &mut [f64]) -> f64 {
    let mut y = th[NP - 1];
    for k in 0..HIDDEN {
        let p = &th[PER * k..PER * k + PER];
        let h = (p[0] * x0 + p[1] * x1 + p[2]).tanh();
        let dh = p[3] * (1.0 - h * h);
        row[PER * k] = dh * x0;
        row[PER * k + 1] = dh * x1;
        row[PER * k + 2] = dh;
        row[PER * k + 3] = h;
        y += p[3] * h;
    }
    row[NP - 1] = 1.0;
    y
}

/// Solve `A x = b` for symmetric positive definite `A` given by its upper triangle (row-major, `n x n`
/// with `n = b.len()`), in place (A is overwritten by its factor). False if A is not positive definite.
fn cholesky_solve(a: &mut [f64], b: &[f64], x: &mut [f64]) -> bool {
    let n = b.len();
    // A = U'U, U upper triangular, stored over A's upper triangle.
    for i in 0..n {
        for j in i..n {
            let mut s = a[i * n + j];
            for k in 0..i {
                s -= a[k * n + i] * a[k * n + j];
            }
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return false;
                }
                a[i * n + i] = s.sqrt();
            } else {
                a[i * n + j] = s / a[i * n + i];
            }
        }
    }
    // U'y = b, then U x = y.
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[k * n + i] * x[k];
        }
        x[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= a[i * n + k] * x[k];
        }
        x[i] = s / a[i * n + i];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_known_system() {
        // A = [[4, 2, 0], [2, 5, 1], [0, 1, 3]], x = [1, -1, 2] -> b = A x = [2, -1, 5].
        let mut a = vec![4.0, 2.0, 0.0, 0.0, 5.0, 1.0, 0.0, 0.0, 3.0];
        let mut x = [0.0; 3];
        assert!(cholesky_solve(&mut a, &[2.0, -1.0, 5.0], &mut x));
        for (got, want) in x.iter().zip([1.0, -1.0, 2.0]) {
            assert!((got - want).abs() < 1e-12, "{x:?}");
        }
        let mut not_pd = vec![1.0, 2.0, 0.0, 1.0];
        assert!(!cholesky_solve(&mut not_pd, &[1.0, 1.0], &mut [0.0; 2]));
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let mut rng = SplitMix64::new(3);
        let th: Vec<f64> = (0..NP).map(|_| rng.normal()).collect();
        let mut row = vec![0.0; NP];
        let (x0, x1) = (0.3, -0.7);
        let y = jacobian_row(&th, x0, x1, &mut row);
        assert_eq!(y, net(&th, x0, x1));
        for p in 0..NP {
            let mut t = th.clone();
            t[p] += 1e-6;
            let up = net(&t, x0, x1);
            t[p] -= 2e-6;
            let fd = (up - net(&t, x0, x1)) / 2e-6;
            assert!((fd - row[p]).abs() < 1e-7, "parameter {p}: {fd} vs {}", row[p]);
        }
    }

    #[test]
    fn training_is_deterministic_and_fits_a_smooth_surface() {
        let samples: Vec<(f64, f64, f64)> = (0..15)
            .flat_map(|a| (0..15).map(move |b| (a as f64 / 14.0, b as f64 / 14.0)))
            .map(|(a, b)| (a, b, (3.0 * a).sin() * b + a * a))
            .collect();
        let cfg = TrainConfig { iterations: 60, ..Default::default() };
        let (w1, r1) = train(&samples, &cfg).unwrap();
        let (w2, r2) = train(&samples, &cfg).unwrap();
        assert_eq!(w1, w2);
        assert_eq!(r1, r2);
        assert!(r1.rms < 1e-3 && r1.accepted > 10, "{r1:?}");
        assert!(train(&samples, &TrainConfig { seed: 7, ..cfg }).unwrap().0 != w1, "the seed matters");
        assert!(train(&samples[..1], &cfg).is_err());
        assert!(train(&samples, &TrainConfig { mu0: 0.0, ..cfg }).is_err());
    }
}

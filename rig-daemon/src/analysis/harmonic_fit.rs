//! Streaming least-squares fit of a mean plus harmonics 1..=7 of a known excitation frequency.
//!
//! Max-Max figures assume a periodic steady state; this fit says whether it is. Each signal y(t) is
//! fitted with y ~ c0 + sum_k (a_k cos k w t + b_k sin k w t), k = 1..=7. What the fit leaves over is the
//! non-synchronous part (sub-harmonics, beating, chaos). The normal equations are accumulated sample by
//! sample, so memory does not grow with the window; the residual energy follows from the accumulated
//! sums without a second pass.

use nalgebra::{SMatrix, SVector};

/// Number of harmonics fitted.
pub const HARMONICS: usize = 7;
const NB: usize = 1 + 2 * HARMONICS;

/// Result of fitting one signal.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Fit {
    /// Mean of the signal over the window.
    pub mean: f64,
    /// Amplitude of harmonics 1..=7 (index 0 is the first harmonic).
    pub amplitude: [f64; HARMONICS],
    /// Phase of harmonic k as in a cos(k w t) + b sin(k w t) = A sin(k w t + phase).
    pub phase: [f64; HARMONICS],
    /// RMS of what the fit does not explain.
    pub residual_rms: f64,
    /// Largest |y| seen in the window (Max-Max).
    pub max_abs: f64,
    /// Number of samples.
    pub n: usize,
}

/// Accumulates the normal equations for `S` signals sharing one time base.
#[derive(Debug, Clone)]
pub struct HarmonicFit<const S: usize> {
    omega: f64,
    ata: SMatrix<f64, NB, NB>,
    aty: [SVector<f64, NB>; S],
    yy: [f64; S],
    max_abs: [f64; S],
    n: usize,
}

impl<const S: usize> HarmonicFit<S> {
    /// A fit of harmonics of `freq_hz`.
    pub fn new(freq_hz: f64) -> Self {
        Self {
            omega: 2.0 * std::f64::consts::PI * freq_hz,
            ata: SMatrix::zeros(),
            aty: [SVector::zeros(); S],
            yy: [0.0; S],
            max_abs: [0.0; S],
            n: 0,
        }
    }

    /// Add one sample at time `t_s` (seconds on the excitation's clock).
    pub fn push(&mut self, t_s: f64, y: [f64; S]) {
        let mut phi = [0.0; NB];
        phi[0] = 1.0;
        let (s1, c1) = (self.omega * t_s).sin_cos();
        let (mut s, mut c) = (s1, c1);
        for k in 0..HARMONICS {
            phi[1 + 2 * k] = c;
            phi[2 + 2 * k] = s;
            // Angle addition instead of k more sin_cos calls.
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        // Upper triangle only; mirrored in solve().
        for i in 0..NB {
            let pi = phi[i];
            for j in i..NB {
                self.ata[(i, j)] += pi * phi[j];
            }
        }
        for (m, &v) in y.iter().enumerate() {
            for i in 0..NB {
                self.aty[m][i] += phi[i] * v;
            }
            self.yy[m] += v * v;
            self.max_abs[m] = self.max_abs[m].max(v.abs());
        }
        self.n += 1;
    }

    /// Samples accumulated so far.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True before the first sample.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Solve for every signal. Returns `None` with fewer samples than unknowns or a singular system.
    pub fn solve(&self) -> Option<[Fit; S]> {
        if self.n < 4 * NB {
            return None;
        }
        let mut a = self.ata;
        for i in 0..NB {
            for j in 0..i {
                a[(i, j)] = a[(j, i)];
            }
        }
        let chol = a.cholesky()?;
        let mut out = [Fit::default(); S];
        for m in 0..S {
            let theta = chol.solve(&self.aty[m]);
            // Residual energy: y'y - 2 theta'A'y + theta'A'A theta = y'y - theta'A'y at the optimum.
            let explained = theta.dot(&self.aty[m]);
            let res = (self.yy[m] - explained).max(0.0) / self.n as f64;
            let f = &mut out[m];
            f.mean = theta[0];
            for k in 0..HARMONICS {
                let (a, b) = (theta[1 + 2 * k], theta[2 + 2 * k]);
                f.amplitude[k] = a.hypot(b);
                f.phase[k] = a.atan2(b);
            }
            f.residual_rms = res.sqrt();
            f.max_abs = self.max_abs[m];
            f.n = self.n;
        }
        Some(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_mean_harmonics_and_residual() {
        let f = 7.3;
        let w = 2.0 * std::f64::consts::PI * f;
        let mut fit = HarmonicFit::<1>::new(f);
        let fs = 2000.0;
        let mut max: f64 = 0.0;
        // A sub-harmonic at f/2 is not in the basis: it must show up as residual.
        for i in 0..(fs as usize * 4) {
            let t = i as f64 / fs;
            let y = 0.3 + 2.0 * (w * t + 0.4).sin() + 0.5 * (3.0 * w * t).cos() + 0.2 * (0.5 * w * t).sin();
            max = max.max(y.abs());
            fit.push(t, [y]);
        }
        let [r] = fit.solve().unwrap();
        assert!((r.mean - 0.3).abs() < 0.01, "{r:?}");
        assert!((r.amplitude[0] - 2.0).abs() < 0.01, "{r:?}");
        assert!((r.phase[0] - 0.4).abs() < 0.01, "{r:?}");
        assert!((r.amplitude[2] - 0.5).abs() < 0.01, "{r:?}");
        assert!(r.amplitude[1] < 0.01 && r.amplitude[4] < 0.01, "{r:?}");
        // 0.2 sin -> rms 0.1414, less what the basis absorbs of a non-orthogonal window.
        assert!((r.residual_rms - 0.2 / 2f64.sqrt()).abs() < 0.02, "{r:?}");
        assert_eq!(r.max_abs, max);
    }

    #[test]
    fn too_few_samples() {
        let mut fit = HarmonicFit::<2>::new(5.0);
        fit.push(0.0, [1.0, 2.0]);
        assert!(fit.solve().is_none());
    }
}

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
    /// Uniform sampling: (theta0, delta) of theta_k = theta0 + k delta, and the running phasor.
    uniform: Option<Uniform>,
    ata: SMatrix<f64, NB, NB>,
    aty: [SVector<f64, NB>; S],
    yy: [f64; S],
    max_abs: [f64; S],
    n: usize,
}

#[derive(Debug, Clone, Copy)]
struct Uniform {
    theta0: f64,
    delta: f64,
    /// e^{i theta_k} for the next sample.
    re: f64,
    im: f64,
    /// e^{i delta}.
    step_re: f64,
    step_im: f64,
}

/// Re-anchor the running phasor with an exact sin_cos this often, so rounding never accumulates.
const REANCHOR: usize = 1024;

impl<const S: usize> HarmonicFit<S> {
    /// A fit of harmonics of `freq_hz` for samples at arbitrary times ([`HarmonicFit::push`]).
    pub fn new(freq_hz: f64) -> Self {
        Self {
            omega: 2.0 * std::f64::consts::PI * freq_hz,
            uniform: None,
            ata: SMatrix::zeros(),
            aty: [SVector::zeros(); S],
            yy: [0.0; S],
            max_abs: [0.0; S],
            n: 0,
        }
    }

    /// A fit for samples at t0_s + k dt_s, k = 0, 1, ..., added with [`HarmonicFit::push_next`].
    pub fn uniform(freq_hz: f64, t0_s: f64, dt_s: f64) -> Self {
        let mut f = Self::new(freq_hz);
        let (theta0, delta) = (f.omega * t0_s, f.omega * dt_s);
        let (im, re) = theta0.sin_cos();
        let (step_im, step_re) = delta.sin_cos();
        f.uniform = Some(Uniform { theta0, delta, re, im, step_re, step_im });
        f
    }

    /// Add the next uniformly spaced sample (only for fits made with [`HarmonicFit::uniform`]; ignored
    /// otherwise).
    #[inline]
    pub fn push_next(&mut self, y: [f64; S]) {
        let Some(u) = self.uniform.as_mut() else { return };
        let (s1, c1) = (u.im, u.re);
        let (mut s, mut c) = (s1, c1);
        for (m, &v) in y.iter().enumerate() {
            self.aty[m][0] += v;
            self.yy[m] += v * v;
            self.max_abs[m] = self.max_abs[m].max(v.abs());
        }
        for k in 0..HARMONICS {
            for (m, &v) in y.iter().enumerate() {
                self.aty[m][1 + 2 * k] += c * v;
                self.aty[m][2 + 2 * k] += s * v;
            }
            (s, c) = (s * c1 + c * s1, c * c1 - s * s1);
        }
        self.n += 1;
        if self.n.is_multiple_of(REANCHOR) {
            let (im, re) = (u.theta0 + self.n as f64 * u.delta).sin_cos();
            (u.re, u.im) = (re, im);
        } else {
            (u.re, u.im) = (u.re * u.step_re - u.im * u.step_im, u.re * u.step_im + u.im * u.step_re);
        }
    }

    /// Gram matrix of a uniform fit in closed form: products of harmonics reduce to sums of cos and sin
    /// of m theta_k (m = 0..=14), each a geometric series.
    fn uniform_gram(&self, u: &Uniform) -> SMatrix<f64, NB, NB> {
        let n = self.n as f64;
        // sums[m] = sum_k e^{i m theta_k} as (re, im).
        let mut sums = [(0.0, 0.0); 2 * HARMONICS + 1];
        for (m, slot) in sums.iter_mut().enumerate() {
            let m = m as f64;
            let (si, co) = (m * u.theta0).sin_cos();
            let half = 0.5 * m * u.delta;
            let den = half.sin();
            // sum_{k<N} e^{i m delta k} = e^{i m delta (N-1)/2} sin(N m delta/2) / sin(m delta/2)
            let (mag, ph) = if den.abs() < 1e-12 { (n, 0.0) } else { ((n * half).sin() / den, half * (n - 1.0)) };
            let (ps, pc) = ph.sin_cos();
            *slot = (mag * (co * pc - si * ps), mag * (co * ps + si * pc));
        }
        let c = |m: i64| sums[m.unsigned_abs() as usize].0;
        let s = |m: i64| m.signum() as f64 * sums[m.unsigned_abs() as usize].1;
        // Basis index -> (harmonic a, is_sin); index 0 is the constant (a = 0, cos).
        let kind = |i: usize| -> (i64, bool) {
            if i == 0 {
                (0, false)
            } else {
                (((i - 1) / 2 + 1) as i64, (i - 1) % 2 == 1)
            }
        };
        let mut g = SMatrix::<f64, NB, NB>::zeros();
        for i in 0..NB {
            for j in i..NB {
                let ((a, sa), (b, sb)) = (kind(i), kind(j));
                let v = match (sa, sb) {
                    (false, false) => 0.5 * (c(a - b) + c(a + b)),
                    (true, true) => 0.5 * (c(a - b) - c(a + b)),
                    (false, true) => 0.5 * (s(a + b) + s(b - a)),
                    (true, false) => 0.5 * (s(a + b) + s(a - b)),
                };
                g[(i, j)] = v;
                g[(j, i)] = v;
            }
        }
        g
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
        for (i, &pi) in phi.iter().enumerate() {
            for (j, &pj) in phi.iter().enumerate().skip(i) {
                self.ata[(i, j)] += pi * pj;
            }
        }
        for (m, &v) in y.iter().enumerate() {
            for (acc, &p) in self.aty[m].iter_mut().zip(phi.iter()) {
                *acc += p * v;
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
        let a = match &self.uniform {
            Some(u) => self.uniform_gram(u),
            None => {
                let mut a = self.ata;
                for i in 0..NB {
                    for j in 0..i {
                        a[(i, j)] = a[(j, i)];
                    }
                }
                a
            }
        };
        let chol = a.cholesky()?;
        let mut out = [Fit::default(); S];
        for (m, f) in out.iter_mut().enumerate() {
            let theta = chol.solve(&self.aty[m]);
            // Residual energy: y'y - 2 theta'A'y + theta'A'A theta = y'y - theta'A'y at the optimum.
            let explained = theta.dot(&self.aty[m]);
            let res = (self.yy[m] - explained).max(0.0) / self.n as f64;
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
    fn uniform_fast_path_equals_general_fit() {
        let f = 11.37;
        let w = 2.0 * std::f64::consts::PI * f;
        let (t0, dt) = (3.25, 5e-4);
        let mut slow = HarmonicFit::<2>::new(f);
        let mut fast = HarmonicFit::<2>::uniform(f, t0, dt);
        for k in 0..9000 {
            let t = t0 + k as f64 * dt;
            let y = [
                0.1 + (w * t).sin() + 0.3 * (5.0 * w * t + 1.0).cos() + 0.05 * (1.3 * w * t).sin(),
                -(2.0 * w * t).cos(),
            ];
            slow.push(t, y);
            fast.push_next(y);
        }
        let (a, b) = (slow.solve().unwrap(), fast.solve().unwrap());
        for m in 0..2 {
            assert!((a[m].mean - b[m].mean).abs() < 1e-9);
            for k in 0..HARMONICS {
                assert!((a[m].amplitude[k] - b[m].amplitude[k]).abs() < 1e-9, "signal {m} harmonic {}", k + 1);
            }
            assert!(
                (a[m].residual_rms - b[m].residual_rms).abs() < 1e-6,
                "{} vs {}",
                a[m].residual_rms,
                b[m].residual_rms
            );
            assert_eq!(a[m].max_abs, b[m].max_abs);
        }
        assert!((b[0].amplitude[4] - 0.3).abs() < 1e-3 && (b[1].amplitude[1] - 1.0).abs() < 1e-3);
    }

    #[test]
    fn too_few_samples() {
        let mut fit = HarmonicFit::<2>::new(5.0);
        fit.push(0.0, [1.0, 2.0]);
        assert!(fit.solve().is_none());
    }
}

//! Discrete filters that take the real sample interval.
//!
//! Every filter here is advanced with the measured `dt` between two samples, so a missed cycle (a doubled
//! dt) is integrated correctly instead of being treated as one nominal step. Discretisation coefficients are
//! cached and recomputed only when `dt` differs from the cached one by more than [`DT_REL_TOL`] (relative):
//! at a steady 2 kHz the hot path is a handful of multiply-adds, and the output stays bit-deterministic for
//! identical inputs.
//!
//! Common rules:
//! - The first sample primes the filter to its steady state for a constant input equal to that sample, so a
//!   large static offset does not ring through it.
//! - A non-finite input or an unusable `dt` (zero, negative, NaN, infinite) leaves the state untouched and
//!   returns the previous output: such a sample is treated as if it had not arrived.
//! - A `dt` so long that the cutoff would reach 0.45 of the sampling rate is discretised as if it were at
//!   that limit (see [`MAX_WARP_FRACTION`]): the filter stays stable; what it outputs across such a gap is
//!   a best effort, and a caller that cares (the estimator) re-settles after long gaps anyway.
//!
//! Nothing here allocates after construction.

use core::f64::consts::{PI, SQRT_2};

use crate::error::check_positive;
use crate::ParamError;

/// Relative change of `dt` above which discretisation coefficients are recomputed.
pub const DT_REL_TOL: f64 = 1e-6;

/// Largest `fc * dt` a filter is discretised for (0.5 is the Nyquist limit, where the bilinear prewarp
/// `tan(pi fc dt)` diverges). A longer step is discretised as if `fc * dt` were this value.
pub const MAX_WARP_FRACTION: f64 = 0.45;

/// True when `dt` can advance a filter.
#[inline]
fn usable_dt(dt: f64) -> bool {
    dt.is_finite() && dt > 0.0
}

/// True when coefficients cached for `cached` (0 = none yet) must be recomputed for `dt`.
#[inline]
fn dt_changed(cached: f64, dt: f64) -> bool {
    cached <= 0.0 || (dt - cached).abs() > DT_REL_TOL * cached
}

/// Prewarped bilinear frequency `K = tan(pi fc dt)`, clamped below the Nyquist singularity.
#[inline]
fn prewarp(fc_hz: f64, dt: f64) -> f64 {
    (PI * (fc_hz * dt).min(MAX_WARP_FRACTION)).tan()
}

/// Minimal complex arithmetic for frequency responses (no dependency for four operations).
#[derive(Debug, Clone, Copy)]
struct Cx {
    re: f64,
    im: f64,
}

impl Cx {
    fn new(re: f64, im: f64) -> Self {
        Self { re, im }
    }
    fn add(self, o: Cx) -> Cx {
        Cx::new(self.re + o.re, self.im + o.im)
    }
    fn mul(self, o: Cx) -> Cx {
        Cx::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
    fn scale(self, k: f64) -> Cx {
        Cx::new(self.re * k, self.im * k)
    }
    fn div(self, o: Cx) -> Cx {
        let d = o.re * o.re + o.im * o.im;
        Cx::new((self.re * o.re + self.im * o.im) / d, (self.im * o.re - self.re * o.im) / d)
    }
    /// (gain, phase in rad).
    fn polar(self) -> (f64, f64) {
        (self.re.hypot(self.im), self.im.atan2(self.re))
    }
}

/// Which second-order section a [`Biquad`] realises. All share the Butterworth denominator
/// `s^2 + sqrt(2) wc s + wc^2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BiquadKind {
    /// `wc^2 / D(s)`: second-order Butterworth low-pass, unit DC gain.
    LowPass,
    /// `s^2 / D(s)`: second-order Butterworth high-pass, unit gain at high frequency.
    HighPass,
    /// `s / D(s)` = an integrator followed by the Butterworth high-pass. Integrates (acceleration to
    /// velocity) above the cutoff while a constant input (sensor bias) gives zero output in steady state.
    HighPassIntegrator,
}

/// Second-order section discretised by the bilinear transform with the cutoff prewarped (the digital
/// response matches the analog one exactly at `fc`), coefficients cached per `dt`.
///
/// Realised as the trapezoidal-rule update of the continuous state-space form
/// `q1' = q2, q2' = u - wc^2 q1 - sqrt(2) wc q2` (step `h = 2 tan(pi fc dt) / wc`, which is the prewarped
/// bilinear transform), with outputs `wc^2 q1` (low-pass), `q2` (high-pass integrator) and `q2'`
/// (high-pass). Its transfer function is exactly the prewarped bilinear biquad, but unlike a direct-form
/// biquad its state does not depend on the sample spacing: after a missed cycle the longer step is simply
/// integrated (input taken linear between the two samples) instead of mixing samples of different spacing.
#[derive(Debug, Clone)]
pub struct Biquad {
    kind: BiquadKind,
    fc_hz: f64,
    wc: f64,
    /// dt the coefficients are for; 0 = none computed yet.
    dt: f64,
    m11: f64,
    m12: f64,
    m21: f64,
    m22: f64,
    n1: f64,
    n2: f64,
    q1: f64,
    q2: f64,
    u1: f64,
    y: f64,
    primed: bool,
}

/// Discrete transfer-function coefficients `(b0, b1, b2, a1, a2)` (`a0` = 1) of the prewarped bilinear
/// biquad; used for the exact frequency response.
fn biquad_coefficients(kind: BiquadKind, fc_hz: f64, dt: f64) -> (f64, f64, f64, f64, f64) {
    let k = prewarp(fc_hz, dt);
    let k2 = k * k;
    let a0 = 1.0 + SQRT_2 * k + k2;
    let a1 = 2.0 * (k2 - 1.0) / a0;
    let a2 = (1.0 - SQRT_2 * k + k2) / a0;
    match kind {
        BiquadKind::LowPass => {
            let b0 = k2 / a0;
            (b0, 2.0 * b0, b0, a1, a2)
        }
        BiquadKind::HighPass => {
            let b0 = 1.0 / a0;
            (b0, -2.0 * b0, b0, a1, a2)
        }
        BiquadKind::HighPassIntegrator => {
            // s -> c (1 - z^-1) / (1 + z^-1) with c = wc / K; the numerator s becomes (1 - z^-2) / c.
            let wc = 2.0 * PI * fc_hz;
            let b0 = (k / wc) / a0;
            (b0, 0.0, -b0, a1, a2)
        }
    }
}

impl Biquad {
    /// A section of `kind` with cutoff `cutoff_hz` (> 0, finite).
    pub fn new(kind: BiquadKind, cutoff_hz: f64) -> Result<Self, ParamError> {
        check_positive("cutoff_hz", cutoff_hz)?;
        Ok(Self {
            kind,
            fc_hz: cutoff_hz,
            wc: 2.0 * PI * cutoff_hz,
            dt: 0.0,
            m11: 0.0,
            m12: 0.0,
            m21: 0.0,
            m22: 0.0,
            n1: 0.0,
            n2: 0.0,
            q1: 0.0,
            q2: 0.0,
            u1: 0.0,
            y: 0.0,
            primed: false,
        })
    }

    /// Second-order Butterworth low-pass at `cutoff_hz`.
    pub fn low_pass(cutoff_hz: f64) -> Result<Self, ParamError> {
        Self::new(BiquadKind::LowPass, cutoff_hz)
    }

    /// Second-order Butterworth high-pass at `cutoff_hz`.
    pub fn high_pass(cutoff_hz: f64) -> Result<Self, ParamError> {
        Self::new(BiquadKind::HighPass, cutoff_hz)
    }

    /// Integrator followed by a second-order Butterworth high-pass at `cutoff_hz` (see
    /// [`BiquadKind::HighPassIntegrator`]).
    pub fn high_pass_integrator(cutoff_hz: f64) -> Result<Self, ParamError> {
        Self::new(BiquadKind::HighPassIntegrator, cutoff_hz)
    }

    /// The section's kind.
    pub fn kind(&self) -> BiquadKind {
        self.kind
    }

    /// Cutoff, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.fc_hz
    }

    /// The last output (0 before the first sample).
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Forget the signal: the next sample primes the filter again.
    pub fn reset(&mut self) {
        self.primed = false;
        self.q1 = 0.0;
        self.q2 = 0.0;
        self.u1 = 0.0;
        self.y = 0.0;
    }

    fn output_of(&self, u: f64) -> f64 {
        match self.kind {
            BiquadKind::LowPass => self.wc * self.wc * self.q1,
            BiquadKind::HighPassIntegrator => self.q2,
            BiquadKind::HighPass => u - self.wc * self.wc * self.q1 - SQRT_2 * self.wc * self.q2,
        }
    }

    /// Advance by one sample `x` taken `dt_s` seconds after the previous one; returns the output.
    /// The first sample primes the state (its `dt_s` is ignored).
    pub fn update(&mut self, x: f64, dt_s: f64) -> f64 {
        if !x.is_finite() {
            return self.y;
        }
        if !self.primed {
            // Steady state for a constant input x: no ringing from a static offset.
            self.q1 = x / (self.wc * self.wc);
            self.q2 = 0.0;
            self.u1 = x;
            self.primed = true;
            self.y = self.output_of(x);
            return self.y;
        }
        if !usable_dt(dt_s) {
            return self.y;
        }
        if dt_changed(self.dt, dt_s) {
            // Trapezoidal step g = h / 2 = K / wc: M = (I - gA)^-1 (I + gA), N = (I - gA)^-1 B g.
            let g = prewarp(self.fc_hz, dt_s) / self.wc;
            let (w, z2) = (self.wc, SQRT_2 * self.wc); // z2 = 2 zeta wc
            let d = 1.0 + z2 * g + g * g * w * w;
            self.m11 = (1.0 + z2 * g - g * g * w * w) / d;
            self.m12 = 2.0 * g / d;
            self.m21 = -2.0 * g * w * w / d;
            self.m22 = (1.0 - z2 * g - g * g * w * w) / d;
            self.n1 = g * g / d;
            self.n2 = g / d;
            self.dt = dt_s;
        }
        let us = self.u1 + x;
        let q1 = self.m11 * self.q1 + self.m12 * self.q2 + self.n1 * us;
        let q2 = self.m21 * self.q1 + self.m22 * self.q2 + self.n2 * us;
        self.q1 = q1;
        self.q2 = q2;
        self.u1 = x;
        self.y = self.output_of(x);
        self.y
    }

    /// Exact steady-state response of the discrete filter to a sine of `f_hz` sampled every `dt_s`:
    /// (gain, phase in rad, positive = lead).
    pub fn discrete_response(&self, f_hz: f64, dt_s: f64) -> (f64, f64) {
        let (b0, b1, b2, a1, a2) = biquad_coefficients(self.kind, self.fc_hz, dt_s);
        let w = 2.0 * PI * f_hz * dt_s;
        let z1 = Cx::new(w.cos(), -w.sin()); // z^-1
        let z2 = z1.mul(z1);
        let num = Cx::new(b0, 0.0).add(z1.scale(b1)).add(z2.scale(b2));
        let den = Cx::new(1.0, 0.0).add(z1.scale(a1)).add(z2.scale(a2));
        num.div(den).polar()
    }

    /// Response of the continuous prototype at `f_hz`: (gain, phase in rad, positive = lead).
    pub fn analog_response(&self, f_hz: f64) -> (f64, f64) {
        let wc = self.wc;
        let s = Cx::new(0.0, 2.0 * PI * f_hz);
        let den = s.mul(s).add(s.scale(SQRT_2 * wc)).add(Cx::new(wc * wc, 0.0));
        let num = match self.kind {
            BiquadKind::LowPass => Cx::new(wc * wc, 0.0),
            BiquadKind::HighPass => s.mul(s),
            BiquadKind::HighPassIntegrator => s,
        };
        num.div(den).polar()
    }
}

/// First-order low-pass `1 / (1 + s / wc)`, discretised **exactly** for an input held at the new sample's
/// value over each step (step invariance): `y += (1 - exp(-wc dt)) (x - y)`. Exact for any `dt`, so no
/// clamping is needed. Using the newest sample leads the sampled analog response by half a sample
/// (`180 f dt` degrees: 0.9 deg at 10 Hz and 2 kHz) instead of lagging it by half a sample.
#[derive(Debug, Clone)]
pub struct LowPass1 {
    fc_hz: f64,
    dt: f64,
    alpha: f64,
    y: f64,
    primed: bool,
}

impl LowPass1 {
    /// A low-pass with cutoff `cutoff_hz` (> 0, finite).
    pub fn new(cutoff_hz: f64) -> Result<Self, ParamError> {
        check_positive("cutoff_hz", cutoff_hz)?;
        Ok(Self { fc_hz: cutoff_hz, dt: 0.0, alpha: 0.0, y: 0.0, primed: false })
    }

    /// Cutoff, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.fc_hz
    }

    /// The last output.
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Forget the signal: the next sample primes the filter again.
    pub fn reset(&mut self) {
        self.primed = false;
        self.y = 0.0;
    }

    /// Advance by one sample `x` taken `dt_s` after the previous one. The first sample primes the output
    /// to `x`.
    pub fn update(&mut self, x: f64, dt_s: f64) -> f64 {
        if !x.is_finite() {
            return self.y;
        }
        if !self.primed {
            self.y = x;
            self.primed = true;
            return x;
        }
        if !usable_dt(dt_s) {
            return self.y;
        }
        if dt_changed(self.dt, dt_s) {
            // -expm1 keeps precision when wc dt is tiny.
            self.alpha = -(-2.0 * PI * self.fc_hz * dt_s).exp_m1();
            self.dt = dt_s;
        }
        self.y += self.alpha * (x - self.y);
        self.y
    }
}

/// First-order high-pass `s / (s + wc)`, discretised by the **bilinear** transform with the cutoff
/// prewarped (exact response at `fc`), realised like [`Biquad`] as a trapezoidal state update
/// (`q' = u - wc q`, output `u - wc q`) so that a change of `dt` is integrated consistently.
#[derive(Debug, Clone)]
pub struct HighPass1 {
    fc_hz: f64,
    wc: f64,
    dt: f64,
    m: f64,
    n: f64,
    q: f64,
    u1: f64,
    y: f64,
    primed: bool,
}

impl HighPass1 {
    /// A high-pass with cutoff `cutoff_hz` (> 0, finite).
    pub fn new(cutoff_hz: f64) -> Result<Self, ParamError> {
        check_positive("cutoff_hz", cutoff_hz)?;
        Ok(Self {
            fc_hz: cutoff_hz,
            wc: 2.0 * PI * cutoff_hz,
            dt: 0.0,
            m: 0.0,
            n: 0.0,
            q: 0.0,
            u1: 0.0,
            y: 0.0,
            primed: false,
        })
    }

    /// Cutoff, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.fc_hz
    }

    /// The last output.
    pub fn output(&self) -> f64 {
        self.y
    }

    /// Forget the signal: the next sample primes the filter again.
    pub fn reset(&mut self) {
        self.primed = false;
        self.q = 0.0;
        self.u1 = 0.0;
        self.y = 0.0;
    }

    /// Advance by one sample `x` taken `dt_s` after the previous one. The first sample primes the
    /// filter (output 0: steady state for a constant input).
    pub fn update(&mut self, x: f64, dt_s: f64) -> f64 {
        if !x.is_finite() {
            return self.y;
        }
        if !self.primed {
            self.q = x / self.wc;
            self.u1 = x;
            self.y = 0.0;
            self.primed = true;
            return 0.0;
        }
        if !usable_dt(dt_s) {
            return self.y;
        }
        if dt_changed(self.dt, dt_s) {
            let k = prewarp(self.fc_hz, dt_s); // = wc g
            self.m = (1.0 - k) / (1.0 + k);
            self.n = (k / self.wc) / (1.0 + k);
            self.dt = dt_s;
        }
        self.q = self.m * self.q + self.n * (self.u1 + x);
        self.u1 = x;
        self.y = x - self.wc * self.q;
        self.y
    }

    /// Exact steady-state response of the discrete filter at `f_hz` sampled every `dt_s`:
    /// (gain, phase in rad, positive = lead).
    pub fn discrete_response(&self, f_hz: f64, dt_s: f64) -> (f64, f64) {
        let k = prewarp(self.fc_hz, dt_s);
        let (b0, a1) = (1.0 / (1.0 + k), (k - 1.0) / (k + 1.0));
        let w = 2.0 * PI * f_hz * dt_s;
        let z1 = Cx::new(w.cos(), -w.sin());
        let num = Cx::new(1.0, 0.0).add(z1.scale(-1.0)).scale(b0);
        let den = Cx::new(1.0, 0.0).add(z1.scale(a1));
        num.div(den).polar()
    }

    /// Response of the continuous prototype at `f_hz`: (gain, phase in rad).
    pub fn analog_response(&self, f_hz: f64) -> (f64, f64) {
        let s = Cx::new(0.0, f_hz / self.fc_hz);
        s.div(s.add(Cx::new(1.0, 0.0))).polar()
    }
}

/// Trapezoidal (prewarped bilinear) step of a 2x2 linear system `q' = A q + B u`, with `g = h / 2`:
/// returns `(M, N)` such that `q_n = M q_{n-1} + N (u_{n-1} + u_n)`.
fn trapezoid2(a: [[f64; 2]; 2], b: [f64; 2], g: f64) -> ([[f64; 2]; 2], [f64; 2]) {
    // P = I - gA, Q = I + gA, M = P^-1 Q, N = P^-1 B g.
    let (p11, p12, p21, p22) = (1.0 - g * a[0][0], -g * a[0][1], -g * a[1][0], 1.0 - g * a[1][1]);
    let det = p11 * p22 - p12 * p21;
    let (i11, i12, i21, i22) = (p22 / det, -p12 / det, -p21 / det, p11 / det);
    let (q11, q12, q21, q22) = (1.0 + g * a[0][0], g * a[0][1], g * a[1][0], 1.0 + g * a[1][1]);
    let m = [[i11 * q11 + i12 * q21, i11 * q12 + i12 * q22], [i21 * q11 + i22 * q21, i21 * q12 + i22 * q22]];
    let n = [g * (i11 * b[0] + i12 * b[1]), g * (i21 * b[0] + i22 * b[1])];
    (m, n)
}

/// How a [`MeanTracker`] estimates the mean it removes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeanTrackerKind {
    /// Type-2 loop (`e = x - m`, `m' = r + sqrt(2) wc e`, `r' = wc^2 e`): the output `e` is exactly the
    /// second-order Butterworth high-pass. Its mean estimate rolls off only as `sqrt(2) wc / w`, and that
    /// ripple is the high-pass's phase lead (+3.2 deg at 5 Hz for 0.2 Hz).
    ButterworthHighPass,
    /// The mean is the second-order Butterworth **low-pass** of the input (`m' = r`,
    /// `r' = wc^2 (x - m) - sqrt(2) wc r`) and the output is `x - m`. The ripple rolls off as `(wc / w)^2`,
    /// so the phase error is only `sqrt(2) (wc / w)^3` (0.005 deg at 5 Hz for 0.2 Hz) and the gain error
    /// `(wc / w)^2`; the price is a +1.8 dB bump at `fc` and a lag behind a ramping mean (type 1).
    LowPassMean,
}

/// Removes the mean of a signal, with physical states: the estimated mean `m` and its rate `r`.
/// Discretised like [`Biquad`] (prewarped bilinear, trapezoidal, dt-consistent).
///
/// Why physical states: a caller that knows the mean (the estimator, from its settle window) can set it
/// with [`MeanTracker::set_state`] and skip the long start-up transient of a low cutoff.
#[derive(Debug, Clone)]
pub struct MeanTracker {
    kind: MeanTrackerKind,
    fc_hz: f64,
    wc: f64,
    dt: f64,
    m: [[f64; 2]; 2],
    n: [f64; 2],
    mean: f64,
    rate: f64,
    u1: f64,
    primed: bool,
}

impl MeanTracker {
    /// A tracker of `kind` with cutoff `cutoff_hz` (> 0, finite).
    pub fn new(kind: MeanTrackerKind, cutoff_hz: f64) -> Result<Self, ParamError> {
        check_positive("cutoff_hz", cutoff_hz)?;
        Ok(Self {
            kind,
            fc_hz: cutoff_hz,
            wc: 2.0 * PI * cutoff_hz,
            dt: 0.0,
            m: [[0.0; 2]; 2],
            n: [0.0; 2],
            mean: 0.0,
            rate: 0.0,
            u1: 0.0,
            primed: false,
        })
    }

    /// The tracker's kind.
    pub fn kind(&self) -> MeanTrackerKind {
        self.kind
    }

    /// Cutoff, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.fc_hz
    }

    /// The tracked mean (the low-frequency part removed from the input).
    pub fn mean(&self) -> f64 {
        self.mean
    }

    /// The last output: last input minus the tracked mean.
    pub fn output(&self) -> f64 {
        self.u1 - self.mean
    }

    /// Forget the signal: the next sample primes the tracker (mean = that sample, rate 0).
    pub fn reset(&mut self) {
        self.primed = false;
        self.mean = 0.0;
        self.rate = 0.0;
        self.u1 = 0.0;
    }

    /// Set the tracked mean and its rate (per second), keeping the last input; ignored if not finite.
    pub fn set_state(&mut self, mean: f64, rate: f64) {
        if mean.is_finite() && rate.is_finite() {
            self.mean = mean;
            self.rate = rate;
        }
    }

    /// Advance by one sample `x` taken `dt_s` after the previous one; returns `x - mean`.
    pub fn update(&mut self, x: f64, dt_s: f64) -> f64 {
        if !x.is_finite() {
            return self.output();
        }
        if !self.primed {
            self.mean = x;
            self.rate = 0.0;
            self.u1 = x;
            self.primed = true;
            return 0.0;
        }
        if !usable_dt(dt_s) {
            return self.output();
        }
        if dt_changed(self.dt, dt_s) {
            let (k1, k2) = (SQRT_2 * self.wc, self.wc * self.wc);
            let g = prewarp(self.fc_hz, dt_s) / self.wc;
            (self.m, self.n) = match self.kind {
                MeanTrackerKind::ButterworthHighPass => trapezoid2([[-k1, 1.0], [-k2, 0.0]], [k1, k2], g),
                MeanTrackerKind::LowPassMean => trapezoid2([[0.0, 1.0], [-k2, -k1]], [0.0, k2], g),
            };
            self.dt = dt_s;
        }
        let us = self.u1 + x;
        let mean = self.m[0][0] * self.mean + self.m[0][1] * self.rate + self.n[0] * us;
        let rate = self.m[1][0] * self.mean + self.m[1][1] * self.rate + self.n[1] * us;
        self.mean = mean;
        self.rate = rate;
        self.u1 = x;
        x - mean
    }
}

/// Integrator followed by a second-order Butterworth high-pass, realised with physical states: the
/// integrated value `v` (velocity, for an acceleration input) and the input bias `beta` it has learnt
/// (`v' = u - beta - sqrt(2) wc v`, `beta' = wc^2 v`). Transfer function `u -> v` is exactly
/// `s / (s^2 + sqrt(2) wc s + wc^2)` ([`BiquadKind::HighPassIntegrator`]), discretised the same way.
///
/// A constant input bias ends up in `beta` and gives no output in steady state; a caller that knows the
/// initial velocity and bias sets them with [`DriftFreeIntegrator::set_state`].
#[derive(Debug, Clone)]
pub struct DriftFreeIntegrator {
    fc_hz: f64,
    wc: f64,
    dt: f64,
    m: [[f64; 2]; 2],
    n: [f64; 2],
    v: f64,
    beta: f64,
    u1: f64,
    primed: bool,
}

impl DriftFreeIntegrator {
    /// An integrator with high-pass cutoff `cutoff_hz` (> 0, finite).
    pub fn new(cutoff_hz: f64) -> Result<Self, ParamError> {
        check_positive("cutoff_hz", cutoff_hz)?;
        Ok(Self {
            fc_hz: cutoff_hz,
            wc: 2.0 * PI * cutoff_hz,
            dt: 0.0,
            m: [[0.0; 2]; 2],
            n: [0.0; 2],
            v: 0.0,
            beta: 0.0,
            u1: 0.0,
            primed: false,
        })
    }

    /// Cutoff, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.fc_hz
    }

    /// The last output (integrated value).
    pub fn output(&self) -> f64 {
        self.v
    }

    /// The input bias learnt so far.
    pub fn bias(&self) -> f64 {
        self.beta
    }

    /// Forget the signal: the next sample primes the integrator (output 0, bias = that sample).
    pub fn reset(&mut self) {
        self.primed = false;
        self.v = 0.0;
        self.beta = 0.0;
        self.u1 = 0.0;
    }

    /// Set the integrated value and the bias, keeping the last input; ignored if not finite.
    pub fn set_state(&mut self, value: f64, bias: f64) {
        if value.is_finite() && bias.is_finite() {
            self.v = value;
            self.beta = bias;
        }
    }

    /// Advance by one sample `u` taken `dt_s` after the previous one; returns the integrated value.
    pub fn update(&mut self, u: f64, dt_s: f64) -> f64 {
        if !u.is_finite() {
            return self.v;
        }
        if !self.primed {
            self.v = 0.0;
            self.beta = u;
            self.u1 = u;
            self.primed = true;
            return 0.0;
        }
        if !usable_dt(dt_s) {
            return self.v;
        }
        if dt_changed(self.dt, dt_s) {
            let (k1, k2) = (SQRT_2 * self.wc, self.wc * self.wc);
            let g = prewarp(self.fc_hz, dt_s) / self.wc;
            // States (v, beta); the bias enters as -beta, so B = (1, 0) and A = [[-k1, -1], [k2, 0]].
            (self.m, self.n) = trapezoid2([[-k1, -1.0], [k2, 0.0]], [1.0, 0.0], g);
            self.dt = dt_s;
        }
        let us = self.u1 + u;
        let v = self.m[0][0] * self.v + self.m[0][1] * self.beta + self.n[0] * us;
        let beta = self.m[1][0] * self.v + self.m[1][1] * self.beta + self.n[1] * us;
        self.v = v;
        self.beta = beta;
        self.u1 = u;
        v
    }
}

/// Drift-free integrator of third order with almost no phase error: `v / u = s (s + 3 wc) / (s + wc)^3`.
///
/// Why: the second-order [`DriftFreeIntegrator`] leads by `sqrt(2) wc / w` (4.9 deg at 5 Hz for 0.3 Hz);
/// here the zero at `-3 wc` cancels the first-order term, leaving a phase error of `8 (wc / w)^3` rad
/// (0.1 deg at 5 Hz for 0.3 Hz) and a gain error of `+3 (wc / w)^2`, while a constant input bias still gives zero
/// output in steady state. Realised as `v' = u - beta1 - beta2`, `beta1' = wc^2 / 3 v` (the learnt bias),
/// `beta2' = 8 wc^2 / 3 v - 3 wc beta2` (a fast correction, zero in steady state), stepped by the
/// trapezoidal rule (A-stable for any `dt`).
#[derive(Debug, Clone)]
pub struct LowLagIntegrator {
    fc_hz: f64,
    wc: f64,
    dt: f64,
    m: [[f64; 3]; 3],
    n: [f64; 3],
    q: [f64; 3],
    u1: f64,
    primed: bool,
}

/// Trapezoidal step of a 3x3 system `q' = A q + B u` with `g = dt / 2`: `(M, N)` as in [`trapezoid2`].
fn trapezoid3(a: [[f64; 3]; 3], b: [f64; 3], g: f64) -> ([[f64; 3]; 3], [f64; 3]) {
    use core::array::from_fn;
    let id = |i: usize, j: usize| if i == j { 1.0 } else { 0.0 };
    let p: [[f64; 3]; 3] = from_fn(|i| from_fn(|j| id(i, j) - g * a[i][j]));
    let q: [[f64; 3]; 3] = from_fn(|i| from_fn(|j| id(i, j) + g * a[i][j]));
    // Inverse of P by cofactors (3x3, well conditioned: P = I - gA with A stable).
    let c = |r: usize, s: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (s1, s2) = ((s + 1) % 3, (s + 2) % 3);
        p[r1][s1] * p[r2][s2] - p[r1][s2] * p[r2][s1]
    };
    let det = p[0][0] * c(0, 0) + p[0][1] * c(0, 1) + p[0][2] * c(0, 2);
    let inv: [[f64; 3]; 3] = from_fn(|i| from_fn(|j| c(j, i) / det));
    let m = from_fn(|i| from_fn(|j| (0..3).map(|k| inv[i][k] * q[k][j]).sum()));
    let n = from_fn(|i| g * (0..3).map(|k| inv[i][k] * b[k]).sum::<f64>());
    (m, n)
}

impl LowLagIntegrator {
    /// An integrator with corner `cutoff_hz` (> 0, finite).
    pub fn new(cutoff_hz: f64) -> Result<Self, ParamError> {
        check_positive("cutoff_hz", cutoff_hz)?;
        Ok(Self {
            fc_hz: cutoff_hz,
            wc: 2.0 * PI * cutoff_hz,
            dt: 0.0,
            m: [[0.0; 3]; 3],
            n: [0.0; 3],
            q: [0.0; 3],
            u1: 0.0,
            primed: false,
        })
    }

    /// Corner frequency, Hz.
    pub fn cutoff_hz(&self) -> f64 {
        self.fc_hz
    }

    /// The last output (integrated value).
    pub fn output(&self) -> f64 {
        self.q[0]
    }

    /// The input bias learnt so far (slow part).
    pub fn bias(&self) -> f64 {
        self.q[1]
    }

    /// Forget the signal: the next sample primes the integrator (output 0, bias = that sample).
    pub fn reset(&mut self) {
        self.primed = false;
        self.q = [0.0; 3];
        self.u1 = 0.0;
    }

    /// Set the integrated value and the bias (the fast correction to 0), keeping the last input;
    /// ignored if not finite.
    pub fn set_state(&mut self, value: f64, bias: f64) {
        if value.is_finite() && bias.is_finite() {
            self.q = [value, bias, 0.0];
        }
    }

    /// Exact steady-state response of the discrete filter at `f_hz` sampled every `dt_s`:
    /// (gain, phase in rad). Evaluated from the trapezoidal rule's transfer function, `H(s')` with
    /// `s' = (2 / dt) (1 - z^-1) / (1 + z^-1)`.
    pub fn discrete_response(&self, f_hz: f64, dt_s: f64) -> (f64, f64) {
        let half = PI * f_hz * dt_s;
        self.analog_at(Cx::new(0.0, 2.0 / dt_s * half.tan()))
    }

    /// Response of the continuous prototype at `f_hz`: (gain, phase in rad).
    pub fn analog_response(&self, f_hz: f64) -> (f64, f64) {
        self.analog_at(Cx::new(0.0, 2.0 * PI * f_hz))
    }

    fn analog_at(&self, s: Cx) -> (f64, f64) {
        let w = Cx::new(self.wc, 0.0);
        let sw = s.add(w);
        s.mul(s.add(w.scale(3.0))).div(sw.mul(sw).mul(sw)).polar()
    }

    /// Advance by one sample `u` taken `dt_s` after the previous one; returns the integrated value.
    pub fn update(&mut self, u: f64, dt_s: f64) -> f64 {
        if !u.is_finite() {
            return self.q[0];
        }
        if !self.primed {
            self.q = [0.0, u, 0.0];
            self.u1 = u;
            self.primed = true;
            return 0.0;
        }
        if !usable_dt(dt_s) {
            return self.q[0];
        }
        if dt_changed(self.dt, dt_s) {
            let w2 = self.wc * self.wc;
            let a = [[0.0, -1.0, -1.0], [w2 / 3.0, 0.0, 0.0], [8.0 * w2 / 3.0, 0.0, -3.0 * self.wc]];
            (self.m, self.n) = trapezoid3(a, [1.0, 0.0, 0.0], 0.5 * dt_s);
            self.dt = dt_s;
        }
        let us = self.u1 + u;
        let q = self.q;
        for i in 0..3 {
            self.q[i] = self.m[i][0] * q[0] + self.m[i][1] * q[1] + self.m[i][2] * q[2] + self.n[i] * us;
        }
        self.u1 = u;
        self.q[0]
    }
}

/// Sign with hysteresis: +1 or -1, flipping to -1 only when the input goes below `-h` and to +1 only when
/// it goes above `+h`. A threshold `h` delays each sign change by about `h / slope` of the signal, in
/// exchange for not chattering on noise smaller than `h` around a zero crossing.
#[derive(Debug, Clone)]
pub struct HysteresisSign {
    h: f64,
    /// 0 until the first finite input.
    sign: i8,
}

impl HysteresisSign {
    /// A sign with threshold `h` (>= 0; a negative or non-finite `h` is taken as 0, i.e. no hysteresis).
    pub fn new(h: f64) -> Self {
        Self { h: if h.is_finite() && h > 0.0 { h } else { 0.0 }, sign: 0 }
    }

    /// The threshold.
    pub fn threshold(&self) -> f64 {
        self.h
    }

    /// The current sign (+1 before any finite input).
    pub fn sign(&self) -> i8 {
        if self.sign == 0 {
            1
        } else {
            self.sign
        }
    }

    /// Forget the sign: the next finite input sets it from its own sign (0 counts as +1).
    pub fn reset(&mut self) {
        self.sign = 0;
    }

    /// Feed one value; returns the sign. NaN leaves the sign unchanged.
    pub fn update(&mut self, x: f64) -> i8 {
        if x.is_nan() {
            return self.sign();
        }
        if self.sign == 0 {
            self.sign = if x >= 0.0 { 1 } else { -1 };
        } else if self.sign > 0 && x < -self.h {
            self.sign = -1;
        } else if self.sign < 0 && x > self.h {
            self.sign = 1;
        }
        self.sign
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.0005;

    /// Steady-state (gain, phase rad) of `filter` on a unit sine of `f_hz`, measured by projecting the
    /// output on sin/cos over whole periods after `settle_s`.
    fn measure(mut step: impl FnMut(f64, f64) -> f64, f_hz: f64, dt: f64, settle_s: f64, periods: usize) -> (f64, f64) {
        let w = 2.0 * PI * f_hz;
        let n_settle = (settle_s / dt).round() as usize;
        let n_meas = (periods as f64 / f_hz / dt).round() as usize;
        let (mut si, mut co) = (0.0, 0.0);
        for n in 0..(n_settle + n_meas) {
            let t = n as f64 * dt;
            let y = step((w * t).sin(), dt);
            if n >= n_settle {
                si += y * (w * t).sin();
                co += y * (w * t).cos();
            }
        }
        let (i, q) = (2.0 * si / n_meas as f64, 2.0 * co / n_meas as f64);
        (i.hypot(q), q.atan2(i))
    }

    fn deg(rad: f64) -> f64 {
        rad.to_degrees()
    }

    #[test]
    fn biquads_match_exact_discrete_and_analog_sine_response() {
        // Frequencies with a whole number of samples per period, so the projection is exact.
        let freqs = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0];
        for kind in [BiquadKind::LowPass, BiquadKind::HighPass, BiquadKind::HighPassIntegrator] {
            for fc in [0.5, 2.0, 20.0] {
                for &f in &freqs {
                    let mut bq = Biquad::new(kind, fc).unwrap();
                    let probe = bq.clone();
                    let (g, p) = measure(|x, dt| bq.update(x, dt), f, DT, 12.0 / fc.min(f), 4);
                    let (gd, pd) = probe.discrete_response(f, DT);
                    let (ga, pa) = probe.analog_response(f);
                    println!(
                        "{kind:?} fc={fc} f={f}: measured {g:.6} {:+.4} deg, discrete {gd:.6} {:+.4}, analog {ga:.6} {:+.4}",
                        deg(p),
                        deg(pd),
                        deg(pa)
                    );
                    // Against the exact discrete response: only the decayed transient and rounding remain.
                    assert!((g - gd).abs() <= 1e-5 * gd.max(1e-3), "{kind:?} gain vs discrete");
                    assert!((p - pd).abs() < 1e-4, "{kind:?} phase vs discrete");
                    // Prewarped bilinear = the analog prototype at the warped frequency
                    // fc tan(pi f dt) / tan(pi fc dt), exactly.
                    let fw = fc * (PI * f * DT).tan() / (PI * fc * DT).tan();
                    let (gw, pw) = probe.analog_response(fw);
                    assert!((gd / gw - 1.0).abs() < 1e-9 && (pd - pw).abs() < 1e-9, "{kind:?} warping identity");
                    // Against the analog prototype at f itself: the warping, about (pi f dt)^2 / 3 relative
                    // in frequency (3e-4 at 20 Hz, 3e-3 at 100 Hz), changes a gain of slope n (|n| <= 2) by
                    // n times that; phase moves by under 0.2 deg.
                    let warp = |f: f64| (PI * f * DT).tan() / (PI * f * DT) - 1.0;
                    let tol = 4.0 * warp(f).max(warp(fc)) + 1e-5;
                    assert!((g / ga - 1.0).abs() < tol, "{kind:?} gain vs analog: {g} vs {ga}");
                    assert!((p - pa).abs() < 0.2f64.to_radians(), "{kind:?} phase vs analog");
                }
            }
        }
    }

    #[test]
    fn hp2_half_hz_leads_eight_degrees_at_5hz() {
        let mut hp = Biquad::high_pass(0.5).unwrap();
        let (_, pa) = hp.analog_response(5.0);
        let (g, p) = measure(|x, dt| hp.update(x, dt), 5.0, DT, 10.0, 5);
        println!("HP2 0.5 Hz at 5 Hz: lead {:.3} deg (analog {:.3}), gain {g:.5}", deg(p), deg(pa));
        // atan(sqrt2 r / (1 - r^2)) with r = 0.1: 8.13 deg.
        assert!((deg(pa) - 8.13).abs() < 0.01);
        assert!((deg(p) - 8.13).abs() < 0.05);
    }

    #[test]
    fn first_order_filters_match_analytic_sine_response() {
        for fc in [0.5, 5.0] {
            for f in [0.5, 2.0, 5.0, 20.0, 100.0] {
                let mut lp = LowPass1::new(fc).unwrap();
                let (g, p) = measure(|x, dt| lp.update(x, dt), f, DT, 12.0 / fc.min(f), 4);
                // ZOH-exact discretisation: H(z) = alpha / (1 - (1 - alpha) z^-1).
                let alpha = 1.0 - (-2.0 * PI * fc * DT).exp();
                let w = 2.0 * PI * f * DT;
                let hd = Cx::new(alpha, 0.0).div(Cx::new(1.0 - (1.0 - alpha) * w.cos(), (1.0 - alpha) * w.sin()));
                let (gd, pd) = hd.polar();
                let (ga, pa) = Cx::new(1.0, 0.0).div(Cx::new(1.0, f / fc)).polar();
                println!(
                    "LP1 fc={fc} f={f}: {g:.6} {:+.4} deg; discrete {gd:.6} {:+.4}; analog {ga:.6} {:+.4}",
                    deg(p),
                    deg(pd),
                    deg(pa)
                );
                assert!((g - gd).abs() < 1e-5 * gd.max(1e-3) && (p - pd).abs() < 1e-4);
                // ZOH adds half a sample of delay: 180 f dt deg (0.009 deg at 100 Hz), and a gain error
                // of order (w dt)^2 relative.
                assert!((g / ga - 1.0).abs() < w * w / 20.0 + 1e-5, "LP1 gain vs analog");
                assert!((p - pa).abs() < (180.0 * f * DT + 0.02).to_radians(), "LP1 phase vs analog");

                let mut hp = HighPass1::new(fc).unwrap();
                let probe = hp.clone();
                let (g, p) = measure(|x, dt| hp.update(x, dt), f, DT, 12.0 / fc.min(f), 4);
                let (gd, pd) = probe.discrete_response(f, DT);
                let (ga, pa) = probe.analog_response(f);
                println!(
                    "HP1 fc={fc} f={f}: {g:.6} {:+.4} deg; discrete {gd:.6} {:+.4}; analog {ga:.6} {:+.4}",
                    deg(p),
                    deg(pd),
                    deg(pa)
                );
                assert!((g - gd).abs() < 1e-5 * gd.max(1e-3) && (p - pd).abs() < 1e-4);
                let warp = |f: f64| (PI * f * DT).tan() / (PI * f * DT) - 1.0;
                let tol = 2.0 * warp(f).max(warp(fc)) + 1e-5;
                assert!((g / ga - 1.0).abs() < tol && (p - pa).abs() < 0.2f64.to_radians());
            }
        }
    }

    /// Feed 0 (primes), then a unit step; compare with `analytic(t)` evaluated half a sample early (the
    /// bilinear transform sees the step as a ramp over the first interval).
    fn step_error(mut step: impl FnMut(f64, f64) -> f64, analytic: impl Fn(f64) -> f64, dur_s: f64) -> f64 {
        step(0.0, DT);
        let mut worst = 0.0f64;
        for n in 1..=(dur_s / DT) as usize {
            let y = step(1.0, DT);
            let t = n as f64 * DT - 0.5 * DT;
            worst = worst.max((y - analytic(t)).abs());
        }
        worst
    }

    #[test]
    fn step_responses_match_analytic() {
        let fc = 2.0;
        let wc = 2.0 * PI * fc;
        let s = wc / SQRT_2; // sigma = omega_d for Butterworth
        let mut lp2 = Biquad::low_pass(fc).unwrap();
        let e = step_error(|x, dt| lp2.update(x, dt), |t| 1.0 - (-s * t).exp() * ((s * t).cos() + (s * t).sin()), 3.0);
        println!("LP2 step max error {e:.2e}");
        assert!(e < 1e-4);
        let mut hp2 = Biquad::high_pass(fc).unwrap();
        let e = step_error(|x, dt| hp2.update(x, dt), |t| (-s * t).exp() * ((s * t).cos() - (s * t).sin()), 3.0);
        println!("HP2 step max error {e:.2e}");
        assert!(e < 1e-4);
        let mut hpi = Biquad::high_pass_integrator(fc).unwrap();
        let e = step_error(|x, dt| hpi.update(x, dt), |t| (-s * t).exp() * (s * t).sin() / s, 3.0);
        println!("HP-integrator step max error {e:.2e} (peak {:.4})", (PI / 4.0).sin() * (-PI / 4.0).exp() / s);
        assert!(e < 1e-5);
        // Low-lag integrator: L^-1[(s + 3w) / (s + w)^3] = (t + w t^2) exp(-w t).
        let mut li = LowLagIntegrator::new(fc).unwrap();
        let e = step_error(|x, dt| li.update(x, dt), |t| (t + wc * t * t) * (-wc * t).exp(), 3.0);
        println!("low-lag integrator step max error {e:.2e}");
        assert!(e < 1e-5);
        let mut hp1 = HighPass1::new(fc).unwrap();
        let e = step_error(|x, dt| hp1.update(x, dt), |t| (-wc * t).exp(), 3.0);
        println!("HP1 step max error {e:.2e}");
        assert!(e < 1e-4);
        // The ZOH-exact low-pass is exact at the sample instants, with no half-sample shift.
        let mut lp1 = LowPass1::new(fc).unwrap();
        lp1.update(0.0, DT);
        let mut worst = 0.0f64;
        for n in 1..=6000 {
            let y = lp1.update(1.0, DT);
            worst = worst.max((y - (1.0 - (-wc * n as f64 * DT).exp())).abs());
        }
        assert!(worst < 1e-12, "LP1 step {worst}");
    }

    /// A sine through `make()` twice: uniformly sampled, and with sample `drop_at` missing (one doubled dt).
    /// Returns the largest output difference after the drop.
    fn dropped_sample_error(
        mut a: impl FnMut(f64, f64) -> f64,
        mut b: impl FnMut(f64, f64) -> f64,
        f_hz: f64,
        drop_at: usize,
    ) -> f64 {
        let w = 2.0 * PI * f_hz;
        let mut worst = 0.0f64;
        let mut last_b = 0.0;
        let mut t_prev_b = 0.0;
        for n in 0..8000 {
            let t = n as f64 * DT;
            let x = (w * t).sin();
            let ya = a(x, DT);
            if n != drop_at {
                let dt = if n == 0 { DT } else { t - t_prev_b };
                last_b = b(x, dt);
                t_prev_b = t;
            }
            if n > drop_at {
                worst = worst.max((ya - last_b).abs());
            }
        }
        worst
    }

    #[test]
    fn a_doubled_dt_keeps_outputs_close_to_uniform_sampling() {
        for kind in [BiquadKind::LowPass, BiquadKind::HighPass, BiquadKind::HighPassIntegrator] {
            let (mut a, mut b) = (Biquad::new(kind, 1.0).unwrap(), Biquad::new(kind, 1.0).unwrap());
            let e = dropped_sample_error(|x, dt| a.update(x, dt), |x, dt| b.update(x, dt), 10.0, 3001);
            // The output scale: HP/LP ~1, integrator 1 / (2 pi 10) = 0.016.
            let scale = if kind == BiquadKind::HighPassIntegrator { 1.0 / (2.0 * PI * 10.0) } else { 1.0 };
            println!("{kind:?}: max deviation after a dropped sample {:.2e} (relative {:.2e})", e, e / scale);
            assert!(e / scale < 2e-3, "{kind:?}");
        }
        let (mut a, mut b) = (LowLagIntegrator::new(1.0).unwrap(), LowLagIntegrator::new(1.0).unwrap());
        let e = dropped_sample_error(|x, dt| a.update(x, dt), |x, dt| b.update(x, dt), 10.0, 3001);
        println!(
            "low-lag integrator: max deviation after a dropped sample {:.2e} (relative {:.2e})",
            e,
            e * 2.0 * PI * 10.0
        );
        assert!(e * 2.0 * PI * 10.0 < 2e-3);
        let (mut a, mut b) = (HighPass1::new(1.0).unwrap(), HighPass1::new(1.0).unwrap());
        let e = dropped_sample_error(|x, dt| a.update(x, dt), |x, dt| b.update(x, dt), 10.0, 3001);
        println!("HP1: max deviation after a dropped sample {e:.2e}");
        assert!(e < 2e-3);
        let (mut a, mut b) = (LowPass1::new(1.0).unwrap(), LowPass1::new(1.0).unwrap());
        let e = dropped_sample_error(|x, dt| a.update(x, dt), |x, dt| b.update(x, dt), 10.0, 3001);
        println!("LP1: max deviation after a dropped sample {e:.2e}");
        assert!(e < 2e-3);
    }

    #[test]
    fn jitter_below_tolerance_reuses_coefficients_bit_for_bit() {
        let (mut a, mut b) = (Biquad::high_pass(0.5).unwrap(), Biquad::high_pass(0.5).unwrap());
        for n in 0..4000 {
            let x = (n as f64 * 0.01).sin();
            let jitter = if n % 2 == 0 { 1.0 + 0.5e-6 } else { 1.0 - 0.5e-6 };
            // Both see the same first dt (which sets the cache); then b sees sub-tolerance jitter.
            let ya = a.update(x, DT);
            let yb = b.update(x, if n < 2 { DT } else { DT * jitter });
            assert_eq!(ya.to_bits(), yb.to_bits());
        }
    }

    #[test]
    fn bad_dt_and_bad_input_hold_the_output() {
        let mut f = Biquad::low_pass(5.0).unwrap();
        f.update(1.0, DT);
        let y = f.update(2.0, DT);
        for dt in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert_eq!(f.update(3.0, dt), y);
        }
        assert_eq!(f.update(f64::NAN, DT), y);
        assert_eq!(f.update(f64::INFINITY, DT), y);
        // A huge (but finite) dt stays bounded: discretised at the 0.45 fs limit.
        for _ in 0..100 {
            let y = f.update(1.0, 1e6);
            assert!(y.is_finite() && y.abs() < 10.0);
        }
        let mut h = HighPass1::new(5.0).unwrap();
        h.update(1.0, DT);
        assert!(h.update(2.0, 1e9).is_finite());
        let mut l = LowPass1::new(5.0).unwrap();
        l.update(1.0, DT);
        assert_eq!(l.update(2.0, 1e9), 2.0);
        assert!(Biquad::low_pass(0.0).is_err() && Biquad::high_pass(f64::NAN).is_err());
        assert_eq!(LowPass1::new(-1.0).unwrap_err().param, "cutoff_hz");
    }

    #[test]
    fn priming_removes_a_static_offset() {
        let mut hp = Biquad::high_pass(0.2).unwrap();
        let mut hpi = Biquad::high_pass_integrator(0.2).unwrap();
        // Zero up to rounding of the (large) primed state: no transient.
        for _ in 0..1000 {
            assert!(hp.update(150e-3, DT).abs() < 1e-15);
            assert!(hpi.update(0.3, DT).abs() < 1e-15);
        }
        let mut lp = Biquad::low_pass(0.2).unwrap();
        assert_eq!(lp.update(7.0, DT), 7.0);
        assert!((lp.update(7.0, DT) - 7.0).abs() < 1e-12);
    }

    #[test]
    fn physical_state_forms_equal_the_biquads() {
        // Same transfer function, different realisation: outputs agree to rounding, also across a
        // doubled dt and a 10 % dt change.
        let mut hp = Biquad::high_pass(0.3).unwrap();
        let mut mt = MeanTracker::new(MeanTrackerKind::ButterworthHighPass, 0.3).unwrap();
        let mut hpi = Biquad::high_pass_integrator(0.3).unwrap();
        let mut dfi = DriftFreeIntegrator::new(0.3).unwrap();
        let mut t = 0.0;
        let mut worst = (0.0f64, 0.0f64);
        for n in 0..20000 {
            let dt = match n {
                5000 => 2.0 * DT,
                10000.. => 1.1 * DT,
                _ => DT,
            };
            t += dt;
            let x = 0.15 + 1e-3 * (2.0 * PI * 5.0 * t).sin() + 1e-4 * (2.0 * PI * 0.7 * t).cos();
            let a = 0.3 + 2.0 * (2.0 * PI * 5.0 * t).sin();
            worst.0 = worst.0.max((hp.update(x, dt) - mt.update(x, dt)).abs());
            worst.1 = worst.1.max((hpi.update(a, dt) - dfi.update(a, dt)).abs());
        }
        println!(
            "mean tracker vs HP biquad {:.1e} m; drift-free integrator vs HPI biquad {:.1e} m/s",
            worst.0, worst.1
        );
        assert!(worst.0 < 1e-12 && worst.1 < 1e-12);
        assert!((dfi.bias() - 0.3).abs() < 1e-3, "bias learnt: {}", dfi.bias());
        // Within the ripple the tracker lets through (0.085 A at 5 Hz, most of the 0.7 Hz term).
        assert!((mt.mean() - 0.15).abs() < 3e-4, "mean tracked: {}", mt.mean());
    }

    #[test]
    fn setting_the_physical_state_skips_the_start_up_transient() {
        // A sine on a large offset: primed on the first sample, the tracker carries the step
        // `A sin(phase0)` for seconds; told the mean, it is within its steady-state lead error at once.
        let (a, f, off, ph) = (1e-3, 5.0, 0.15, 1.2);
        let run = |set: bool| {
            let mut mt = MeanTracker::new(MeanTrackerKind::ButterworthHighPass, 0.2).unwrap();
            let mut worst = 0.0f64;
            for n in 0..4000 {
                let t = n as f64 * DT;
                let truth = a * (2.0 * PI * f * t + ph).sin();
                let y = mt.update(off + truth, DT);
                if set && n == 0 {
                    mt.set_state(off, 0.0);
                }
                if n >= 400 {
                    worst = worst.max((y - truth).abs());
                }
            }
            worst
        };
        let (primed, told) = (run(false), run(true));
        // Steady-state error of a 0.2 Hz HP2 at 5 Hz is |1 - H| = 0.057; the switch-on transient from
        // "no error" to that overshoots it a little (Butterworth).
        println!("max |error| after 0.2 s: primed {:.3} A, state set {:.3} A", primed / a, told / a);
        assert!(primed > 0.3 * a && told < 0.08 * a);
    }

    #[test]
    fn low_pass_mean_tracker_is_x_minus_the_butterworth_low_pass() {
        let mut mt = MeanTracker::new(MeanTrackerKind::LowPassMean, 0.2).unwrap();
        let mut lp = Biquad::low_pass(0.2).unwrap();
        let mut worst = 0.0f64;
        let mut t = 0.0;
        for n in 0..20000 {
            let dt = if n == 7000 { 2.0 * DT } else { DT };
            t += dt;
            let x = 0.04 + 1e-3 * (2.0 * PI * 5.0 * t).sin();
            mt.update(x, dt);
            worst = worst.max((mt.mean() - lp.update(x, dt)).abs());
        }
        assert!(worst < 1e-12, "{worst}");
        // Its output x - mean has almost no phase error at 5 Hz: sqrt(2) (fc/f)^3 rad = 0.005 deg.
        let mut mt = MeanTracker::new(MeanTrackerKind::LowPassMean, 0.2).unwrap();
        let (g, p) = measure(|x, dt| mt.update(x, dt), 5.0, DT, 30.0, 5);
        println!("x - LP2 mean at 5 Hz (fc 0.2): gain {g:.5}, phase {:+.4} deg", deg(p));
        assert!(deg(p).abs() < 0.01 && (g - 1.0016).abs() < 2e-4);
    }

    #[test]
    fn low_lag_integrator_matches_analytic_response() {
        for fc in [0.3, 0.5] {
            for f in [0.5, 1.0, 5.0, 10.0, 20.0, 50.0] {
                let mut li = LowLagIntegrator::new(fc).unwrap();
                let probe = li.clone();
                let (g, p) = measure(|x, dt| li.update(x, dt), f, DT, 40.0 / fc.min(f), 4);
                let (gd, pd) = probe.discrete_response(f, DT);
                let (ga, pa) = probe.analog_response(f);
                let w = 2.0 * PI * f;
                println!(
                    "low-lag integrator fc={fc} f={f}: gain*w {:.6} phase+90 {:+.4} deg; discrete {:.6} {:+.4}; analog {:.6} {:+.4}",
                    g * w,
                    deg(p) + 90.0,
                    gd * w,
                    deg(pd) + 90.0,
                    ga * w,
                    deg(pa) + 90.0
                );
                assert!((g / gd - 1.0).abs() < 1e-5 && (p - pd).abs() < 1e-4, "vs exact discrete");
                // Trapezoidal integration: gain error (w dt)^2 / 12, no phase error.
                assert!((g / ga - 1.0).abs() < (w * DT).powi(2) / 10.0 + 1e-6 && (p - pa).abs() < 1e-4, "vs analog");
                if f >= 5.0 * fc {
                    // The point of it: w s (s + 3wc) / (s + wc)^3 = 1 + 3 r^2 + 8j r^3 - 15 r^4 + ..., r = fc / f:
                    // phase error 8 r^3 rad, gain error +3 r^2.
                    let r = fc / f;
                    assert!(
                        (deg(pa) + 90.0 - (8.0 * r.powi(3)).to_degrees()).abs() < 0.5 * (8.0 * r.powi(3)).to_degrees()
                    );
                    assert!((ga * w - (1.0 + 3.0 * r * r)).abs() < 20.0 * r.powi(4) + 1e-9);
                }
            }
        }
        let li = LowLagIntegrator::new(0.5).unwrap();
        let (_, p5) = li.analog_response(5.0);
        let hpi = Biquad::high_pass_integrator(0.5).unwrap();
        let (_, q5) = hpi.analog_response(5.0);
        println!(
            "phase error at 5 Hz, 0.5 Hz corner: low-lag {:+.3} deg, high-pass integrator {:+.3} deg",
            deg(p5) + 90.0,
            deg(q5) + 90.0
        );
    }

    #[test]
    fn low_lag_integrator_rejects_bias_and_takes_a_set_state() {
        // Bias 0.3 plus a 5 Hz acceleration: starting from the true state, the output stays on the true
        // velocity within its steady-state error (3 % gain, 0.46 deg at 5 Hz for a 0.5 Hz corner): no bias
        // drift, no start-up transient, also across a dropped sample.
        let (a0, f, bias) = (2.0, 5.0, 0.3);
        let w = 2.0 * PI * f;
        let mut li = LowLagIntegrator::new(0.5).unwrap();
        let mut worst = 0.0f64;
        let mut t = 0.0;
        for n in 0..40000 {
            let dt = if n == 9000 { 2.0 * DT } else { DT };
            if n > 0 {
                t += dt;
            }
            let v = li.update(bias + a0 * (w * t).sin(), dt);
            if n == 0 {
                li.set_state(-a0 / w, bias);
                continue;
            }
            worst = worst.max((v - (-a0 / w * (w * t).cos())).abs());
        }
        println!(
            "low-lag integrator: worst error {:.2} % of the velocity amplitude; bias learnt {:.4}",
            100.0 * worst * w / a0,
            li.bias()
        );
        assert!(worst < 0.05 * a0 / w);
        assert!((li.bias() - bias).abs() < 0.01);
        // Constant input after priming: exactly nothing.
        let mut li = LowLagIntegrator::new(0.5).unwrap();
        for _ in 0..1000 {
            assert!(li.update(0.7, DT).abs() < 1e-12);
        }
        assert!(li.update(1.0, 1e9).is_finite());
        assert!(li.update(f64::NAN, DT).is_finite());
    }

    #[test]
    fn hysteresis_sign_flips_only_past_the_thresholds() {
        let mut s = HysteresisSign::new(0.1);
        assert_eq!(s.sign(), 1);
        assert_eq!(s.update(-0.01), -1, "initial sign from the first input");
        assert_eq!(s.update(0.05), -1);
        assert_eq!(s.update(0.1), -1, "at +h: not yet");
        assert_eq!(s.update(0.1001), 1);
        assert_eq!(s.update(-0.09), 1);
        assert_eq!(s.update(f64::NAN), 1);
        assert_eq!(s.update(-0.2), -1);
        s.reset();
        assert_eq!(s.update(0.0), 1, "sign(0) = +1");
        let mut z = HysteresisSign::new(f64::NAN);
        assert_eq!(z.threshold(), 0.0);
        assert_eq!(z.update(f64::NAN), 1);
        assert_eq!(z.update(-1e-9), -1);
        assert_eq!(z.update(1e-9), 1);
    }
}

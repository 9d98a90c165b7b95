//! The high-fidelity MR damper: Spencer, Dyke, Sain & Carlson (1997), "Phenomenological model for
//! magnetorheological dampers", J. Eng. Mech. 123(3), 230-238 (the modified Bouc-Wen model).
//!
//! With x the damper stroke (here x_r) and y the internal displacement:
//!
//! ```text
//! F   = c1 y' + k1 x                          (the accumulator preload -k1 x0 is omitted, see below)
//! z'  = -gamma |x' - y'| z |z|^(n-1) - beta (x' - y') |z|^n + A (x' - y')
//! y'  = (alpha z + c0 x' + k0 (x - y)) / (c0 + c1)
//! alpha = alpha_a + alpha_b u,  c1 = c1a + c1b u,  c0 = c0a + c0b u
//! u'  = -eta (u - v)                          (v: command voltage)
//! ```
//!
//! Defaults are the paper's identified set (Table 1) converted to SI: c0a 21.0 N s/cm = 2100 N s/m,
//! c0b 3.50 N s/(cm V) = 350 N s/(m V), k0 46.9 N/cm = 4690 N/m, c1a 283 N s/cm = 28 300 N s/m,
//! c1b 2.95 N s/(cm V) = 295 N s/(m V), k1 5.00 N/cm = 500 N/m, alpha_a 140 N/cm = 14 000 N/m,
//! alpha_b 695 N/(cm V) = 69 500 N/(m V), gamma = beta = 363 cm^-2 = 3.63e6 m^-2, A = 301, n = 2,
//! eta = 190 1/s; z is a length (m). That damper (up to about 1.5 kN) is far too strong for this bed, so
//! every force coefficient is multiplied by `force_scale` (default 0.02): z and y dynamics depend only on
//! ratios of those coefficients and are unchanged, and the force scales linearly. At 0.02 the post-yield
//! damping is about 40 N s/m and the yield force about 2 N at 0 V and 20 N at full command, close to the
//! default algebraic model. The command voltage is v = `volts_per_amp` x driver current (2.25 V, the
//! paper's maximum, at 0.4 A); the paper's u filter plays the part of the field lag.
//! The preload k1 x0 (x0 = 14.3 cm) is a constant force that only moves the static equilibrium; the
//! bed's spring is assumed set so the bed sits centred, so it is left out.
//!
//! # Integration
//! The hysteretic state is stiff (its rate scales with (gamma + beta) |x' - y'| |z|, about 1e4 1/s at
//! 0.2 m/s), so it is not put through the plant's explicit RK4. Within a plant sub-step z and y are
//! frozen (the force is then affine in the plant state); after the sub-step they advance over
//! `internal_steps` linearly-implicit Euler steps along the linearly interpolated stroke: z implicit in
//! its own decay and in the z feedback through y', y implicit in k0. That update is unconditionally
//! stable for gamma >= |beta| and keeps |z| within (A / (gamma + beta))^(1/n). The divisions by
//! sub-step constants are reciprocals taken once per sub-step, and the next internal step's x' - y' is
//! formed as a known part plus a multiple of the new z, so each internal step's critical path is one
//! multiply-add, the z rate and the implicit division (the same update, reassociated;
//! `bouc_wen_update_matches_previous` holds it to the original form).

use serde::{Deserialize, Serialize};

use crate::damper::NonlinearForce;
use crate::driver::{DriverConfig, Lag2};
use crate::error::{finite, in_range, non_negative, positive, SimError};

/// Modified Bouc-Wen parameters, SI (see the module docs for the source and the conversion).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoucWenConfig {
    /// c0 at 0 V, N s/m.
    pub c0a: f64,
    /// c0 per volt, N s/(m V).
    pub c0b: f64,
    /// Stiffness at large velocity, N/m.
    pub k0: f64,
    /// c1 at 0 V (low-velocity roll-off), N s/m.
    pub c1a: f64,
    /// c1 per volt, N s/(m V).
    pub c1b: f64,
    /// Accumulator stiffness, N/m.
    pub k1: f64,
    /// alpha at 0 V, N/m.
    pub alpha_a: f64,
    /// alpha per volt, N/(m V).
    pub alpha_b: f64,
    /// Hysteresis shape, 1/m^2.
    pub gamma: f64,
    /// Hysteresis shape, 1/m^2.
    pub beta: f64,
    /// Hysteresis scale A (dimensionless).
    pub a: f64,
    /// Hysteresis exponent n (>= 1).
    pub n: f64,
    /// Field (u filter) rate, 1/s.
    pub eta: f64,
    /// Command voltage per ampere of driver current, V/A.
    pub volts_per_amp: f64,
    /// Multiplier on every force coefficient (1 = the published damper).
    pub force_scale: f64,
    /// Implicit steps of the internal state per plant sub-step.
    pub internal_steps: u32,
    /// The current driver.
    pub driver: DriverConfig,
}

impl Default for BoucWenConfig {
    fn default() -> Self {
        Self {
            c0a: 2100.0,
            c0b: 350.0,
            k0: 4690.0,
            c1a: 28_300.0,
            c1b: 295.0,
            k1: 500.0,
            alpha_a: 14_000.0,
            alpha_b: 69_500.0,
            gamma: 3.63e6,
            beta: 3.63e6,
            a: 301.0,
            n: 2.0,
            eta: 190.0,
            volts_per_amp: 2.25 / 0.4,
            force_scale: 0.02,
            internal_steps: 4,
            driver: DriverConfig::default(),
        }
    }
}

impl BoucWenConfig {
    /// Check the fields.
    pub fn validate(&self) -> Result<(), SimError> {
        for (name, v) in [
            ("damper.c0a", self.c0a),
            ("damper.c0b", self.c0b),
            ("damper.k0", self.k0),
            ("damper.c1b", self.c1b),
            ("damper.k1", self.k1),
            ("damper.alpha_a", self.alpha_a),
            ("damper.alpha_b", self.alpha_b),
            ("damper.volts_per_amp", self.volts_per_amp),
        ] {
            non_negative(name, v)?;
        }
        positive("damper.c1a", self.c1a)?;
        finite("damper.beta", self.beta)?;
        if !(self.gamma.is_finite() && self.gamma >= self.beta.abs()) {
            return Err(SimError::param("damper.gamma", self.gamma, "must be finite and >= |beta| (a softening loop)"));
        }
        positive("damper.a", self.a)?;
        in_range("damper.n", self.n, 1.0, 10.0)?;
        positive("damper.eta", self.eta)?;
        positive("damper.force_scale", self.force_scale)?;
        if !(1..=1000).contains(&self.internal_steps) {
            return Err(SimError::param("damper.internal_steps", self.internal_steps, "must be in 1..=1000"));
        }
        self.driver.validate("damper.driver")
    }
}

/// Coefficients at one field level.
#[derive(Debug, Clone, Copy, Default)]
struct Coeffs {
    alpha: f64,
    c0: f64,
    c1: f64,
}

/// Runtime state of the Bouc-Wen model.
#[derive(Debug, Clone)]
pub(crate) struct BoucWenDamper {
    cfg: BoucWenConfig,
    /// Driver current (`d`) and field as an equivalent current (`f`, u = volts_per_amp f).
    pub(crate) lag: Lag2,
    /// Hysteretic state, m.
    pub(crate) z: f64,
    /// Internal displacement, m.
    yd: f64,
    /// Affine force F = a + b v + c x at the three RK4 instants of the current sub-step.
    stage: [[f64; 3]; 3],
    h: f64,
}

impl BoucWenDamper {
    /// At sub-step `h`, s.
    pub(crate) fn new(cfg: &BoucWenConfig, h: f64) -> Self {
        let s = cfg.force_scale;
        let cfg = BoucWenConfig {
            c0a: cfg.c0a * s,
            c0b: cfg.c0b * s,
            k0: cfg.k0 * s,
            c1a: cfg.c1a * s,
            c1b: cfg.c1b * s,
            k1: cfg.k1 * s,
            alpha_a: cfg.alpha_a * s,
            alpha_b: cfg.alpha_b * s,
            ..cfg.clone()
        };
        let lag = Lag2::new(cfg.driver.tau_s, 1.0 / cfg.eta, cfg.driver.i_max, h);
        Self { cfg, lag, z: 0.0, yd: 0.0, stage: [[0.0; 3]; 3], h }
    }

    /// The affine force (a, b, c) of F = a + b v + c x at the start, middle and end of the sub-step
    /// prepared by the last `begin_substep`.
    #[inline(always)]
    pub(crate) fn stages(&self) -> [[f64; 3]; 3] {
        self.stage
    }

    /// Coefficients at an effective current `i`, A.
    #[inline]
    fn coeffs(&self, i: f64) -> Coeffs {
        let u = self.cfg.volts_per_amp * i;
        Coeffs {
            alpha: self.cfg.alpha_a + self.cfg.alpha_b * u,
            c0: self.cfg.c0a + self.cfg.c0b * u,
            c1: self.cfg.c1a + self.cfg.c1b * u,
        }
    }

    /// F = c1 y' + k1 x with the internal state frozen, as (a, b, c) of a + b v + c x.
    #[inline]
    fn affine(&self, k: Coeffs) -> [f64; 3] {
        let g = k.c1 / (k.c0 + k.c1);
        [g * (k.alpha * self.z - self.cfg.k0 * self.yd), g * k.c0, g * self.cfg.k0 + self.cfg.k1]
    }

    /// The internal-state update as it was before the reciprocals and the z-to-w shortcut.
    #[cfg(test)]
    pub(crate) fn end_substep_reference(&mut self, x0: f64, v0: f64, x1: f64, v1: f64) {
        let k = self.coeffs(self.lag.stages()[2]);
        let (gamma, beta, a_bw, k0) = (self.cfg.gamma, self.cfg.beta, self.cfg.a, self.cfg.k0);
        let cs = k.c0 + k.c1;
        let m = self.cfg.internal_steps.max(1);
        let hi = self.h / m as f64;
        let feedback = a_bw * k.alpha / cs;
        for j in 1..=m {
            let s = j as f64 / m as f64;
            let x = x0 + s * (x1 - x0);
            let v = v0 + s * (v1 - v0);
            let w0 = (k.c1 * v - k0 * (x - self.yd)) / cs;
            let w = w0 - k.alpha / cs * self.z;
            let sz = if self.z >= 0.0 { 1.0 } else { -1.0 };
            let d = self.zpow(self.z) * (gamma * w.abs() + beta * w * sz);
            let (dp, dn) = (d.max(0.0), d.min(0.0));
            self.z = (self.z + hi * (a_bw * w0 - dn * self.z)) / (1.0 + hi * (dp + feedback));
            self.yd = (self.yd + hi * (k.alpha * self.z + k.c0 * v + k0 * x) / cs) / (1.0 + hi * k0 / cs);
        }
        self.lag.advance();
    }

    /// |z|^(n-1) without `powf` for the usual n = 2.
    #[inline]
    fn zpow(&self, z: f64) -> f64 {
        if self.cfg.n == 2.0 {
            z.abs()
        } else {
            z.abs().powf(self.cfg.n - 1.0)
        }
    }
}

impl NonlinearForce for BoucWenDamper {
    #[inline]
    fn begin_substep(&mut self) {
        let i = self.lag.stages();
        self.stage = i.map(|i| self.affine(self.coeffs(i)));
    }

    #[cfg(test)]
    fn force<const S: usize>(&self, x: f64, v: f64) -> f64 {
        let [a, b, c] = self.stage[S];
        a + b * v + c * x
    }

    fn end_substep(&mut self, x0: f64, v0: f64, x1: f64, v1: f64) {
        let k = self.coeffs(self.lag.stages()[2]);
        let (gamma, beta, a_bw, k0) = (self.cfg.gamma, self.cfg.beta, self.cfg.a, self.cfg.k0);
        // Every division but the implicit z update's is by a sub-step constant: take reciprocals.
        let inv_cs = 1.0 / (k.c0 + k.c1);
        let (c0_cs, c1_cs, k0_cs, a_cs) = (k.c0 * inv_cs, k.c1 * inv_cs, k0 * inv_cs, k.alpha * inv_cs);
        let m = self.cfg.internal_steps.max(1);
        let ds = 1.0 / m as f64;
        let hi = self.h * ds;
        let (hg, hb, hia) = (hi * gamma, hi * beta, hi * a_bw);
        // 1 + hi A alpha / cs: the z feedback through y'.
        let den0 = 1.0 + hia * a_cs;
        let ydi = 1.0 / (1.0 + hi * k0_cs);
        // y after a step is y_pre + ya z_new, so the next step's w0 = x' - y' (without the z feedback)
        // and w = w0 - (alpha / cs) z are a known part plus a multiple of the new z: one multiply-add
        // from z to the next step's w, instead of going through the y update.
        let ya = ydi * hi * a_cs;
        let (w0z, wz) = (k0_cs * ya, k0_cs * ya - a_cs);
        let (dx, dv) = (x1 - x0, v1 - v0);
        let (mut z, mut yd) = (self.z, self.yd);
        let (x, v) = (x0 + ds * dx, v0 + ds * dv);
        let mut w0 = c1_cs * v - k0_cs * (x - yd);
        let mut w = w0 - a_cs * z;
        for j in 1..=m {
            let s = j as f64 * ds;
            let (x, v) = (x0 + s * dx, v0 + s * dv);
            // gamma >= |beta| (validated) makes d >= 0: the update is implicit in d and explicit in
            // nothing else.
            let sz = if z >= 0.0 { hb } else { -hb };
            let hd = self.zpow(z) * (hg * w.abs() + sz * w);
            let z_new = (z + hia * w0) / (den0 + hd);
            let y_pre = (yd + hi * (c0_cs * v + k0_cs * x)) * ydi;
            yd = y_pre + ya * z_new;
            let s = (j + 1) as f64 * ds;
            let base = c1_cs * (v0 + s * dv) - k0_cs * ((x0 + s * dx) - y_pre);
            w0 = base + w0z * z_new;
            w = base + wz * z_new;
            z = z_new;
        }
        self.z = z;
        self.yd = yd;
        self.lag.advance();
    }

    #[inline]
    fn force_now(&self, x: f64, v: f64) -> f64 {
        let [a, b, c] = self.affine(self.coeffs(self.lag.f));
        a + b * v + c * x
    }
}

/// The model with the internal-state update as it was, for comparison.
#[cfg(test)]
#[derive(Debug, Clone)]
pub(crate) struct RefBoucWen(pub(crate) BoucWenDamper);

#[cfg(test)]
impl NonlinearForce for RefBoucWen {
    fn begin_substep(&mut self) {
        self.0.begin_substep();
    }

    fn force<const S: usize>(&self, x: f64, v: f64) -> f64 {
        self.0.force::<S>(x, v)
    }

    fn end_substep(&mut self, x0: f64, v0: f64, x1: f64, v1: f64) {
        self.0.end_substep_reference(x0, v0, x1, v1);
    }

    fn force_now(&self, x: f64, v: f64) -> f64 {
        self.0.force_now(x, v)
    }
}

//! The 2-DOF quarter car (thesis eq. 1-5 to 1-7): sprung mass m_b on the suspension spring k1 and the
//! damper, over the unsprung mass m_w on the tyre k2 (and an optional tyre damping c2), with the road
//! displacement y(t) under the tyre prescribed.
//!
//! ```text
//! m_b x_b'' = -k1 (x_b - x_w) - F
//! m_w x_w'' =  k1 (x_b - x_w) + F - k2 (x_w - y) - c2 (x_w' - y')
//! ```
//!
//! with F the damper force (> 0 opposes a positive stroke velocity). Coordinates are measured from
//! the static equilibrium, so gravity drops out. The state is integrated as the suspension stroke
//! r = x_b - x_w (what the displacement sensor measures) and the tyre deflection q = x_w - y,
//!
//! ```text
//! x_b'' = -(k1 r + F) / m_b,    x_w'' = (k1 r + F - k2 q - c2 q') / m_w,
//! r'' = x_b'' - x_w'',          q'' = x_w'' - y'',
//! ```
//!
//! so, as on the 1-DOF bed, only y'' enters and both absolute accelerations come without a difference
//! of large numbers. Classic RK4, stage by stage, at the physics sub-step; the damper is any of the
//! bed's models, its lags at their exact values at the stage instants.

use serde::{Deserialize, Serialize};

use super::SubstepSink;
use crate::damper::mr::sgn_times;
use crate::damper::{BoucWenDamper, IdealDamper, MrDamper, NonlinearForce};
use crate::error::{non_negative, positive, SimError};

/// The quarter car's masses, springs and tyre damping.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "QuarterCarConfigToml")]
pub struct QuarterCarConfig {
    /// Sprung mass m_b (a quarter of the vehicle), kg.
    pub sprung_mass_kg: f64,
    /// Unsprung mass m_w (wheel, hub, axle share), kg.
    pub unsprung_mass_kg: f64,
    /// Suspension stiffness k1, N/m.
    pub suspension_stiffness_n_per_m: f64,
    /// Tyre stiffness k2, N/m.
    pub tyre_stiffness_n_per_m: f64,
    /// Tyre damping c2, N s/m (the thesis's model has none: 0).
    pub tyre_damping_n_s_per_m: f64,
}

/// Named quarter cars: (name, m_b kg, m_w kg, k1 N/m, k2 N/m, c2 N s/m, where it comes from).
pub const QUARTER_CAR_PRESETS: [(&str, f64, f64, f64, f64, f64, &str); 1] = [(
    "quarter-car-table17",
    2000.0,
    100.0,
    90_000.0,
    900_000.0,
    0.0,
    "thesis 6.2.1 Table 17, heavy vehicle (the table gives no damper data; 6.2.1 sets the ideal damping in 0..20 000 N s/m)",
)];

impl Default for QuarterCarConfig {
    /// The `quarter-car-table17` preset.
    fn default() -> Self {
        Self {
            sprung_mass_kg: 2000.0,
            unsprung_mass_kg: 100.0,
            suspension_stiffness_n_per_m: 90_000.0,
            tyre_stiffness_n_per_m: 900_000.0,
            tyre_damping_n_s_per_m: 0.0,
        }
    }
}

/// Magnitudes of the steady-state response to a road y = Y sin(w t), per unit Y.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuarterCarResponse {
    /// Acceleration transmissibility eta = |x_b''| / (w_b^2 Y) (thesis eq. 1-13).
    pub eta: f64,
    /// Sprung mass absolute acceleration |x_b''| / Y, 1/s^2.
    pub sprung_accel_per_m: f64,
    /// Unsprung mass absolute acceleration |x_w''| / Y, 1/s^2.
    pub unsprung_accel_per_m: f64,
    /// Stroke (relative displacement) transmissibility lambda = |x_b - x_w| / Y.
    pub lambda: f64,
    /// Tyre deflection |x_w - y| / Y.
    pub tyre_deflection: f64,
}

impl QuarterCarConfig {
    /// A named preset (see [`QUARTER_CAR_PRESETS`]).
    pub fn preset(name: &str) -> Option<QuarterCarConfig> {
        QUARTER_CAR_PRESETS.iter().find(|p| p.0 == name).map(|p| QuarterCarConfig {
            sprung_mass_kg: p.1,
            unsprung_mass_kg: p.2,
            suspension_stiffness_n_per_m: p.3,
            tyre_stiffness_n_per_m: p.4,
            tyre_damping_n_s_per_m: p.5,
        })
    }

    /// Check the fields.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("plant.sprung_mass_kg", self.sprung_mass_kg)?;
        positive("plant.unsprung_mass_kg", self.unsprung_mass_kg)?;
        positive("plant.suspension_stiffness_n_per_m", self.suspension_stiffness_n_per_m)?;
        positive("plant.tyre_stiffness_n_per_m", self.tyre_stiffness_n_per_m)?;
        non_negative("plant.tyre_damping_n_s_per_m", self.tyre_damping_n_s_per_m)
    }

    /// w_b = sqrt(k1 / m_b), rad/s: the thesis's reference frequency for zeta and eta.
    pub fn omega_b(&self) -> f64 {
        (self.suspension_stiffness_n_per_m / self.sprung_mass_kg).sqrt()
    }

    /// w_w = sqrt(k2 / m_w), rad/s.
    pub fn omega_w(&self) -> f64 {
        (self.tyre_stiffness_n_per_m / self.unsprung_mass_kg).sqrt()
    }

    /// The thesis's damping ratio zeta = c / (2 m_b w_b) of a damper coefficient `c` (N s/m).
    pub fn damping_ratio(&self, c: f64) -> f64 {
        c / (2.0 * self.sprung_mass_kg * self.omega_b())
    }

    /// The damper coefficient c = 2 zeta m_b w_b of damping ratio `zeta`, N s/m.
    pub fn damping_coeff(&self, zeta: f64) -> f64 {
        2.0 * zeta * self.sprung_mass_kg * self.omega_b()
    }

    /// The undamped natural frequencies (body mode, wheel-hop mode), Hz: the roots of
    /// det(K - w^2 M) = 0, m_b m_w w^4 - (m_b (k1 + k2) + m_w k1) w^2 + k1 k2 = 0.
    pub fn natural_freqs_hz(&self) -> (f64, f64) {
        let (mb, mw, k1, k2) = self.mkk();
        let b = mb * (k1 + k2) + mw * k1;
        let disc = (b * b - 4.0 * mb * mw * k1 * k2).sqrt();
        // The small root as c / q (q the large one's numerator) keeps its digits.
        let hi = (b + disc) / (2.0 * mb * mw);
        let lo = 2.0 * k1 * k2 / (b + disc);
        (lo.sqrt() / std::f64::consts::TAU, hi.sqrt() / std::f64::consts::TAU)
    }

    /// The steady-state response to y = Y sin(2 pi `freq_hz` t) with a linear damper `c` (N s/m), from
    /// the closed-form transfer functions (tyre damping included):
    ///
    /// ```text
    /// D = (m_w s^2 + (c + c2) s + k1 + k2)(m_b s^2 + c s + k1) - (c s + k1)^2,   T = k2 + c2 s
    /// X_b / Y = T (c s + k1) / D,   X_w / Y = T (m_b s^2 + c s + k1) / D,   (X_b - X_w) / Y = -T m_b s^2 / D
    /// ```
    pub fn frequency_response(&self, c: f64, freq_hz: f64) -> QuarterCarResponse {
        let (mb, mw, k1, k2) = self.mkk();
        let c2 = self.tyre_damping_n_s_per_m;
        let w = std::f64::consts::TAU * freq_hz;
        // s = i w, s^2 = -w^2.
        let s = Cx(0.0, w);
        let s2 = Cx(-w * w, 0.0);
        let susp = Cx(k1, c * w);
        let d = (s2.scale(mw) + s.scale(c + c2) + Cx(k1 + k2, 0.0)) * (s2.scale(mb) + susp) - susp * susp;
        let tyre = Cx(k2, c2 * w);
        let xb = tyre * susp / d;
        let xw = tyre * (s2.scale(mb) + susp) / d;
        let w2 = w * w;
        QuarterCarResponse {
            eta: w2 * xb.abs() / (k1 / mb),
            sprung_accel_per_m: w2 * xb.abs(),
            unsprung_accel_per_m: w2 * xw.abs(),
            lambda: (xb - xw).abs(),
            tyre_deflection: (xw - Cx(1.0, 0.0)).abs(),
        }
    }

    fn mkk(&self) -> (f64, f64, f64, f64) {
        (self.sprung_mass_kg, self.unsprung_mass_kg, self.suspension_stiffness_n_per_m, self.tyre_stiffness_n_per_m)
    }
}

/// A complex number, just enough for the transfer functions.
#[derive(Debug, Clone, Copy)]
struct Cx(f64, f64);

impl Cx {
    fn scale(self, k: f64) -> Cx {
        Cx(self.0 * k, self.1 * k)
    }
    fn abs(self) -> f64 {
        self.0.hypot(self.1)
    }
}

impl std::ops::Add for Cx {
    type Output = Cx;
    fn add(self, o: Cx) -> Cx {
        Cx(self.0 + o.0, self.1 + o.1)
    }
}

impl std::ops::Sub for Cx {
    type Output = Cx;
    fn sub(self, o: Cx) -> Cx {
        Cx(self.0 - o.0, self.1 - o.1)
    }
}

impl std::ops::Mul for Cx {
    type Output = Cx;
    fn mul(self, o: Cx) -> Cx {
        Cx(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
}

impl std::ops::Div for Cx {
    type Output = Cx;
    fn div(self, o: Cx) -> Cx {
        let n = o.0 * o.0 + o.1 * o.1;
        Cx((self.0 * o.0 + self.1 * o.1) / n, (self.1 * o.0 - self.0 * o.1) / n)
    }
}

/// The `[plant]` table of a quarter-car setup as written: an optional `preset` whose values explicit
/// fields override.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct QuarterCarConfigToml {
    preset: Option<String>,
    sprung_mass_kg: Option<f64>,
    unsprung_mass_kg: Option<f64>,
    suspension_stiffness_n_per_m: Option<f64>,
    tyre_stiffness_n_per_m: Option<f64>,
    tyre_damping_n_s_per_m: Option<f64>,
}

impl TryFrom<QuarterCarConfigToml> for QuarterCarConfig {
    type Error = SimError;

    fn try_from(t: QuarterCarConfigToml) -> Result<Self, SimError> {
        let base = match &t.preset {
            None => QuarterCarConfig::default(),
            Some(name) => QuarterCarConfig::preset(name).ok_or_else(|| {
                let names: Vec<&str> = QUARTER_CAR_PRESETS.iter().map(|p| p.0).collect();
                SimError::param("plant.preset", name, format!("must be one of {}", names.join(", ")))
            })?,
        };
        Ok(QuarterCarConfig {
            sprung_mass_kg: t.sprung_mass_kg.unwrap_or(base.sprung_mass_kg),
            unsprung_mass_kg: t.unsprung_mass_kg.unwrap_or(base.unsprung_mass_kg),
            suspension_stiffness_n_per_m: t.suspension_stiffness_n_per_m.unwrap_or(base.suspension_stiffness_n_per_m),
            tyre_stiffness_n_per_m: t.tyre_stiffness_n_per_m.unwrap_or(base.tyre_stiffness_n_per_m),
            tyre_damping_n_s_per_m: t.tyre_damping_n_s_per_m.unwrap_or(base.tyre_damping_n_s_per_m),
        })
    }
}

/// A damper as the quarter car's stage-by-stage RK4 sees it: the force at the sub-step's three
/// stage instants with its internal states frozen, then the internal states advanced.
pub(crate) trait StageForce {
    /// Prepare the stage coefficients of the next sub-step.
    fn begin(&mut self);
    /// Force at stage `s` (0 start, 1 middle, 2 end) for stroke `x` and stroke velocity `v`, N.
    fn stage(&self, s: usize, x: f64, v: f64) -> f64;
    /// Advance internal states over the sub-step that took the stroke from (x0, v0) to (x1, v1).
    fn end(&mut self, x0: f64, v0: f64, x1: f64, v1: f64);
    /// Force with the present internal states, N.
    fn now(&self, x: f64, v: f64) -> f64;
}

/// The ideal damper's lagged damping at the three stage instants. The damper was built for the
/// sprung mass (its p is c / m_b), so the force is m_b p v.
pub(crate) struct IdealStages<'a> {
    d: &'a mut IdealDamper,
    mass: f64,
    /// p at start, middle, end of the sub-step being integrated.
    p: [f64; 3],
}

impl<'a> IdealStages<'a> {
    /// The damper `d`, built for a sprung mass of `mass` kg.
    pub(crate) fn new(d: &'a mut IdealDamper, mass: f64) -> Self {
        let p = d.p;
        Self { d, mass, p: [p; 3] }
    }
}

impl StageForce for IdealStages<'_> {
    #[inline]
    fn begin(&mut self) {
        let (pc, dp) = (self.d.p_cmd, self.d.p - self.d.p_cmd);
        // p relaxes exactly along e^(-t / tau); without a lag both decays are 0 and p = p_cmd.
        self.p = [self.d.p, pc + dp * self.d.decay.1, pc + dp * self.d.decay.0];
    }
    #[inline]
    fn stage(&self, s: usize, _x: f64, v: f64) -> f64 {
        self.mass * self.p[s] * v
    }
    #[inline]
    fn end(&mut self, _x0: f64, _v0: f64, _x1: f64, _v1: f64) {
        self.d.p = self.p[2];
    }
    #[inline]
    fn now(&self, _x: f64, v: f64) -> f64 {
        self.d.force(v)
    }
}

/// The MR model with its (viscous, friction) coefficients at the three stage instants.
pub(crate) struct MrStages<'a> {
    d: &'a mut MrDamper,
    k: [(f64, f64); 3],
}

impl<'a> MrStages<'a> {
    /// The damper `d`, coefficients at its present effective current until the first `begin`.
    pub(crate) fn new(d: &'a mut MrDamper) -> Self {
        let k = d.coeffs(d.lag.f);
        Self { d, k: [k; 3] }
    }
}

impl StageForce for MrStages<'_> {
    #[inline]
    fn begin(&mut self) {
        self.k = self.d.lag.stages().map(|i| self.d.coeffs(i));
    }
    #[inline]
    fn stage(&self, s: usize, x: f64, v: f64) -> f64 {
        let (c, f) = self.k[s];
        c * v + f * self.d.table.eval16(self.d.g16 * v + sgn_times(x, self.d.s16))
    }
    #[inline]
    fn end(&mut self, _x0: f64, _v0: f64, _x1: f64, _v1: f64) {
        self.d.lag.advance();
    }
    #[inline]
    fn now(&self, x: f64, v: f64) -> f64 {
        self.d.force_now(x, v)
    }
}

impl StageForce for BoucWenDamper {
    #[inline]
    fn begin(&mut self) {
        self.begin_substep();
    }
    #[inline]
    fn stage(&self, s: usize, x: f64, v: f64) -> f64 {
        let [a, b, c] = self.stages()[s];
        a + b * v + c * x
    }
    #[inline]
    fn end(&mut self, x0: f64, v0: f64, x1: f64, v1: f64) {
        self.end_substep(x0, v0, x1, v1);
    }
    #[inline]
    fn now(&self, x: f64, v: f64) -> f64 {
        self.force_now(x, v)
    }
}

/// The quarter car's state and constants.
#[derive(Debug, Clone)]
pub(crate) struct QuarterCar {
    /// Stroke r = x_b - x_w, m.
    pub(crate) r: f64,
    /// Stroke velocity r', m/s.
    pub(crate) vr: f64,
    /// Tyre deflection q = x_w - y, m.
    pub(crate) q: f64,
    /// Tyre deflection rate q', m/s.
    pub(crate) vq: f64,
    k1: f64,
    k2: f64,
    c2: f64,
    inv_mb: f64,
    inv_mw: f64,
    h: f64,
    n_sub: usize,
}

impl QuarterCar {
    /// A car at stroke (r, r') and tyre deflection (q, q') with `n_sub` sub-steps of `h` seconds per
    /// control period.
    pub(crate) fn new(cfg: &QuarterCarConfig, (r, vr): (f64, f64), (q, vq): (f64, f64), h: f64, n_sub: usize) -> Self {
        Self {
            r,
            vr,
            q,
            vq,
            k1: cfg.suspension_stiffness_n_per_m,
            k2: cfg.tyre_stiffness_n_per_m,
            c2: cfg.tyre_damping_n_s_per_m,
            inv_mb: 1.0 / cfg.sprung_mass_kg,
            inv_mw: 1.0 / cfg.unsprung_mass_kg,
            h,
            n_sub,
        }
    }

    /// (x_b'', x_w'') for stroke `r`, tyre deflection (`q`, `vq`) and damper force `f` (N), m/s^2.
    #[inline(always)]
    pub(crate) fn accels(&self, r: f64, q: f64, vq: f64, f: f64) -> (f64, f64) {
        let top = self.k1 * r + f;
        (-top * self.inv_mb, (top - self.k2 * q - self.c2 * vq) * self.inv_mw)
    }

    /// One control period, plain stage-by-stage RK4; `acc` holds y'' at the 2N+1 evaluation points.
    /// `sink` receives (x_w'', x_b'') at every sub-step end (the lower accelerometer sits on the
    /// unsprung mass). Returns the damper force at the end, N.
    #[inline]
    pub(crate) fn advance<D: StageForce, S: SubstepSink>(&mut self, d: &mut D, acc: &[f64], sink: &mut S) -> f64 {
        let n = self.n_sub;
        let Some(acc) = acc.get(..2 * n + 1) else { return d.now(self.r, self.vr) };
        let (h, hh) = (self.h, 0.5 * self.h);
        // State derivative (r', r'', q', q'') at stage `s` with road acceleration `a`.
        let deriv = |d: &D, s: usize, a: f64, [r, vr, q, vq]: [f64; 4]| {
            let (ab, aw) = self.accels(r, q, vq, d.stage(s, r, vr));
            [vr, ab - aw, vq, aw - a]
        };
        let add = |x: [f64; 4], k: f64, dx: [f64; 4]| {
            [x[0] + k * dx[0], x[1] + k * dx[1], x[2] + k * dx[2], x[3] + k * dx[3]]
        };
        let mut x = [self.r, self.vr, self.q, self.vq];
        for i in 0..n {
            let (a0, am, a1) = (acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            d.begin();
            let k1 = deriv(d, 0, a0, x);
            let k2 = deriv(d, 1, am, add(x, hh, k1));
            let k3 = deriv(d, 1, am, add(x, hh, k2));
            let k4 = deriv(d, 2, a1, add(x, h, k3));
            let mut xn = x;
            for (j, v) in xn.iter_mut().enumerate() {
                *v += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
            }
            d.end(x[0], x[1], xn[0], xn[1]);
            x = xn;
            if S::ACTIVE {
                let (ab, aw) = self.accels(x[0], x[2], x[3], d.now(x[0], x[1]));
                sink.push(aw, ab);
            }
        }
        [self.r, self.vr, self.q, self.vq] = x;
        d.now(x[0], x[1])
    }
}

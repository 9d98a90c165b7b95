//! The ideal damper's linear bed: RK4 sub-step maps and their compositions over a control period.
//!
//! x_r'' = -w_n^2 x_r - p(t) x_r' - y'' is linear, so one RK4 sub-step is an affine map ([`Lin`]) whose
//! entries are polynomials in w_n^2 h^2 and p h at the three stage instants ([`lin_coeffs`]); while the
//! lag moves they are polynomials in the lag's excess damping ([`LagPoly`]). On the excitation's fast
//! path (a constant-frequency sine: y'' over a period is s0 B0 + c0 B1 for fixed bases) the N sub-step
//! maps of a period compose into one affine map of the state, which [`LinearCache`] builds by running
//! its own sub-step loop on basis vectors and keeps for reuse:
//!
//! - constant damping: s_end = M s + s0 U + c0 W ([`PeriodMap`]);
//! - damping relaxing along the lag, p = p_cmd + (p_0 - p_cmd) e^(-t / tau): M, U and W are power
//!   series in D0 = (p_0 - p_cmd) h, kept to the degree beyond which every term is below 1e-18 of the
//!   entry for every reachable D0 (about 8 at the defaults; where more than 14 would be needed, as at
//!   an extreme damping-step product, the sub-steps run instead) ([`LagMap`]).
//!
//! Both are the sub-step loop's composition to rounding (the series' truncation is below rounding), so
//! the fast path is RK4 at the physics step, at the cost of a 2x2 product (4x4 with filtered sensors)
//! per control period. A map is built only once a command has been held for two periods, so a command
//! that changes every period runs the sub-steps instead of rebuilding maps.

use crate::damper::IdealDamper;
use crate::excitation::BaseDrive;
use crate::plant::SubstepSink;

/// One RK4 step of the linear bed as an affine map (see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Lin {
    xx: f64,
    xv: f64,
    xa0: f64,
    xam: f64,
    vx: f64,
    vv: f64,
    va0: f64,
    vam: f64,
    va1: f64,
}

/// RK4 map of x'' = -w2 x - p(t) x' - a(t) over `h` with p = `p0`, `pm`, `p1` at the start, middle and
/// end. Derived symbolically from the four stages (the x-row has no a1 term).
#[inline]
pub(crate) fn lin_coeffs(w2: f64, h: f64, p0: f64, pm: f64, p1: f64) -> Lin {
    let (w, q0, qm, q1) = (w2 * h * h, p0 * h, pm * h, p1 * h);
    let x0 = w / 6.0;
    let x2 = w / 24.0;
    let x3 = w * (x2 - 0.5) + 1.0;
    let x4 = qm / 12.0;
    let x5 = x4 - 1.0 / 3.0;
    let x6 = x2 + x5;
    let x7 = qm / 24.0 - 1.0 / 12.0;
    let x8 = -qm * x7 + x2 - 1.0 / 6.0;
    let x10 = w / 12.0;
    let x11 = x4 - 1.0 / 6.0;
    let x12 = qm * (-x11 - x2) + x10 - 1.0 / 6.0;
    let x13 = q1 * (qm * qm / 24.0 - x2) + x12;
    let x14 = qm / 6.0 - 2.0 / 3.0;
    Lin {
        xx: qm * (x0 - qm * x2) + x3,
        xv: (q0 * x8 + qm * x6 - x0 + 1.0) * h,
        xa0: x8 * h * h,
        xam: x5 * h * h,
        vx: (q1 * (qm * x7 - x2 + 1.0 / 6.0) - qm * x6 + x0 - 1.0) * w2 * h,
        vv: q0 * x13 + q1 * x12 + qm * (x0 + x14) + x3,
        va0: x13 * h,
        vam: (-q1 * x11 + x10 + x14) * h,
        va1: -h / 6.0,
    }
}

/// The sub-step map while the ideal damper's lag moves: p = p_cmd + (p_start - p_cmd) (1, eq, e) at
/// the three stage instants, so every entry of [`Lin`] is a polynomial of degree <= 4 in
/// D = (p_start - p_cmd) h. Its coefficients (derived symbolically from [`lin_coeffs`]) depend only on
/// the command and are computed when it changes; each sub-step then costs 20 multiply-adds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct LagPoly {
    xx: [f64; 3],
    xv: [f64; 4],
    xa0: [f64; 3],
    xam: [f64; 2],
    vx: [f64; 4],
    vv: [f64; 5],
    va0: [f64; 4],
    vam: [f64; 3],
    va1: f64,
}

/// [`LagPoly`] for the bed `w2`, sub-step `h`, commanded damping `pc` and lag decays `e` (full) and
/// `q` (half sub-step).
pub(crate) fn lag_poly(w2: f64, h: f64, pc: f64, e: f64, q: f64) -> LagPoly {
    let (w, pc) = (w2 * h * h, pc * h);
    let x0 = w / 6.0;
    let x2 = w / 24.0;
    let x3 = w * (x2 - 0.5) + 1.0;
    let x4 = w / 12.0;
    let x5 = q * q;
    let x6 = pc / 24.0;
    let x7 = x6 - 1.0 / 6.0;
    let x8 = pc / 12.0;
    let x9 = x8 - 0.25;
    let x10 = x6 - 1.0 / 12.0;
    let x12 = x2 - pc * x10 - 1.0 / 6.0;
    let x13 = x5 / 24.0;
    let x15 = x8 - 1.0 / 12.0;
    let x16 = x8 - 1.0 / 3.0;
    let x17 = q / 12.0;
    let x19 = pc * x7;
    let x20 = x19 + 0.5;
    let x22 = pc * x10 + 1.0 / 6.0;
    let x23 = q * x10;
    let x24 = e * x13;
    let x25 = x4 + pc * (x22 - x4) - 1.0 / 6.0;
    let x26 = e * (pc * pc / 24.0 - x2);
    let x27 = x8 - 1.0 / 6.0;
    let x28 = pc * x27 - x2 + 1.0 / 6.0;
    let x29 = e * x8;
    let (h2, hv) = (h * h, w2 * h);
    LagPoly {
        xx: [pc * (x0 - pc * x2) + x3, q * (x0 - pc * x4), -x2 * x5],
        xv: [
            (pc * (x4 - pc * x7 - 0.5) - x0 + 1.0) * h,
            (q * (x2 - pc * x9 - 1.0 / 3.0) + x12) * h,
            q * (1.0 / 12.0 - x8 - q * x10) * h,
            -x13 * h,
        ],
        xa0: [x12 * h2, -q * x15 * h2, -x13 * h2],
        xam: [x16 * h2, x17 * h2],
        vx: [
            (pc * (x20 - x4) + x0 - 1.0) * hv,
            (e * (x22 - x2) + q * (pc * x9 - x2 + 1.0 / 3.0)) * hv,
            q * (e * x15 + x23) * hv,
            x24 * hv,
        ],
        vv: [
            pc * (pc * (x20 - w / 8.0) + w / 3.0 - 1.0) + x3,
            e * x25 + q * (x0 + pc * (pc * x16 - x4 + 2.0 / 3.0) - 2.0 / 3.0) + x25,
            q * (e * x28 + q * (x19 + 1.0 / 6.0) + x28) + x26,
            q * (q * (e * x10 + x10) + x29),
            x24,
        ],
        va0: [x25 * h, (q * x28 + x26) * h, q * (x23 + x29) * h, x24 * h],
        vam: [(x4 - pc * x16 - 2.0 / 3.0) * h, -(e + q) * x27 * h, -e * x17 * h],
        va1: -h / 6.0,
    }
}

impl LagPoly {
    /// The sub-step map at D = (p_start - p_cmd) h.
    #[inline(always)]
    fn at(&self, d: f64) -> Lin {
        let p2 = |c: &[f64; 2]| c[0] + d * c[1];
        let p3 = |c: &[f64; 3]| c[0] + d * (c[1] + d * c[2]);
        let p4 = |c: &[f64; 4]| c[0] + d * (c[1] + d * (c[2] + d * c[3]));
        let p5 = |c: &[f64; 5]| c[0] + d * (c[1] + d * (c[2] + d * (c[3] + d * c[4])));
        Lin {
            xx: p3(&self.xx),
            xv: p4(&self.xv),
            xa0: p3(&self.xa0),
            xam: p2(&self.xam),
            vx: p4(&self.vx),
            vv: p5(&self.vv),
            va0: p4(&self.va0),
            vam: p3(&self.vam),
            va1: self.va1,
        }
    }
}

impl Lin {
    /// Apply the map to (x, v) with base accelerations at start, middle and end.
    #[inline(always)]
    fn step(&self, x: f64, v: f64, a0: f64, am: f64, a1: f64) -> (f64, f64) {
        let px = self.xa0 * a0 + self.xam * am;
        let pv = self.va0 * a0 + self.vam * am + self.va1 * a1;
        (self.xx * x + px + self.xv * v, self.vx * x + pv + self.vv * v)
    }
}

/// The constants of the linear bed at one physics step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Bed {
    /// w_n^2 = k / m, 1/s^2.
    pub(crate) w2: f64,
    /// w_n, rad/s.
    pub(crate) wn: f64,
    /// Physics sub-step, s.
    pub(crate) h: f64,
    /// Sub-steps per control period.
    pub(crate) n: usize,
}

/// `n` sub-steps of the linear map `c` at constant damping `p`, with the sensor poles (gains `kb`,
/// `km`) riding along when filtered. State: x_r, x_r', base pole, mass pole.
#[derive(Clone, Copy)]
struct ConstRun {
    c: Lin,
    w2: f64,
    p: f64,
    kb: f64,
    km: f64,
    n: usize,
}

impl ConstRun {
    #[inline(always)]
    fn run<const F: bool>(&self, acc: &[f64], s: [f64; 4]) -> [f64; 4] {
        let [mut x, mut v, mut fb, mut fm] = s;
        let Some(acc) = acc.get(..2 * self.n + 1) else { return s };
        let (c, w2, p, kb, km) = (&self.c, self.w2, self.p, self.kb, self.km);
        for i in 0..self.n {
            (x, v) = c.step(x, v, acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            if F {
                fb += kb * (acc[2 * i + 2] - fb);
                fm += km * (-(w2 * x + p * v) - fm);
            }
        }
        [x, v, fb, fm]
    }

    #[inline(always)]
    fn run_with(&self, filtered: bool, acc: &[f64], s: [f64; 4]) -> [f64; 4] {
        if filtered {
            self.run::<true>(acc, s)
        } else {
            self.run::<false>(acc, s)
        }
    }
}

/// Maps kept of each kind: enough for the four damping levels of N-R-S.
const MAPS: usize = 4;

/// A whole control period at constant damping p: s_end = M s + s0 U + c0 W.
#[derive(Debug, Clone, Default)]
pub(crate) struct PeriodMap {
    valid: bool,
    p: f64,
    key: (u64, usize),
    filtered: bool,
    m: [[f64; 4]; 4],
    u: [f64; 4],
    w: [f64; 4],
}

/// Terms kept of the lag maps' power series (degrees 0..=16).
const SERIES: usize = 17;
type Series = [f64; SERIES];

/// A whole control period while the lag relaxes towards p_cmd: M, U, W as power series in
/// D0 = (p_0 - p_cmd) h, evaluated to degree `deg`.
#[derive(Debug, Clone)]
pub(crate) struct LagMap {
    valid: bool,
    /// False when the series do not converge fast enough at this step size (the sub-steps run then).
    usable: bool,
    pc: f64,
    key: (u64, usize),
    filtered: bool,
    deg: usize,
    /// Lag decay over a whole period, e^N.
    decay_n: f64,
    m: [[Series; 4]; 4],
    u: [Series; 4],
    w: [Series; 4],
}

impl Default for LagMap {
    fn default() -> Self {
        Self {
            valid: false,
            usable: false,
            pc: f64::NAN,
            key: (0, 0),
            filtered: false,
            deg: 0,
            decay_n: 0.0,
            m: [[[0.0; SERIES]; 4]; 4],
            u: [[0.0; SERIES]; 4],
            w: [[0.0; SERIES]; 4],
        }
    }
}

/// c scaled to a polynomial in D0 when D = e_i D0: c_j e_i^j.
#[inline]
fn scaled<const K: usize>(c: &[f64; K], e_i: f64) -> [f64; K] {
    let mut out = *c;
    let mut p = 1.0;
    for o in out.iter_mut() {
        *o *= p;
        p *= e_i;
    }
    out
}

/// acc += short * s, truncated to the series length.
#[inline]
fn mul_add<const K: usize>(acc: &mut Series, short: &[f64; K], s: &Series) {
    for (j, &c) in short.iter().enumerate() {
        for (a, &b) in acc[j..].iter_mut().zip(s.iter()) {
            *a += c * b;
        }
    }
}

/// acc += short * a (a constant input).
#[inline]
fn add_input<const K: usize>(acc: &mut Series, short: &[f64; K], a: f64) {
    for (x, &c) in acc.iter_mut().zip(short) {
        *x += c * a;
    }
}

/// Horner evaluation of the first `deg` + 1 terms of `c` at `d`.
#[inline(always)]
fn eval(c: &Series, d: f64, deg: usize) -> f64 {
    let mut r = 0.0;
    for &ck in c[..=deg.min(SERIES - 1)].iter().rev() {
        r = r * d + ck;
    }
    r
}

/// The sub-step loop of the relaxing lag run on power series in D0 (see [`LagMap`]).
struct SeriesRun {
    lag: LagPoly,
    bed: Bed,
    pc: f64,
    e: f64,
    kb: f64,
    km: f64,
    filtered: bool,
}

impl SeriesRun {
    fn run(&self, acc: &[f64], s: [Series; 4]) -> [Series; 4] {
        let [mut x, mut v, mut fb, mut fm] = s;
        let Some(acc) = acc.get(..2 * self.bed.n + 1) else { return s };
        let (lp, w2, inv_h) = (&self.lag, self.bed.w2, 1.0 / self.bed.h);
        let mut ei = 1.0;
        for i in 0..self.bed.n {
            let (a0, am, a1) = (acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            let mut xn = [0.0; SERIES];
            let mut vn = [0.0; SERIES];
            mul_add(&mut xn, &scaled(&lp.xx, ei), &x);
            mul_add(&mut xn, &scaled(&lp.xv, ei), &v);
            add_input(&mut xn, &scaled(&lp.xa0, ei), a0);
            add_input(&mut xn, &scaled(&lp.xam, ei), am);
            mul_add(&mut vn, &scaled(&lp.vx, ei), &x);
            mul_add(&mut vn, &scaled(&lp.vv, ei), &v);
            add_input(&mut vn, &scaled(&lp.va0, ei), a0);
            add_input(&mut vn, &scaled(&lp.vam, ei), am);
            vn[0] += lp.va1 * a1;
            ei *= self.e;
            if self.filtered {
                fb.iter_mut().for_each(|b| *b -= self.kb * *b);
                fb[0] += self.kb * a1;
                // x'' at the sub-step end with p = pc + D0 e^(i+1) / h.
                for k in 0..SERIES {
                    let shifted = if k > 0 { vn[k - 1] } else { 0.0 };
                    let am_k = -(w2 * xn[k] + self.pc * vn[k] + ei * inv_h * shifted);
                    fm[k] += self.km * (am_k - fm[k]);
                }
            }
            (x, v) = (xn, vn);
        }
        [x, v, fb, fm]
    }
}

/// The ideal damper's integration state: cached sub-step maps and period maps.
#[derive(Debug, Clone)]
pub(crate) struct LinearCache {
    bed: Bed,
    /// The sub-step map at constant damping `const_p` (NaN: none yet).
    const_p: f64,
    const_lin: Lin,
    /// The lag polynomials for commanded damping `lag_pc` (NaN: none yet).
    lag_pc: f64,
    lag: LagPoly,
    maps: [PeriodMap; MAPS],
    next_map: usize,
    lag_maps: Vec<LagMap>,
    next_lag_map: usize,
    /// Damping of the previous period if it was constant, else NaN.
    prev_p: f64,
    /// Commanded damping of the previous period if the lag was moving, else NaN.
    prev_pc: f64,
}

impl LinearCache {
    /// For `bed`. Allocates the lag maps (off the RT path).
    pub(crate) fn new(bed: Bed) -> Self {
        Self {
            bed,
            const_p: f64::NAN,
            const_lin: Lin::default(),
            lag_pc: f64::NAN,
            lag: LagPoly::default(),
            maps: Default::default(),
            next_map: 0,
            lag_maps: vec![LagMap::default(); MAPS],
            next_lag_map: 0,
            prev_p: f64::NAN,
            prev_pc: f64::NAN,
        }
    }

    /// The sub-step map at constant damping `p`, cached.
    #[inline]
    fn lin_const(&mut self, p: f64) -> Lin {
        if p != self.const_p {
            self.const_lin = lin_coeffs(self.bed.w2, self.bed.h, p, p, p);
            self.const_p = p;
        }
        self.const_lin
    }

    /// The lag polynomials for commanded damping `pc`, cached.
    #[inline]
    fn lag_for(&mut self, d: &IdealDamper) -> LagPoly {
        if d.p_cmd != self.lag_pc {
            self.lag = lag_poly(self.bed.w2, self.bed.h, d.p_cmd, d.decay.0, d.decay.1);
            self.lag_pc = d.p_cmd;
        }
        self.lag
    }

    /// Set the damper's lag after a period that ended at excess damping `dd` (= (p - p_cmd) h); it
    /// lands on p_cmd once the excess is below rounding, so the constant-damping path takes over.
    #[inline]
    fn land(&self, d: &mut IdealDamper, dd: f64) {
        let pc = d.p_cmd;
        let p = pc + dd / self.bed.h;
        d.p = if (p - pc).abs() <= 1e-15 * (pc.abs() + self.bed.wn) { pc } else { p };
    }

    /// One control period sub-step by sub-step from (x, v); `acc` holds y'' at the 2N+1 evaluation
    /// points. Returns the new (x, v) and advances the damper's lag and the sink.
    #[inline]
    pub(crate) fn advance<S: SubstepSink>(
        &mut self,
        (x, v): (f64, f64),
        d: &mut IdealDamper,
        acc: &[f64],
        sink: &mut S,
    ) -> (f64, f64) {
        let Bed { w2, h, n, .. } = self.bed;
        let Some(acc) = acc.get(..2 * n + 1) else { return (x, v) };
        if d.p == d.p_cmd {
            let p = d.p;
            let (kb, km) = sink.gains();
            let (fb, fm) = sink.state();
            let r = ConstRun { c: self.lin_const(p), w2, p, kb, km, n };
            let out = r.run_with(S::ACTIVE, acc, [x, v, fb, fm]);
            sink.set_state(out[2], out[3]);
            (self.prev_p, self.prev_pc) = (p, f64::NAN);
            return (out[0], out[1]);
        }
        (self.prev_p, self.prev_pc) = (f64::NAN, d.p_cmd);
        let lag = self.lag_for(d);
        let (e, pc) = (d.decay.0, d.p_cmd);
        // The lag's excess damping times h, advanced exactly by the decay per sub-step.
        let mut dd = (d.p - pc) * h;
        let inv_h = 1.0 / h;
        let (mut x, mut v) = (x, v);
        for i in 0..n {
            (x, v) = lag.at(dd).step(x, v, acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            dd *= e;
            if S::ACTIVE {
                sink.push(acc[2 * i + 2], -(w2 * x + (pc + dd * inv_h) * v));
            }
        }
        self.land(d, dd);
        (x, v)
    }

    /// One control period through a period map, for an excitation on its fast path (`key` names the
    /// drive and segment, `anchor` is (s0, c0)). `None`, with nothing changed, when no map fits and
    /// the command has only just changed: the caller then runs [`LinearCache::advance`].
    /// `scratch` holds at least 2N+1 values.
    #[inline]
    #[allow(clippy::too_many_arguments)] // one call site; the pieces are distinct borrows of the rig
    pub(crate) fn advance_map<S: SubstepSink>(
        &mut self,
        (x, v): (f64, f64),
        d: &mut IdealDamper,
        key: (u64, usize),
        (s0, c0): (f64, f64),
        drive: &BaseDrive,
        scratch: &mut [f64],
        sink: &mut S,
    ) -> Option<(f64, f64)> {
        if scratch.len() < 2 * self.bed.n + 1 {
            return None;
        }
        let (fb, fm) = sink.state();
        let s = [x, v, fb, fm];
        let out = if d.p == d.p_cmd {
            let p = d.p;
            let fits = |m: &PeriodMap| m.valid && m.p == p && m.key == key && m.filtered == S::ACTIVE;
            let i = match self.maps.iter().position(fits) {
                Some(i) => i,
                None if self.prev_p == p => {
                    let i = self.next_map;
                    self.next_map = (i + 1) % MAPS;
                    self.maps[i] = self.build_map(p, key, drive, scratch, sink.gains(), S::ACTIVE);
                    i
                }
                None => return None,
            };
            let m = &self.maps[i];
            let dim = if S::ACTIVE { 4 } else { 2 };
            let mut out = s;
            for (o, (row, (u, w))) in out.iter_mut().zip(m.m.iter().zip(m.u.iter().zip(&m.w))).take(dim) {
                *o = row[..dim].iter().zip(&s).map(|(a, b)| a * b).sum::<f64>() + (s0 * u + c0 * w);
            }
            out
        } else {
            let pc = d.p_cmd;
            let fits = |m: &LagMap| m.valid && m.pc == pc && m.key == key && m.filtered == S::ACTIVE;
            let i = match self.lag_maps.iter().position(fits) {
                Some(i) => i,
                None if self.prev_pc == pc => {
                    let i = self.next_lag_map;
                    self.next_lag_map = (i + 1) % self.lag_maps.len();
                    self.build_lag_map(i, d, key, drive, scratch, sink.gains(), S::ACTIVE);
                    i
                }
                None => return None,
            };
            let m = &self.lag_maps[i];
            if !m.usable {
                return None;
            }
            let dd0 = (d.p - pc) * self.bed.h;
            let dim = if S::ACTIVE { 4 } else { 2 };
            let mut out = s;
            for (o, (row, (u, w))) in out.iter_mut().zip(m.m.iter().zip(m.u.iter().zip(&m.w))).take(dim) {
                let lin: f64 = row[..dim].iter().zip(&s).map(|(a, b)| eval(a, dd0, m.deg) * b).sum();
                *o = lin + (s0 * eval(u, dd0, m.deg) + c0 * eval(w, dd0, m.deg));
            }
            let decay_n = m.decay_n;
            self.land(d, dd0 * decay_n);
            out
        };
        if S::ACTIVE {
            sink.set_state(out[2], out[3]);
        }
        Some((out[0], out[1]))
    }

    /// Build a constant-damping period map by running the sub-step loop on basis states and inputs.
    fn build_map(
        &mut self,
        p: f64,
        key: (u64, usize),
        drive: &BaseDrive,
        scratch: &mut [f64],
        (kb, km): (f64, f64),
        filtered: bool,
    ) -> PeriodMap {
        let r = ConstRun { c: self.lin_const(p), w2: self.bed.w2, p, kb, km, n: self.bed.n };
        let run = |acc: &[f64], s: [f64; 4]| r.run_with(filtered, acc, s);
        let dim = if filtered { 4 } else { 2 };
        let mut map = PeriodMap { valid: true, p, key, filtered, ..PeriodMap::default() };
        scratch.fill(0.0);
        for k in 0..dim {
            let mut e = [0.0; 4];
            e[k] = 1.0;
            for (row, value) in map.m.iter_mut().zip(run(scratch, e)) {
                row[k] = value;
            }
        }
        drive.basis(key.1, 0, scratch);
        map.u = run(scratch, [0.0; 4]);
        drive.basis(key.1, 1, scratch);
        map.w = run(scratch, [0.0; 4]);
        map
    }

    /// Build lag map `slot` for the damper's command by running the series loop on basis states and
    /// inputs, then find the degree the series need.
    #[allow(clippy::too_many_arguments)] // private helper of `advance_map`
    fn build_lag_map(
        &mut self,
        slot: usize,
        d: &IdealDamper,
        key: (u64, usize),
        drive: &BaseDrive,
        scratch: &mut [f64],
        (kb, km): (f64, f64),
        filtered: bool,
    ) {
        let run = SeriesRun { lag: self.lag_for(d), bed: self.bed, pc: d.p_cmd, e: d.decay.0, kb, km, filtered };
        let dim = if filtered { 4 } else { 2 };
        let m = &mut self.lag_maps[slot];
        *m = LagMap { valid: true, pc: d.p_cmd, key, filtered, ..LagMap::default() };
        scratch.fill(0.0);
        for k in 0..dim {
            let mut s = [[0.0; SERIES]; 4];
            s[k][0] = 1.0;
            for (row, value) in m.m.iter_mut().zip(run.run(scratch, s)) {
                row[k] = value;
            }
        }
        let zero = [[0.0; SERIES]; 4];
        drive.basis(key.1, 0, scratch);
        m.u = run.run(scratch, zero);
        drive.basis(key.1, 1, scratch);
        m.w = run.run(scratch, zero);
        m.decay_n = (0..self.bed.n).fold(1.0, |acc, _| acc * d.decay.0);
        // The excess damping never exceeds the damper's range, so |D0| <= p_max h.
        let dmax = d.p_max() * self.bed.h;
        let need = |c: &Series| {
            let mut terms = [0.0; SERIES];
            let mut pw = 1.0;
            for (t, &ck) in terms.iter_mut().zip(c) {
                *t = (ck * pw).abs();
                pw *= dmax;
            }
            let scale: f64 = terms.iter().sum();
            terms.iter().rposition(|&t| t > 1e-18 * scale).unwrap_or(0)
        };
        let entries = m.m[..dim].iter().flat_map(|r| r[..dim].iter()).chain(&m.u[..dim]).chain(&m.w[..dim]);
        m.deg = entries.map(need).max().unwrap_or(0);
        m.usable = m.deg < SERIES - 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stage-by-stage RK4 of the linear bed, the reference for the affine map.
    fn rk4_direct(w2: f64, h: f64, p: [f64; 3], a: [f64; 3], x: f64, v: f64) -> (f64, f64) {
        let f = |p: f64, a: f64, x: f64, v: f64| -w2 * x - p * v - a;
        let k1 = f(p[0], a[0], x, v);
        let (x2, v2) = (x + h / 2.0 * v, v + h / 2.0 * k1);
        let k2 = f(p[1], a[1], x2, v2);
        let (x3, v3) = (x + h / 2.0 * v2, v + h / 2.0 * k2);
        let k3 = f(p[1], a[1], x3, v3);
        let (x4, v4) = (x + h * v3, v + h * k3);
        let k4 = f(p[2], a[2], x4, v4);
        (x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4), v + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4))
    }

    #[test]
    fn affine_map_equals_stagewise_rk4() {
        let cases = [
            (1666.7, 5e-5, [0.0, 0.0, 0.0]),
            (1666.7, 5e-5, [65.3, 65.3, 65.3]),
            (1666.7, 5e-5, [65.3, 40.1, 20.7]),
            (3.0e5, 1e-3, [900.0, 500.0, 10.0]), // coarse step: every polynomial term matters
        ];
        for (w2, h, p) in cases {
            let c = lin_coeffs(w2, h, p[0], p[1], p[2]);
            for (x, v, a) in [
                (1e-3, 0.0, [0.0; 3]),
                (0.0, 0.2, [0.0; 3]),
                (0.0, 0.0, [3.0, -2.0, 7.0]),
                (2e-3, -0.1, [1.0, 2.0, 3.0]),
            ] {
                let (xe, ve) = rk4_direct(w2, h, p, a, x, v);
                let (xg, vg) = c.step(x, v, a[0], a[1], a[2]);
                let sx = xe.abs().max(1e-9);
                let sv = ve.abs().max(1e-9);
                assert!((xg - xe).abs() < 1e-12 * sx.max(1e-3), "x {xg} vs {xe} for {w2} {h} {p:?}");
                assert!((vg - ve).abs() < 1e-12 * sv.max(1e-3), "v {vg} vs {ve} for {w2} {h} {p:?}");
            }
        }
    }

    #[test]
    fn lag_polynomials_equal_the_direct_map() {
        let (w2, h) = (1666.7, 5e-5);
        for (pc, e, q) in [(65.3, 0.9885, 0.9885f64.sqrt()), (0.0, 0.9, 0.9f64.sqrt()), (130.6, 0.25, 0.5)] {
            let lp = lag_poly(w2, h, pc, e, q);
            for dp in [0.0, 65.3, -65.3, 20.0, 1e-3] {
                let got = lp.at(dp * h);
                let want = lin_coeffs(w2, h, pc + dp, pc + dp * q, pc + dp * e);
                let g = [got.xx, got.xv, got.xa0, got.xam, got.vx, got.vv, got.va0, got.vam, got.va1];
                let w = [want.xx, want.xv, want.xa0, want.xam, want.vx, want.vv, want.va0, want.vam, want.va1];
                for (k, (a, b)) in g.iter().zip(&w).enumerate() {
                    assert!((a - b).abs() <= 1e-13 * b.abs().max(1e-30), "entry {k}: {a} vs {b} (pc {pc} dp {dp})");
                }
            }
        }
    }
}

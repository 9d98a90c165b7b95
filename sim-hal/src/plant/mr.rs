//! Classic RK4 of the bed with the algebraic MR damper, arranged for latency.
//!
//! The stage derivative is x_r'' = -(k x + c v + f tanh(g v + s sgn x)) / m - y'' with c, f the
//! viscous and friction coefficients at the stage instant. Evaluated as written, each stage's tanh
//! waits on a chain of six multiply/adds after the previous stage's tanh, and the period is bound by
//! that latency (40 stages back to back), not by arithmetic. Here every stage value is split into a
//! part known before the previous stage's tanh T and a multiple of T:
//!
//! ```text
//! k_i = L_i - M T_i,           L_i = -(k x_i + c v_i) / m - y'',  M = f / m
//! v_(i+1) = V - dt M T_i,      V = v + dt L_i
//! w_(i+1) = W - G T_i,         W = 16 g V + 16 s sgn x_(i+1),  G = 16 g dt M
//! ```
//!
//! (w = 16 u is the tanh argument pre-scaled for the table), so one multiply-add separates T_i from
//! the next argument and the L, V and x updates run in parallel with the next tanh. Two more things
//! come off that chain ([`stage_tanh`]): a stage whose W clears the saturation by more than G is +/-1
//! without waiting for T_i (most stages when the stroke velocity is large), and otherwise the table
//! row is fetched from W, ahead of T_i. The sub-step's end is handled the same way with the next
//! sub-step's first stage, whose tanh is that of the end state: one tanh per stage, 4 per sub-step,
//! and the force at every sub-step end (the accelerometer pole input and the period's final force)
//! comes for free. The end velocity's h/6 (k1 + 2 k2 + 2 k3) is formed from the stage velocities,
//! (v2 + 2 v3 + v4 - 4 v) / 3, so k1..k3 are never formed. This is the stage-by-stage RK4 reassociated: `mr_fast_rk4_matches_stagewise` in the
//! tests holds it to the plain form with the libm-grade tanh (force within 1e-10 N).

use super::{Plant, SubstepSink};
use crate::damper::mr::sgn_times;
use crate::damper::MrDamper;
use crate::fast_tanh::{TanhTable, W_SAT};

const THIRD: f64 = 1.0 / 3.0;

/// A stage's tanh(w / 16) with w = big_w - gamma t_prev, t_prev in [-1, 1] the previous stage's tanh
/// and 0 <= gamma (<= 1/2 when `AHEAD`). big_w and gamma are known early, t_prev late.
///
/// - When |big_w| clears the saturation by more than gamma (and a margin far above the rounding of w)
///   the value is +/-1 whatever t_prev is (what [`TanhTable::eval16`] gives there, within 2.5e-14 of
///   tanh), without waiting for t_prev. The branch is predictable (it flips a few times per excitation cycle), so saturated
///   stages drop out of the tanh-to-tanh dependency chain.
/// - Otherwise, with `AHEAD`, the table row is picked from big_w (|w| is within gamma <= 1/2 of |big_w|)
///   so the look-up runs ahead and only one multiply-add, the polynomial and a sign flip wait for
///   t_prev ([`TanhTable::ahead`]).
#[inline(always)]
fn stage_tanh<const AHEAD: bool>(tab: &TanhTable, big_w: f64, gamma: f64, t_prev: f64) -> f64 {
    if big_w.abs() >= W_SAT + 1e-6 + gamma {
        1.0f64.copysign(big_w)
    } else if AHEAD {
        tab.ahead(big_w, gamma).eval(t_prev)
    } else {
        tab.eval16(big_w - gamma * t_prev)
    }
}

impl Plant {
    /// One control period with the MR damper; returns the damper force at the end, N. `acc` holds y''
    /// at the 2N+1 evaluation points. Not inlined: a call is nothing next to the period's cost, and
    /// it keeps `SimRig::write` small enough to inline on the ideal damper's fast path.
    #[inline(never)]
    pub(crate) fn advance_mr<S: SubstepSink>(&mut self, d: &mut MrDamper, acc: &[f64], sink: &mut S) -> f64 {
        // The largest gamma of any stage: 16 g h f_max / m.
        if d.g16 * self.h * d.fric_max() * self.inv_m <= 0.5 {
            self.advance_mr_with::<true, S>(d, acc, sink)
        } else {
            self.advance_mr_with::<false, S>(d, acc, sink)
        }
    }

    #[inline(always)]
    fn advance_mr_with<const AHEAD: bool, S: SubstepSink>(
        &mut self,
        d: &mut MrDamper,
        acc: &[f64],
        sink: &mut S,
    ) -> f64 {
        let n = self.n_sub;
        let (mut x, mut v) = (self.x, self.v);
        let Some(acc) = acc.get(..2 * n + 1) else { return d.force_now(x, v) };
        let (k, inv_m, h) = (self.k, self.inv_m, self.h);
        let (hh, h6, kk) = (0.5 * h, h / 6.0, self.k * self.inv_m);
        let (g16, s16, tab) = (d.g16, d.s16, d.table);
        // tanh at the start state: the last period's end value if the state is still that one.
        let mut t1 = if d.end.0.to_bits() == x.to_bits() && d.end.1.to_bits() == v.to_bits() {
            d.end.2
        } else {
            d.tanh_at(x, v)
        };
        let mut force = {
            let (c, f) = d.coeffs(d.lag.f);
            c * v + f * t1
        };
        for i in 0..n {
            let (a0, am, a1) = (acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            // Coefficients per unit mass at the stage instants (the lag's own chain, off the path).
            let [i0, im, i1] = d.lag.stages();
            let ((c0, f0), (cm, fm), (c1, f1)) = (d.coeffs(i0), d.coeffs(im), d.coeffs(i1));
            let (d0, dm, d1) = (c0 * inv_m, cm * inv_m, c1 * inv_m);
            let (m0, mm, m1) = (f0 * inv_m, fm * inv_m, f1 * inv_m);
            let (p2, p3, p4, pn) = (hh * m0, hh * mm, h * mm, h6 * m1);
            // Stage 2 at (x + h/2 v, v + h/2 k1), k1 = -(kk x + d0 v + a0) - m0 t1.
            let x2 = x + hh * v;
            let big_v = (v - hh * (kk * x + a0)) - hh * d0 * v;
            let t2 = stage_tanh::<AHEAD>(tab, g16 * big_v + sgn_times(x2, s16), g16 * p2, t1);
            let v2 = big_v - p2 * t1;
            // Stage 3 at (x + h/2 v2, v + h/2 k2).
            let x3 = x + hh * v2;
            let big_v = (v - hh * (kk * x2 + am)) - hh * dm * v2;
            let t3 = stage_tanh::<AHEAD>(tab, g16 * big_v + sgn_times(x3, s16), g16 * p3, t2);
            let v3 = big_v - p3 * t2;
            // Stage 4 at (x + h v3, v + h k3).
            let x4 = x + h * v3;
            let big_v = (v - h * (kk * x3 + am)) - h * dm * v3;
            let t4 = stage_tanh::<AHEAD>(tab, g16 * big_v + sgn_times(x4, s16), g16 * p4, t3);
            let v4 = big_v - p4 * t3;
            // The end, and tanh there (the next sub-step's stage 1). v2 = v + h/2 k1, v3 = v + h/2 k2 and
            // v4 = v + h k3 give h/6 (k1 + 2 k2 + 2 k3) = (v2 + 2 v3 + v4 - 4 v) / 3 without the k's.
            let xn = (x + h6 * (v + 2.0 * v2 + 2.0 * v3)) + h6 * v4;
            let big_v = (v + THIRD * ((v2 + 2.0 * v3 + v4) - 4.0 * v) - h6 * (kk * x4 + a1)) - h6 * d1 * v4;
            t1 = stage_tanh::<AHEAD>(tab, g16 * big_v + sgn_times(xn, s16), g16 * pn, t4);
            let vn = big_v - pn * t4;
            d.lag.advance();
            (x, v) = (xn, vn);
            // The end force uses the end coefficients, i.e. the next sub-step's stage-1 ones.
            force = c1 * v + f1 * t1;
            if S::ACTIVE {
                sink.push(a1, -(k * x + force) * inv_m);
            }
        }
        self.x = x;
        self.v = v;
        d.end = (x, v, t1);
        force
    }
}

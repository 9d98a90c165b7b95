//! Classic RK4 of the bed with the Bouc-Wen damper, arranged for latency.
//!
//! Within a sub-step the Bouc-Wen force is affine in the plant state, F = a + b v + c x with (a, b, c)
//! at the three stage instants ([`crate::damper::BoucWenDamper`]), so each stage velocity is a known
//! part minus one multiple of the previous stage velocity:
//!
//! ```text
//! v_(i+1) = (v - dt (K x_i + O)) - dt B v_i,    K = (k + c) / m,  B = b / m,  O = a / m + y''
//! ```
//!
//! one multiply-add per stage on the chain instead of the six of the plain form. The same RK4,
//! reassociated: `bouc_wen_update_matches_previous` in the tests holds it to the stage-by-stage form.

use super::{Plant, SubstepSink};
use crate::damper::{BoucWenDamper, NonlinearForce};

const THIRD: f64 = 1.0 / 3.0;

impl Plant {
    /// One control period with the Bouc-Wen damper; returns the damper force at the end, N. `acc`
    /// holds y'' at the 2N+1 evaluation points. Not inlined, like `advance_mr`.
    #[inline(never)]
    pub(crate) fn advance_bouc_wen<S: SubstepSink>(&mut self, d: &mut BoucWenDamper, acc: &[f64], sink: &mut S) -> f64 {
        let n = self.n_sub;
        let (mut x, mut v) = (self.x, self.v);
        let Some(acc) = acc.get(..2 * n + 1) else { return d.force_now(x, v) };
        let (k, inv_m, h) = (self.k, self.inv_m, self.h);
        let (hh, h6) = (0.5 * h, h / 6.0);
        for i in 0..n {
            let (a0, am, a1) = (acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            d.begin_substep();
            let [[fa0, fb0, fc0], [fam, fbm, fcm], [fa1, fb1, fc1]] = d.stages();
            let (k0, km, k1) = ((k + fc0) * inv_m, (k + fcm) * inv_m, (k + fc1) * inv_m);
            let (b0, bm, b1) = (fb0 * inv_m, fbm * inv_m, fb1 * inv_m);
            let (o0, om, o1) = (fa0 * inv_m + a0, fam * inv_m + am, fa1 * inv_m + a1);
            // Stage derivatives are -(K x_i + B v_i + O).
            let x2 = x + hh * v;
            let v2 = (v - hh * (k0 * x + o0)) - hh * b0 * v;
            let x3 = x + hh * v2;
            let v3 = (v - hh * (km * x2 + om)) - hh * bm * v2;
            let x4 = x + h * v3;
            let v4 = (v - h * (km * x3 + om)) - h * bm * v3;
            // h/6 (k1 + 2 k2 + 2 k3) = (v2 + 2 v3 + v4 - 4 v) / 3 from the stage velocities.
            let xn = (x + h6 * (v + 2.0 * v2 + 2.0 * v3)) + h6 * v4;
            let vn = (v + THIRD * ((v2 + 2.0 * v3 + v4) - 4.0 * v) - h6 * (k1 * x4 + o1)) - h6 * b1 * v4;
            d.end_substep(x, v, xn, vn);
            (x, v) = (xn, vn);
            if S::ACTIVE {
                sink.push(a1, -(k * x + d.force_now(x, v)) * inv_m);
            }
        }
        self.x = x;
        self.v = v;
        d.force_now(x, v)
    }
}

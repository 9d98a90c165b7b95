//! A fast, deterministic tanh for the MR damper's force law.
//!
//! tanh is odd, so only |u| is tabulated. Row k (k = 0 ..= 257) holds tanh(u) around the centre
//! u = k / 16 as a degree-7 polynomial in the offset t = 16 |u| - k, interpolated at the Chebyshev
//! nodes of t in [-1, 1] (near-minimax; neighbouring rows overlap by half). Beyond |u| = 16 the value
//! is +/-1, where 1 - tanh(16) = 2.5e-14. The maximum absolute error over the whole real line is
//! 5.6e-14 (`fast_tanh_matches_libm` checks it on a dense grid against `f64::tanh`), so the MR force
//! (f0 + f1 I) tanh(...) moves by at most 19 N x 5.6e-14 = 1.1e-12 N at 0.4 A.
//!
//! An evaluation ([`TanhTable::eval16`]) is branch-free: an abs, the 2^52 rounding trick for the row
//! and the offset, one 64-byte row (one cache line; the table is 16.5 KiB), an Estrin evaluation (three
//! levels of multiply-adds), a select for the saturation and a copysign. No division, no libm call,
//! no float-to-int cast. The table is built once (from `f64::tanh`, so the same bits on one platform)
//! and reached through a `&'static` kept by its user, so an evaluation does no `OnceLock` check.
//!
//! Because the rows are fitted over |t| <= 1, a row chosen from an estimate of the argument serves any
//! argument within 1/2 of it ([`TanhTable::ahead`] and [`Ahead::eval`]): a caller computing
//! w = big_w - gamma t with big_w and gamma known early, t late and |gamma t| <= 1/2 fetches the row
//! and prepares the offset early, so only one multiply-add, the polynomial and a sign flip wait for t.
//!
//! Arguments are taken pre-scaled, w = 16 u, so a caller that computes u as a linear combination can
//! fold the 16 into its constants (exact: 16 is a power of two).

/// Rows per unit of u.
pub(crate) const SCALE: f64 = 16.0;
/// Rows: centres 0, 1/16, ..., 257/16 (the last one only serves offsets from the one before).
const ROWS: usize = 258;
/// |w| from which the value is +/-1 (|u| >= 16).
pub(crate) const W_SAT: f64 = 256.0;
/// The sign bit of an f64.
const SIGN: u64 = 1 << 63;
/// 1.5 2^52: adding and subtracting it rounds a value in [0, 2^51) to the nearest integer.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// One row's coefficients c0..c7 of the polynomial in t, one cache line, stored in the order
/// c0 c4 c1 c5 c2 c6 c3 c7 so the pairs an Estrin evaluation combines sit side by side (the compiler
/// can evaluate (c0 + c1 t, c4 + c5 t) and (c2 + c3 t, c6 + c7 t) as two-lane vectors of loads).
#[derive(Debug, Clone, Copy, Default)]
#[repr(align(64))]
pub(crate) struct Row([f64; 8]);

impl Row {
    /// The polynomial at offset t.
    #[inline(always)]
    fn poly(&self, t: f64) -> f64 {
        let c = &self.0;
        let t2 = t * t;
        let t4 = t2 * t2;
        let p01 = c[0] + c[2] * t;
        let p45 = c[1] + c[3] * t;
        let p23 = c[4] + c[6] * t;
        let p67 = c[5] + c[7] * t;
        let q0 = p01 + p23 * t2;
        let q1 = p45 + p67 * t2;
        q0 + q1 * t4
    }
}

/// The interpolation table.
pub(crate) struct TanhTable {
    rows: [Row; ROWS],
}

impl std::fmt::Debug for TanhTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TanhTable").field("rows", &ROWS).finish_non_exhaustive()
    }
}

/// The shared table (built on first use; fetch it outside the RT path and keep the reference).
pub(crate) fn table() -> &'static TanhTable {
    static T: std::sync::OnceLock<TanhTable> = std::sync::OnceLock::new();
    T.get_or_init(TanhTable::build)
}

/// A row fetched, and an offset prepared, for w = big_w - gamma t before t is known (see
/// [`TanhTable::ahead`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ahead<'a> {
    row: &'a Row,
    /// |big_w| - k, k the row's centre (round(|big_w|)).
    t0: f64,
    /// gamma sgn(big_w).
    gs: f64,
    /// The sign bit of big_w.
    sign: u64,
}

impl Ahead<'_> {
    /// tanh(w / 16) for w = big_w - gamma t: one multiply-add, the polynomial and a sign flip.
    #[inline(always)]
    pub(crate) fn eval(self, t: f64) -> f64 {
        // s w = |big_w| - gamma s t with s = sgn(big_w), and tanh(w / 16) = s tanh(s w / 16); s w can
        // be negative only on row 0, whose polynomial is odd.
        f64::from_bits(self.row.poly(self.t0 - self.gs * t).to_bits() ^ self.sign)
    }
}

impl TanhTable {
    fn build() -> TanhTable {
        let mut rows = [Row::default(); ROWS];
        for (k, row) in rows.iter_mut().enumerate() {
            let mut c = chebyshev_fit(|t| ((k as f64 + t) / SCALE).tanh());
            if k == 0 {
                // The centre row is odd: drop the even terms (rounding noise) so tanh(+/-0) = +/-0.
                for c in c.iter_mut().step_by(2) {
                    *c = 0.0;
                }
            }
            row.0 = [c[0], c[4], c[1], c[5], c[2], c[6], c[3], c[7]];
        }
        TanhTable { rows }
    }

    /// Prepare tanh((big_w - gamma t) / 16) for a t known later, given |gamma t| <= 1/2 and
    /// |big_w| < 256.5 (so the row of |big_w| serves every such argument); [`Ahead::eval`] finishes it.
    #[inline(always)]
    pub(crate) fn ahead(&self, big_w: f64, gamma: f64) -> Ahead<'_> {
        let a = big_w.abs();
        let y = a + ROUND;
        // The low bits of y are round(a) for a < 2^31; the clamp only keeps an out-of-contract
        // argument in bounds (and there the offset stays small, so the value stays near +/-1).
        let k = (y.to_bits() as u32 as usize).min(ROWS - 1);
        let sign = big_w.to_bits() & SIGN;
        let s = f64::from_bits(1.0f64.to_bits() | sign);
        Ahead { row: &self.rows[k], t0: a - (y - ROUND), gs: gamma * s, sign }
    }

    /// tanh(w / 16), any w.
    #[inline(always)]
    pub(crate) fn eval16(&self, w: f64) -> f64 {
        let a = w.abs();
        let y = a + ROUND;
        let t = a - (y - ROUND);
        // The low bits of y are round(a) for a < 2^31. NaN gives row 0 (and NaN out, through t);
        // a huge or infinite a gives some row, and the select below overrides it.
        let k = (y.to_bits() as u32 as usize).min(ROWS - 1);
        let r = self.rows[k].poly(t);
        let r = if a >= W_SAT { 1.0 } else { r }; // NaN keeps r (NaN)
        r.copysign(w)
    }

    /// tanh(u).
    #[cfg(test)]
    pub(crate) fn tanh(&self, u: f64) -> f64 {
        self.eval16(SCALE * u)
    }
}

/// Monomial coefficients in t of the degree-7 interpolant of `f` on t in [-1, 1] at the eight
/// Chebyshev nodes.
fn chebyshev_fit(f: impl Fn(f64) -> f64) -> [f64; 8] {
    const N: usize = 8;
    let theta = |k: usize| (2 * k + 1) as f64 * std::f64::consts::PI / (2 * N) as f64;
    let fk: [f64; N] = std::array::from_fn(|k| f(theta(k).cos()));
    // Chebyshev coefficients.
    let mut a: [f64; N] =
        std::array::from_fn(|j| 2.0 / N as f64 * (0..N).map(|k| fk[k] * (j as f64 * theta(k)).cos()).sum::<f64>());
    a[0] *= 0.5;
    // T_j as monomials, by T_j = 2 t T_(j-1) - T_(j-2).
    let mut tj = [[0.0f64; N]; N];
    tj[0][0] = 1.0;
    tj[1][1] = 1.0;
    for j in 2..N {
        for m in 0..N {
            tj[j][m] = if m > 0 { 2.0 * tj[j - 1][m - 1] } else { 0.0 } - tj[j - 2][m];
        }
    }
    let mut b = [0.0f64; N];
    for j in 0..N {
        for m in 0..N {
            b[m] += a[j] * tj[j][m];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Max absolute error below 6e-14 on a dense grid over [-25, 25] (step 1e-5, offset so the grid
    /// does not sit on the row edges), on every row edge and centre, and at the special points.
    #[test]
    fn fast_tanh_matches_libm() {
        let t = table();
        let mut worst = 0.0f64;
        for k in -2_500_000..=2_500_000 {
            let u = k as f64 * 1e-5 + 3.3e-7;
            worst = worst.max((t.tanh(u) - u.tanh()).abs());
        }
        for k in -600..=600 {
            let u = k as f64 / 32.0;
            worst = worst.max((t.tanh(u) - u.tanh()).abs());
        }
        assert!(worst < 6e-14, "worst absolute error {worst}");
        assert_eq!(t.tanh(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(t.tanh(-0.0).to_bits(), (-0.0f64).to_bits());
        for (u, want) in [(16.0, 1.0), (-20.0, -1.0), (1e300, 1.0), (f64::INFINITY, 1.0), (f64::NEG_INFINITY, -1.0)] {
            assert_eq!(t.tanh(u), want, "tanh({u})");
        }
        assert!(t.tanh(f64::NAN).is_nan());
        // Exactly odd.
        for k in 0..20_000 {
            let u = k as f64 * 1.01e-3;
            assert_eq!(t.tanh(-u).to_bits(), (-t.tanh(u)).to_bits());
        }
    }

    /// A row prepared from big_w serves w = big_w - gamma t for every |gamma t| <= 1/2, across zero and
    /// up to the saturation, to the same 6e-14.
    #[test]
    fn rows_ahead_serve_offset_arguments() {
        let t = table();
        let mut worst = 0.0f64;
        for k in -25_640..=25_640 {
            let big_w = k as f64 * 0.01 + 3.7e-4; // w units, so |u| up to 16.03
            for gamma in [0.0, 0.1, 0.37, 0.5] {
                let ahead = t.ahead(big_w, gamma);
                for j in -10..=10 {
                    let late = j as f64 * 0.1;
                    let want = ((big_w - gamma * late) / SCALE).tanh();
                    worst = worst.max((ahead.eval(late) - want).abs());
                }
            }
        }
        assert!(worst < 6e-14, "worst absolute error {worst}");
        assert_eq!(t.ahead(0.0, 0.5).eval(0.0).to_bits(), 0.0f64.to_bits());
    }
}

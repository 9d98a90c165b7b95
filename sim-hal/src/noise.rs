//! Deterministic Gaussian noise for the sensor models.
//!
//! The generator is `Xoshiro256PlusPlus::seed_from_u64(seed)` (rand_xoshiro 0.6, which expands the u64
//! with SplitMix64). Normals come from the ziggurat of Marsaglia & Tsang (2000, "The ziggurat method for
//! generating random variables", J. Stat. Softw. 5(8)) with 128 layers on 64-bit integers: about 98.8 %
//! of draws cost one `next_u64`, a compare and a multiply; the rest take the wedge or tail branch (libm
//! `exp` / `ln`). The tables are computed once, from the paper's constants. Everything is fixed-order
//! integer and IEEE arithmetic plus libm on rare branches, so the same seed gives the same bits on the
//! same platform. The draw order is fixed by the caller (see `sensors`).

use rand::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Layers of the ziggurat.
const LAYERS: usize = 128;
/// Right edge of the base layer (the tail starts here).
const R: f64 = 3.442_619_855_899;
/// Area of each layer.
const V: f64 = 9.912_563_035_262_17e-3;
/// 2^63: the scale of the signed 64-bit draw.
const M: f64 = 9_223_372_036_854_775_808.0;

/// Layer tables: acceptance bounds `k`, widths `w` (per unit of the draw) and densities `f`.
struct Tables {
    k: [u64; LAYERS],
    w: [f64; LAYERS],
    f: [f64; LAYERS],
}

fn tables() -> &'static Tables {
    static T: std::sync::OnceLock<Tables> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let mut t = Tables { k: [0; LAYERS], w: [0.0; LAYERS], f: [0.0; LAYERS] };
        let mut dn = R;
        let mut tn = dn;
        let q = V / (-0.5 * dn * dn).exp();
        t.k[0] = (dn / q * M) as u64;
        t.k[1] = 0;
        t.w[0] = q / M;
        t.w[LAYERS - 1] = dn / M;
        t.f[0] = 1.0;
        t.f[LAYERS - 1] = (-0.5 * dn * dn).exp();
        for i in (1..LAYERS - 1).rev() {
            dn = (-2.0 * (V / dn + (-0.5 * dn * dn).exp()).ln()).sqrt();
            t.k[i + 1] = (dn / tn * M) as u64;
            tn = dn;
            t.f[i] = (-0.5 * dn * dn).exp();
            t.w[i] = dn / M;
        }
        t
    })
}

/// A seeded N(0, 1) source.
#[derive(Clone)]
pub(crate) struct Gaussian {
    rng: Xoshiro256PlusPlus,
    /// The shared tables, fetched once here (built off the RT path) so a draw does no `OnceLock` check.
    t: &'static Tables,
}

impl std::fmt::Debug for Gaussian {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gaussian").field("rng", &self.rng).finish_non_exhaustive()
    }
}

impl Gaussian {
    /// A generator seeded from `seed`.
    pub(crate) fn new(seed: u64) -> Self {
        Self { rng: Xoshiro256PlusPlus::seed_from_u64(seed), t: tables() }
    }

    /// Uniform in (0, 1].
    #[inline]
    fn uniform(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// The next standard normal value.
    #[inline(always)]
    pub(crate) fn next(&mut self) -> f64 {
        let t = self.t;
        let hz = self.rng.next_u64() as i64;
        let iz = (hz as usize) & (LAYERS - 1);
        if hz.unsigned_abs() < t.k[iz] {
            return hz as f64 * t.w[iz];
        }
        self.slow(hz, iz)
    }

    /// Wedge and tail of the ziggurat (about 1.2 % of draws).
    #[cold]
    fn slow(&mut self, mut hz: i64, mut iz: usize) -> f64 {
        let t = self.t;
        loop {
            let x = hz as f64 * t.w[iz];
            if iz == 0 {
                // Tail beyond R (Marsaglia 1964).
                loop {
                    let xt = -self.uniform().ln() / R;
                    let y = -self.uniform().ln();
                    if y + y >= xt * xt {
                        return if hz > 0 { R + xt } else { -R - xt };
                    }
                }
            }
            if t.f[iz] + self.uniform() * (t.f[iz - 1] - t.f[iz]) < (-0.5 * x * x).exp() {
                return x;
            }
            hz = self.rng.next_u64() as i64;
            iz = (hz as usize) & (LAYERS - 1);
            if hz.unsigned_abs() < t.k[iz] {
                return hz as f64 * t.w[iz];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_and_tails_are_standard_normal() {
        let mut g = Gaussian::new(7);
        let n = 1_000_000;
        let (mut s1, mut s2, mut s4) = (0.0, 0.0, 0.0);
        let (mut beyond1, mut beyond3) = (0usize, 0usize);
        for _ in 0..n {
            let x = g.next();
            s1 += x;
            s2 += x * x;
            s4 += x * x * x * x;
            beyond1 += (x.abs() > 1.0) as usize;
            beyond3 += (x.abs() > 3.0) as usize;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        let kurt = s4 / n as f64 / (var * var);
        assert!(mean.abs() < 0.005, "mean {mean}");
        assert!((var - 1.0).abs() < 0.005, "var {var}");
        assert!((kurt - 3.0).abs() < 0.03, "kurtosis {kurt}");
        // P(|x| > 1) = 0.3173, P(|x| > 3) = 0.0027.
        let p1 = beyond1 as f64 / n as f64;
        let p3 = beyond3 as f64 / n as f64;
        assert!((p1 - 0.3173).abs() < 0.002, "P(|x|>1) {p1}");
        assert!((p3 - 0.0027).abs() < 0.0003, "P(|x|>3) {p3}");
    }

    #[test]
    fn same_seed_same_bits_other_seed_differs() {
        let mut a = Gaussian::new(42);
        let mut b = Gaussian::new(42);
        let mut c = Gaussian::new(43);
        let mut differs = false;
        for _ in 0..1000 {
            let (x, y, z) = (a.next(), b.next(), c.next());
            assert_eq!(x.to_bits(), y.to_bits());
            differs |= x.to_bits() != z.to_bits();
        }
        assert!(differs);
    }
}

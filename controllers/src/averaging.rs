//! Method-of-averaging predictions (thesis 3.2, 4.1.1, 6.1.1) and the passive closed forms (1-12, 1-15).
//!
//! First-harmonic averaging of r^2 x'' + 2 zeta_s r x' + x = Y r^2 sin(tau) with x = a cos(psi),
//! psi = tau + phi, where zeta_s takes a constant value z1..z4 in each quadrant of psi (Q1: x_r > 0,
//! x_r' < 0, Q2: both < 0, Q3: x_r < 0, x_r' > 0, Q4: both > 0). Balancing the cos(psi) and sin(psi)
//! components of the residual over one period gives
//!
//! ```text
//!   a K            = -Y r^2 sin(phi),   K = 1 - r^2 - r (z1 - z2 + z3 - z4) / pi
//!   2 r zeta_eq a  = -Y r^2 cos(phi),   zeta_eq = (z1 + z2 + z3 + z4) / 4
//! ```
//!
//! so lambda = a / Y = r^2 / sqrt(K^2 + (2 r zeta_eq)^2): the equivalent damping is the mean of the
//! quadrant dampings, and the switching adds a stiffness term. The absolute motion x = x_r + y has the
//! first-harmonic amplitude sqrt(a^2 + Y^2 - 2 a Y sin(phi)), so eta = r^2 sqrt(lambda^2 + 1 - 2 lambda
//! sin(phi)) (eq. 3-21). With all z equal this is exactly the passive closed form.

/// eta and lambda predicted at one frequency ratio.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// Frequency ratio r = w / w_n.
    pub r: f64,
    /// Acceleration transmissibility eta = |x''| / (w_n^2 Y).
    pub eta: f64,
    /// Relative displacement transmissibility lambda = |x_r| / Y.
    pub lambda: f64,
    /// Phase phi of x_r = a cos(tau + phi) against y = Y sin(tau), rad.
    pub phase: f64,
}

/// Averaged first-harmonic response for quadrant damping ratios `z` (absolute ratios, not fractions).
pub fn predict(z: [f64; 4], r: f64) -> Prediction {
    let zeq = 0.25 * (z[0] + z[1] + z[2] + z[3]);
    let k = 1.0 - r * r - r * (z[0] - z[1] + z[2] - z[3]) / std::f64::consts::PI;
    let c = 2.0 * r * zeq;
    let den = (k * k + c * c).sqrt();
    if den == 0.0 {
        // Undamped resonance: unbounded response.
        return Prediction { r, eta: f64::INFINITY, lambda: f64::INFINITY, phase: 0.0 };
    }
    let lambda = r * r / den;
    // sin(phi) = -K / den, cos(phi) = -c / den; written without dividing by r^2 so r = 0 is fine.
    let sin_phi = -k / den;
    let cos_phi = -c / den;
    let eta = r * r * (lambda * lambda + 1.0 - 2.0 * lambda * sin_phi).max(0.0).sqrt();
    Prediction { r, eta, lambda, phase: sin_phi.atan2(cos_phi) }
}

/// Passive closed forms (eq. 1-12 and 1-15): (eta, lambda) at ratio `r` for damping ratio `zeta`.
pub fn passive_closed_form(zeta: f64, r: f64) -> (f64, f64) {
    let r2 = r * r;
    let two_zr = 2.0 * zeta * r;
    let den = ((1.0 - r2).powi(2) + two_zr * two_zr).sqrt();
    (r2 * (1.0 + two_zr * two_zr).sqrt() / den, r2 / den)
}

/// RMS of a sampled function over a frequency range (eq. 3-22): sqrt(sum f^2 dr / (r_max - r_min)).
///
/// `values` are f at r_min, r_min + dr, ..., with `values.len() * dr = r_max - r_min` (a left Riemann
/// sum: the grid the Table 13 figures were computed on, r = 0, 0.01, ..., 11.99).
pub fn rms(values: impl IntoIterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values {
        sum += v * v;
        n += 1;
    }
    if n == 0 {
        f64::NAN
    } else {
        (sum / n as f64).sqrt()
    }
}

/// RMS of a sampled function given with its (not necessarily uniform) grid, by the trapezoidal rule
/// (eq. 3-23); for sweeps whose points are not evenly spaced.
pub fn rms_trapezoid(r: &[f64], f: &[f64]) -> f64 {
    if r.len() < 2 || r.len() != f.len() {
        return f64::NAN;
    }
    let span = r[r.len() - 1] - r[0];
    let integral: f64 =
        r.windows(2).zip(f.windows(2)).map(|(rw, fw)| 0.5 * (fw[0] * fw[0] + fw[1] * fw[1]) * (rw[1] - rw[0])).sum();
    (integral / span).sqrt()
}

/// The uniform grid r_min, r_min + dr, ... below r_max (exclusive), as eq. 3-22 sums it.
pub fn grid(r_min: f64, r_max: f64, dr: f64) -> impl Iterator<Item = f64> {
    let n = ((r_max - r_min) / dr).round().max(0.0) as usize;
    (0..n).map(move |i| r_min + i as f64 * dr)
}

/// RMS eta and lambda over a grid for quadrant dampings `z`.
pub fn rms_over(z: [f64; 4], r_min: f64, r_max: f64, dr: f64) -> (f64, f64) {
    let preds: Vec<Prediction> = grid(r_min, r_max, dr).map(|r| predict(z, r)).collect();
    (rms(preds.iter().map(|p| p.eta)), rms(preds.iter().map(|p| p.lambda)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn equal_quadrants_are_the_passive_closed_form() {
        for zeta in [0.05, 0.3, 0.8] {
            for r in [0.1, 0.5, 1.0, 1.7, 3.0, 10.0] {
                let p = predict([zeta; 4], r);
                let (eta, lambda) = passive_closed_form(zeta, r);
                assert!(rel(p.eta, eta) < 1e-12, "eta zeta={zeta} r={r}");
                assert!(rel(p.lambda, lambda) < 1e-12, "lambda zeta={zeta} r={r}");
            }
        }
    }

    #[test]
    fn table_13_figures() {
        // Thesis Table 13 (zeta = 0.8, beta = 0, Gamma = 0.7) on r = 0, 0.01, ..., 11.99.
        let zm = 0.8;
        let cases = [
            ("passive", [zm; 4], 11.050, 0.936),
            ("R-S", [zm, 0.0, zm, 0.0], 5.872, 0.923),
            ("N-R-S", [0.7 * zm, 0.0, zm, 0.0], 4.996, 0.950),
        ];
        for (name, z, eta, lambda) in cases {
            let (e, l) = rms_over(z, 0.0, 12.0, 0.01);
            println!("{name}: RMS eta {e:.4} (thesis {eta}), RMS lambda {l:.4} (thesis {lambda})");
            assert!(rel(e, eta) < 0.002, "{name} eta {e}");
            assert!(rel(l, lambda) < 0.002, "{name} lambda {l}");
        }
    }

    #[test]
    fn rms_rules() {
        assert_eq!(rms([3.0, 4.0]), (12.5f64).sqrt());
        assert!(rms(std::iter::empty()).is_nan());
        // A constant function has RMS equal to itself by either rule.
        assert!((rms_trapezoid(&[0.0, 0.5, 2.0], &[2.0, 2.0, 2.0]) - 2.0).abs() < 1e-15);
        assert_eq!(grid(0.0, 12.0, 0.01).count(), 1200);
    }

    #[test]
    fn rs_beats_passive_above_resonance() {
        let zm = 0.8;
        for r in [2.0, 4.0, 8.0] {
            assert!(predict([zm, 0.0, zm, 0.0], r).eta < predict([zm; 4], r).eta);
        }
    }
}

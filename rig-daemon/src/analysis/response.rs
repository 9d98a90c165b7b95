//! The damper force's 90 % response time to a current step (thesis 5.2.3, Table 11).
//!
//! The base moves as a triangle, so on a straight part the damper sees a constant velocity and its
//! force follows the current alone. The command steps at the step's first cycle; its sample time is
//! t = 0. Then:
//!
//! - F0: mean force over the 25 ms before t = 0 (from a ring of recent records kept across step
//!   boundaries), cut at the start of the straight part;
//! - F1: mean force over 50-80 ms after t = 0, or over the last 3/8 of what is left of the straight
//!   part and the step when that is shorter than 80 ms;
//! - t90: the time the force reaches F0 + 0.9 (F1 - F0), in two stages. First the first crossing of
//!   the force smoothed by a centred 3-sample moving average, linearly interpolated between the two
//!   smoothed samples around it (t_c). Then a local fit: a least-squares parabola through the raw
//!   samples within +/- max(0.4 t_c, 2.5 periods) of t_c (after the step only), and its crossing of the
//!   90 % level; t_c stands when the parabola does not cross in that window.
//!
//! The fit averages the load cell's noise over many samples (for a 10 ms response at 2 kHz, 17) and,
//! being symmetric about the crossing, is unbiased up to the response's fourth derivative: on a
//! first-order lag the error is under 0.003 tau. Only fresh force samples are used.

use sim_hal::Excitation;

use super::report::ResponseResult;

/// The F0 window's length before the step, s.
pub const F0_WINDOW_S: f64 = 0.025;
/// The F1 window, s after the step, when the stroke is long enough.
pub const F1_WINDOW_S: (f64, f64) = (0.050, 0.080);
/// How far back the ring of recent records reaches, s.
pub const RING_S: f64 = 0.1;
/// Shortest usable time from the step to the end of the straight part (or the step), s.
const MIN_AVAIL_S: f64 = 0.008;

/// The error text of a log without a force signal.
pub const NO_FORCE: &str =
    "no force signal: set sim.sensors.load_cell.enabled = true on the sim, or configure a load-cell channel";

/// One logged force sample: (sample time ns, force N, fresh).
pub type ForceSample = (u64, f64, bool);

/// Where a current step lies.
#[derive(Debug, Clone)]
pub struct ResponseSetup {
    /// Current before, A.
    pub from_a: f64,
    /// Current after, A.
    pub to_a: f64,
    /// Sample time of the first cycle with the new command, ns.
    pub t0_ns: u64,
    /// Control period, s.
    pub period_s: f64,
    /// When the step ends (the next step's first sample), ns; `None`: unknown.
    pub end_ns: Option<u64>,
    /// The straight part of the triangle around t0, ns ([start, end)); `None`: not a triangle.
    pub stroke_ns: Option<(u64, u64)>,
    /// Keep the (t, F) trace for plots.
    pub keep_trace: bool,
}

/// Streaming analyser of one current step.
#[derive(Debug, Clone)]
pub struct ResponseAnalyzer {
    setup: ResponseSetup,
    /// Fresh samples of the F0 window: (t s relative to t0, force).
    pre: Vec<(f64, f64)>,
    /// Fresh samples from t0 to the F1 window's end.
    post: Vec<(f64, f64)>,
    f0_window: (f64, f64),
    f1_window: (f64, f64),
    /// Time left on the stroke and step after t0, s.
    avail_s: f64,
    last_t: Option<f64>,
    saw_force: bool,
    /// Records after the step whose force was not fresh.
    skipped: u64,
}

impl ResponseAnalyzer {
    /// A new analyser; `recent` are the records before the step, oldest first.
    pub fn new(setup: ResponseSetup, recent: impl Iterator<Item = ForceSample>) -> ResponseAnalyzer {
        let rel = |t_ns: u64| (t_ns as i128 - setup.t0_ns as i128) as f64 * 1e-9;
        let stroke_start = setup.stroke_ns.map_or(f64::NEG_INFINITY, |(s, _)| rel(s));
        let f0_start = (-F0_WINDOW_S).max(stroke_start);
        let mut saw_force = false;
        let mut pre = Vec::new();
        for (t, f, ok) in recent {
            saw_force |= ok;
            let tr = rel(t);
            if ok && tr >= f0_start - 1e-12 && tr < 0.0 {
                pre.push((tr, f));
            }
        }
        let limit = [setup.end_ns.map(rel), setup.stroke_ns.map(|(_, e)| rel(e))]
            .into_iter()
            .flatten()
            .fold(f64::INFINITY, f64::min);
        let f1_window = if limit >= F1_WINDOW_S.1 { F1_WINDOW_S } else { (0.625 * limit, limit) };
        ResponseAnalyzer {
            f0_window: (f0_start, 0.0),
            f1_window,
            avail_s: limit,
            setup,
            pre,
            post: Vec::new(),
            last_t: None,
            saw_force,
            skipped: 0,
        }
    }

    /// Add the step's next record's force sample.
    pub fn push(&mut self, (t_ns, f, ok): ForceSample) {
        let t = (t_ns as i128 - self.setup.t0_ns as i128) as f64 * 1e-9;
        if t < 0.0 || t >= self.f1_window.1 {
            return;
        }
        self.saw_force |= ok;
        self.last_t = Some(t);
        if ok {
            self.post.push((t, f));
        } else {
            self.skipped += 1;
        }
    }

    /// True once the F1 window is over (later records are not needed).
    pub fn done(&self) -> bool {
        self.last_t.is_some_and(|t| t + self.setup.period_s >= self.f1_window.1)
    }

    /// The response time and warnings, or why there is none.
    pub fn finish(&self) -> Result<(ResponseResult, Vec<String>), String> {
        let s = &self.setup;
        if !self.saw_force {
            return Err(NO_FORCE.into());
        }
        let ms = |w: (f64, f64)| [w.0 * 1e3, w.1 * 1e3];
        if self.avail_s < MIN_AVAIL_S {
            return Err(format!(
                "only {:.1} ms of straight stroke and step after the current step (need {} ms): lengthen the \
                 triangle's stroke or the hold",
                self.avail_s * 1e3,
                MIN_AVAIL_S * 1e3
            ));
        }
        if self.pre.len() < 3 {
            return Err(format!(
                "no steady force before the step ({} fresh samples in the F0 window {:?} ms): the step starts at \
                 the beginning of the log, of the excitation or of a stroke",
                self.pre.len(),
                ms(self.f0_window)
            ));
        }
        if !self.done() {
            return Err(format!(
                "the step ended before its F1 window ({:.1} to {:.1} ms) was over",
                self.f1_window.0 * 1e3,
                self.f1_window.1 * 1e3
            ));
        }
        let (f0, noise) = mean_std(self.pre.iter().map(|p| p.1));
        let in_f1: Vec<f64> = self.post.iter().filter(|p| p.0 >= self.f1_window.0).map(|p| p.1).collect();
        if in_f1.len() < 3 {
            return Err(format!("only {} fresh force samples in the F1 window", in_f1.len()));
        }
        let (f1, _) = mean_std(in_f1.iter().copied());
        let df = f1 - f0;
        if !(df.abs() > 5.0 * noise && df.abs() > 1e-12) {
            return Err(format!(
                "the force hardly changes ({f0:.4} N to {f1:.4} N, noise {noise:.4} N): is the damper moving, and \
                 does the current reach it?"
            ));
        }
        // Normalised and smoothed: u = (F - F0) / (F1 - F0), from the last F0 sample on.
        let seq: Vec<(f64, f64)> =
            self.pre.last().into_iter().chain(self.post.iter()).map(|&(t, f)| (t, (f - f0) / df)).collect();
        let smooth = |i: usize| -> f64 {
            let lo = i.saturating_sub(1);
            let hi = (i + 1).min(seq.len() - 1);
            let n = (hi - lo + 1) as f64;
            seq[lo..=hi].iter().map(|p| p.1).sum::<f64>() / n
        };
        let mut t90 = None;
        for i in 1..seq.len() {
            let (a, b) = (smooth(i - 1), smooth(i));
            if b >= 0.9 {
                let (ta, tb) = (seq[i - 1].0, seq[i].0);
                t90 = Some(if a >= 0.9 { ta.max(0.0) } else { ta + (0.9 - a) / (b - a) * (tb - ta) });
                break;
            }
        }
        let t90 = match t90 {
            Some(t) if t < self.f1_window.0 => refine(&seq, t, self.setup.period_s).unwrap_or(t),
            _ => {
                return Err(format!(
                    "the force did not reach 90 % of its change ({f0:.3} N to {f1:.3} N) before the F1 window at \
                     {:.1} ms",
                    self.f1_window.0 * 1e3
                ))
            }
        };
        let mut warnings = Vec::new();
        if self.skipped > 0 {
            warnings.push(format!("{} force samples after the step skipped (not fresh)", self.skipped));
        }
        if self.f1_window.0 < 3.0 * t90 {
            warnings.push(format!(
                "the F1 window starts at {:.1} ms, under 3 x t90 = {:.1} ms: F1 may not have settled (lengthen the \
                 stroke)",
                self.f1_window.0 * 1e3,
                3e3 * t90
            ));
        }
        let trace = if s.keep_trace {
            self.pre.iter().chain(self.post.iter()).map(|&(t, f)| (t * 1e3, f)).collect()
        } else {
            Vec::new()
        };
        let result = ResponseResult {
            from_a: s.from_a,
            to_a: s.to_a,
            rising: s.to_a > s.from_a,
            t90_ms: t90 * 1e3,
            f0_n: f0,
            f1_n: f1,
            noise_n: noise,
            f0_window_ms: ms(self.f0_window),
            f1_window_ms: ms(self.f1_window),
            samples: self.post.len() as u64,
            trace,
        };
        Ok((result, warnings))
    }
}

/// The 90 % crossing from a least-squares parabola through the normalised samples within
/// +/- max(0.4 t, 2.5 dt) of the first estimate `t` (after the step only: the response has a kink at
/// 0). `None` when there are too few samples or the parabola does not cross 0.9 in the window.
fn refine(seq: &[(f64, f64)], t: f64, dt: f64) -> Option<f64> {
    let h = (0.4 * t).max(2.5 * dt);
    let pts: Vec<(f64, f64)> =
        seq.iter().filter(|p| p.0 > 0.0 && (p.0 - t).abs() <= h).map(|p| (p.0 - t, p.1)).collect();
    if pts.len() < 4 {
        return None;
    }
    // Normal equations of u = a + b s + c s^2, s = time from t.
    let mut m = [[0.0f64; 3]; 3];
    let mut v = [0.0f64; 3];
    for &(s, u) in &pts {
        let phi = [1.0, s, s * s];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += phi[i] * phi[j];
            }
            v[i] += phi[i] * u;
        }
    }
    let mat = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
    let [a, b, c]: [f64; 3] = mat.lu().solve(&nalgebra::Vector3::from(v))?.into();
    // Root of a + b s + c s^2 = 0.9 on the rising side (b > 0), nearest s = 0.
    if b.is_nan() || b <= 0.0 {
        return None;
    }
    let s = if c.abs() < 1e-12 * b.abs() / h {
        (0.9 - a) / b
    } else {
        let disc = b * b - 4.0 * c * (a - 0.9);
        if disc < 0.0 {
            return None;
        }
        // The root of the branch through s = 0 with positive slope, in the stable form.
        2.0 * (0.9 - a) / (b + disc.sqrt())
    };
    (s.abs() <= h && (t + s) > 0.0).then_some(t + s)
}

fn mean_std(v: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let (mut n, mut sum) = (0usize, 0.0);
    for x in v.clone() {
        n += 1;
        sum += x;
    }
    let mean = sum / n.max(1) as f64;
    let var = v.map(|x| (x - mean).powi(2)).sum::<f64>() / n.saturating_sub(1).max(1) as f64;
    (mean, var.sqrt())
}

/// The straight part of a triangle excitation around `tau` s of its clock, as [start, end) on that
/// clock (the first one starts at 0, where the triangle does); `None` in a corner or for other kinds.
pub fn straight_stroke(e: &Excitation, tau: f64) -> Option<(f64, f64)> {
    let Excitation::Triangle { amplitude_m, velocity_mps, corner_s } = *e else { return None };
    if !(tau.is_finite() && tau >= 0.0 && velocity_mps > 0.0) {
        return None;
    }
    // As sim_hal's triangle: straight up [t4 - period, t1), corner, down [t2, t3), corner, up [t4, ...).
    let l = 2.0 * amplitude_m / velocity_mps - 0.5 * corner_s;
    let period = 2.0 * l + 2.0 * corner_s;
    if !(l > 0.0 && period > 0.0) {
        return None;
    }
    let (t1, t2, t3, t4) = (0.5 * l, 0.5 * l + corner_s, 1.5 * l + corner_s, 1.5 * l + 2.0 * corner_s);
    let p0 = (tau / period).floor() * period;
    let r = tau - p0;
    if r < t1 {
        Some(((p0 + t4 - period).max(0.0), p0 + t1))
    } else if (t2..t3).contains(&r) {
        Some((p0 + t2, p0 + t3))
    } else if r >= t4 {
        Some((p0 + t4, p0 + period + t1))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 5e-4;

    /// A first-order force step of time constant tau from -0.1 s to 0.2 s, with seeded noise.
    fn samples(tau: f64, f0: f64, f1: f64, noise: f64, seed: u64) -> Vec<ForceSample> {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let mut gauss = move || {
            // Sum of 12 uniforms - 6: close enough to normal for a noise test.
            let mut s = 0.0;
            for _ in 0..12 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                s += (x >> 11) as f64 / (1u64 << 53) as f64;
            }
            s - 6.0
        };
        (-200i64..400)
            .map(|k| {
                let t = k as f64 * DT;
                let clean = if t <= 0.0 { f0 } else { f1 + (f0 - f1) * (-t / tau).exp() };
                ((1_000_000_000i64 + k * 500_000) as u64, clean + noise * gauss(), true)
            })
            .collect()
    }

    fn analyse(s: &[ForceSample], stroke: Option<(u64, u64)>) -> Result<(ResponseResult, Vec<String>), String> {
        let setup = ResponseSetup {
            from_a: 0.0,
            to_a: 0.4,
            t0_ns: 1_000_000_000,
            period_s: DT,
            end_ns: Some(1_150_000_000),
            stroke_ns: stroke,
            keep_trace: true,
        };
        let t0 = setup.t0_ns;
        let mut a = ResponseAnalyzer::new(setup, s.iter().copied().filter(|p| p.0 < t0));
        for &p in s.iter().filter(|p| p.0 >= t0) {
            a.push(p);
        }
        a.finish()
    }

    #[test]
    fn first_order_steps_within_half_a_ms() {
        for (t90_ms, f0, f1) in [(2.0, 5.0, 22.0), (10.0, 22.0, 5.0), (13.0, -4.0, -20.0), (0.8, 1.0, 3.0)] {
            let tau = t90_ms * 1e-3 / 10f64.ln();
            for seed in 0..5 {
                let (r, w) = analyse(&samples(tau, f0, f1, 0.18, seed), None).unwrap();
                let (clean, _) = analyse(&samples(tau, f0, f1, 0.0, seed), None).unwrap();
                // Noise-limited with the load cell's 0.18 N (sensor and DAQ) on these 2-17 N steps.
                assert!((r.t90_ms - t90_ms).abs() < 0.5, "{t90_ms} ms, {f0} -> {f1}: {} ms", r.t90_ms);
                assert!((clean.t90_ms - t90_ms).abs() < 0.12, "{t90_ms} ms clean: {} ms", clean.t90_ms);
                assert!((r.f0_n - f0).abs() < 0.1 && (r.f1_n - f1).abs() < 0.1, "{r:?}");
                assert!(w.is_empty(), "{w:?}");
                assert_eq!(r.f1_window_ms, [50.0, 80.0]);
            }
        }
    }

    #[test]
    fn short_stroke_moves_the_f1_window_and_missing_force_is_named() {
        let tau = 2e-3 / 10f64.ln();
        let s = samples(tau, 5.0, 22.0, 0.05, 1);
        let (r, _) = analyse(&s, Some((990_000_000, 1_040_000_000))).unwrap();
        assert!((r.f1_window_ms[0] - 25.0).abs() < 1e-6 && (r.f1_window_ms[1] - 40.0).abs() < 1e-6, "{r:?}");
        assert!((r.f0_window_ms[0] + 10.0).abs() < 1e-6, "{r:?}");
        assert!((r.t90_ms - 2.0).abs() < 0.25);
        let none: Vec<ForceSample> = s.iter().map(|p| (p.0, f64::NAN, false)).collect();
        assert_eq!(analyse(&none, None).unwrap_err(), NO_FORCE);
        let flat: Vec<ForceSample> = s.iter().map(|p| (p.0, 3.0, true)).collect();
        assert!(analyse(&flat, None).unwrap_err().contains("hardly changes"));
        let cut: Vec<ForceSample> = s.iter().copied().filter(|p| p.0 < 1_060_000_000).collect();
        assert!(analyse(&cut, None).unwrap_err().contains("ended before"));
    }

    #[test]
    fn triangle_strokes() {
        // A = 5 mm, V = 0.05 m/s, corner 10 ms: l = 0.195 s, period 0.41 s.
        let e = Excitation::Triangle { amplitude_m: 5e-3, velocity_mps: 0.05, corner_s: 0.01 };
        let (a, b) = straight_stroke(&e, 0.0).unwrap();
        assert!(a == 0.0 && (b - 0.0975).abs() < 1e-12);
        let (a, b) = straight_stroke(&e, 0.2).unwrap();
        assert!((a - 0.1075).abs() < 1e-12 && (b - 0.3025).abs() < 1e-12);
        let (a, b) = straight_stroke(&e, 0.41).unwrap();
        assert!((a - 0.3125).abs() < 1e-12 && (b - 0.5075).abs() < 1e-12);
        assert!(straight_stroke(&e, 0.1).is_none());
        assert!(straight_stroke(&Excitation::default(), 0.1).is_none());
        // Mid-strokes (y = 0) are in the middle of their straight parts.
        for k in 0..6 {
            let mid = k as f64 * 0.205;
            let (a, b) = straight_stroke(&e, mid).unwrap();
            assert!(k == 0 || ((mid - a) - (b - mid)).abs() < 1e-9, "{k}: {a} {mid} {b}");
        }
    }
}

//! The excitation prepared for the plant: y'' at the RK4 evaluation points of each control period.
//!
//! The plant needs y'' at the 2N+1 RK4 evaluation points of a control period (every sub-step boundary
//! and midpoint). For a constant-frequency sine (a `sine`, or a `stepped-sine` inside one dwell) the
//! sim does not call `sin` per point. Once per control period it takes the phase from the integer
//! period count (a 64-bit fixed-point phase advanced by an exactly rounded per-period step, so it never
//! drifts) and computes one sin/cos pair, the anchor (`sincos_fixed`: a table of exact angles plus a
//! short series, about 1 ulp). Each point is then the anchor rotated by a precomputed unit phasor
//! e^{i j w h/2}, j = 0..2N, built with libm `sin_cos` whenever the frequency changes: two multiplies
//! and an add, one rotation away from an exact anchor, deterministic. Because y'' over a period is
//! then s0 B0 + c0 B1 for fixed bases B0, B1, the plant can precompute its response to each basis
//! ([`crate::plant`]). Sweeps, ramps, triangles and periods that straddle a dwell boundary take the
//! slow path, which evaluates the closed form at each point.

use super::{dwell_ns, envelope, frac, frac_cycles, next_step, sine_motion, BaseMotion, Excitation};

const TAU: f64 = std::f64::consts::TAU;

/// `Anchor::seg` of the excitation `none` (y'' = 0 everywhere).
pub(crate) const AT_REST: usize = usize::MAX - 1;

/// The phasor at the start of a fast-path period.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Anchor {
    /// Which constant-frequency segment (the rotation table in use), or [`AT_REST`].
    pub(crate) seg: usize,
    /// sin of the phase at the period start.
    pub(crate) s0: f64,
    /// cos of the phase at the period start.
    pub(crate) c0: f64,
    /// Base motion at the period end.
    pub(crate) end: BaseMotion,
}

/// log2 of the sin/cos table size.
const TABLE_BITS: u32 = 10;

/// (cos, sin) of 2 pi j / 1024, j = 0..1024.
fn sincos_table() -> &'static [[f64; 2]; 1 << TABLE_BITS] {
    static TABLE: std::sync::OnceLock<[[f64; 2]; 1 << TABLE_BITS]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        let mut t = [[0.0; 2]; 1 << TABLE_BITS];
        for (j, e) in t.iter_mut().enumerate() {
            let (s, c) = (TAU * j as f64 / (1 << TABLE_BITS) as f64).sin_cos();
            *e = [c, s];
        }
        t
    })
}

/// 2^64, one cycle in the fixed-point phase.
const CYCLE: f64 = 18_446_744_073_709_551_616.0;

/// A phase in cycles, [0, 1), as 64-bit fixed point.
fn fixed_phase(cycles: f64) -> u64 {
    (frac(cycles) * CYCLE) as u64
}

/// sin and cos of a fixed-point phase (2^64 = one cycle): the nearest of 1024 exact table angles,
/// rotated by the remainder (|d| <= pi / 1024) through its Taylor series, truncated where the next term
/// is below 2e-18. About 1 ulp; integer and basic float arithmetic only, so it is bit-reproducible and
/// far cheaper than libm.
#[inline]
pub(crate) fn sincos_fixed(phase: u64) -> (f64, f64) {
    let shift = 64 - TABLE_BITS;
    let j = phase.wrapping_add(1 << (shift - 1)) >> shift;
    let rem = phase.wrapping_sub(j << shift) as i64; // |rem| <= 2^53: exact as f64
    let d = rem as f64 * (TAU / CYCLE);
    let d2 = d * d;
    let sd = d + d * d2 * (-1.0 / 6.0 + d2 * (1.0 / 120.0));
    let cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24.0));
    let [ca, sa] = sincos_table()[(j as usize) & ((1 << TABLE_BITS) - 1)];
    (sa * cd + ca * sd, ca * cd - sa * sd)
}

/// Phase advance of frequency `f` (Hz, > 0, below 1 / period) over `period_ns`, in 64-bit fixed point,
/// rounded to nearest: exact integer arithmetic on f's binary mantissa, so the only error is that
/// rounding (under 3e-20 cycles per period, 6e-14 cycles after 1000 s at 2 kHz).
fn phase_step(f: f64, period_ns: u64) -> u64 {
    if !(f > 0.0 && f.is_finite()) {
        return 0;
    }
    let bits = f.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i64;
    let mant = if exp == 0 { (bits & ((1 << 52) - 1)) << 1 } else { (bits & ((1 << 52) - 1)) | (1 << 52) };
    // f = mant 2^(exp - 1075); step = mant period 2^(64 + exp - 1075) / 1e9.
    let num = mant as u128 * period_ns as u128;
    let shift = 64 + exp.max(1) - 1075;
    let q = if shift >= 0 {
        if shift > 40 {
            return u64::MAX;
        }
        ((num << shift) + 500_000_000) / 1_000_000_000
    } else {
        if shift < -90 {
            return 0;
        }
        let den = 1_000_000_000u128 << (-shift);
        (num + den / 2) / den
    };
    q.min(u64::MAX as u128) as u64
}

/// One constant-frequency piece of a sine-type excitation, for the fast path.
#[derive(Debug, Clone)]
struct Segment {
    /// Start on the excitation clock, ns.
    start_ns: u64,
    /// End (exclusive), ns; `u64::MAX` for the last piece.
    end_ns: u64,
    /// Frequency, Hz.
    freq: f64,
    /// Phase at `start_ns`, cycles in [0, 1).
    phase0: f64,
    /// First control-period boundary at or after `start_ns`, ns.
    ref_ns: u64,
    /// Phase at `ref_ns`, fixed point.
    ref_phase: u64,
    /// Phase advance per control period, fixed point.
    step: u64,
}

impl Segment {
    fn new(start_ns: u64, end_ns: u64, freq: f64, phase0: f64, period_ns: u64) -> Self {
        let ref_ns = start_ns.div_ceil(period_ns).saturating_mul(period_ns);
        let ref_phase = fixed_phase(phase0 + frac_cycles(freq, ref_ns - start_ns));
        Self { start_ns, end_ns, freq, phase0, ref_ns, ref_phase, step: phase_step(freq, period_ns) }
    }
}

/// The excitation prepared for the plant: fills the base acceleration of one control period.
#[derive(Debug, Clone)]
pub(crate) struct BaseDrive {
    exc: Excitation,
    amp: f64,
    segs: Vec<Segment>,
    /// The fast path is allowed for periods starting at or after this (end of the ramp), ns.
    fast_from_ns: u64,
    /// (cos j d, sin j d), d = w h / 2, for j = 0..=2N, valid for segment `rot_seg`.
    rot: Vec<[f64; 2]>,
    rot_seg: usize,
    /// The last fast period: (start ns, periods since its segment's `ref_ns`, segment), so the next
    /// period's count is an increment, not a division.
    last: (u64, u64, usize),
    n_points: usize,
    step_ns: u64,
    period_ns: u64,
}

impl BaseDrive {
    /// Prepare `exc` for `n_sub` sub-steps of `physics_step_ns` per period. Allocates; call off the RT
    /// path. The excitation must have been validated.
    pub(crate) fn new(exc: &Excitation, period_ns: u64, physics_step_ns: u64) -> Self {
        let n_sub = (period_ns / physics_step_ns.max(1)) as usize;
        let n_points = 2 * n_sub + 1;
        let (amp, segs, ramp_s) = match exc {
            Excitation::Sine { amplitude_m, freq_hz } => {
                (*amplitude_m, vec![Segment::new(0, u64::MAX, *freq_hz, 0.0, period_ns)], 0.0)
            }
            Excitation::SteppedSine { amplitude_m, freqs_hz, dwell_s, ramp_s } => {
                let dn = dwell_ns(*dwell_s);
                let mut segs: Vec<Segment> = Vec::with_capacity(freqs_hz.len());
                let (mut start, mut phase) = (0u64, 0.0);
                for (i, &f) in freqs_hz.iter().enumerate() {
                    let (next, next_phase) =
                        if i + 1 == freqs_hz.len() { (u64::MAX, 0.0) } else { next_step(f, start, phase, dn) };
                    segs.push(Segment::new(start, next, f, phase, period_ns));
                    (start, phase) = (next, next_phase);
                }
                (*amplitude_m, segs, *ramp_s)
            }
            _ => (0.0, Vec::new(), 0.0),
        };
        sincos_table(); // initialise off the RT path
        Self {
            exc: exc.clone(),
            amp,
            segs,
            fast_from_ns: (ramp_s * 1e9).ceil() as u64,
            rot: vec![[1.0, 0.0]; n_points],
            rot_seg: usize::MAX,
            last: (u64::MAX, 0, usize::MAX),
            n_points,
            step_ns: physics_step_ns,
            period_ns,
        }
    }

    /// The excitation this drive runs.
    pub(crate) fn excitation(&self) -> &Excitation {
        &self.exc
    }

    /// Segment usable by the fast path for the period starting at `t0_ns`, if any.
    #[inline]
    fn fast_segment(&self, t0_ns: u64) -> Option<usize> {
        if t0_ns < self.fast_from_ns || self.segs.is_empty() {
            return None;
        }
        let i = match self.segs.get(self.last.2) {
            Some(s) if s.start_ns <= t0_ns && t0_ns < s.end_ns => self.last.2,
            _ => self.segs.partition_point(|s| s.start_ns <= t0_ns).saturating_sub(1),
        };
        let seg = &self.segs[i];
        // The period's last point must lie strictly inside the piece; a period touching the next
        // dwell takes the slow path so y'' at the boundary sample is the new step's.
        (t0_ns.saturating_add(self.period_ns) < seg.end_ns).then_some(i)
    }

    /// Rebuild the rotation table for segment `i` (2N+1 exact `sin_cos`, no allocation).
    fn build_rot(&mut self, i: usize) {
        let f = self.segs[i].freq;
        let half_step_s = self.step_ns as f64 * 0.5e-9;
        for (j, r) in self.rot.iter_mut().enumerate() {
            let (s, c) = (TAU * frac(f * j as f64 * half_step_s)).sin_cos();
            *r = [c, s];
        }
        self.rot_seg = i;
    }

    /// y'' scale of the fast segment `seg`: -w^2 A (0 at rest).
    #[inline]
    fn accel_scale(&self, seg: usize) -> f64 {
        self.segs.get(seg).map_or(0.0, |s| {
            let w = TAU * s.freq;
            -w * w * self.amp
        })
    }

    /// The anchor of a fast-path period starting at `t0_ns` (excitation clock), or `None` when this
    /// period needs the slow path. y'' at point j of the period is s0 B0[j] + c0 B1[j] with the basis of
    /// [`BaseDrive::basis`]. Never allocates.
    #[inline]
    pub(crate) fn anchor(&mut self, t0_ns: u64) -> Option<Anchor> {
        if let Excitation::None = self.exc {
            return Some(Anchor { seg: AT_REST, s0: 0.0, c0: 0.0, end: BaseMotion::default() });
        }
        let i = self.fast_segment(t0_ns)?;
        if self.rot_seg != i {
            self.build_rot(i);
        }
        let seg = &self.segs[i];
        let (last_t0, last_k, last_seg) = self.last;
        let k = if last_seg == i && t0_ns == last_t0.wrapping_add(self.period_ns) {
            last_k + 1
        } else if last_seg == i && t0_ns == last_t0 {
            last_k
        } else {
            let dt = t0_ns.checked_sub(seg.ref_ns)?;
            if dt % self.period_ns != 0 {
                return None; // off the period grid (never for a rig): use the closed form
            }
            dt / self.period_ns
        };
        self.last = (t0_ns, k, i);
        let (s0, c0) = sincos_fixed(seg.ref_phase.wrapping_add(k.wrapping_mul(seg.step)));
        let w = TAU * seg.freq;
        let r = self.rot[self.n_points - 1];
        let s = s0 * r[0] + c0 * r[1];
        let c = c0 * r[0] - s0 * r[1];
        let ka = self.accel_scale(i);
        let end = BaseMotion { y: self.amp * s, v: self.amp * w * c, a: ka * s };
        Some(Anchor { seg: i, s0, c0, end })
    }

    /// Basis `which` (0: the sin-anchor part, 1: the cos-anchor part) of y'' over a period of the fast
    /// segment `seg`, written to `out[..2N+1]`.
    pub(crate) fn basis(&self, seg: usize, which: usize, out: &mut [f64]) {
        let ka = self.accel_scale(seg);
        let n = self.n_points.min(out.len());
        if seg != self.rot_seg {
            out[..n].fill(0.0);
            return;
        }
        for (o, r) in out[..n].iter_mut().zip(&self.rot) {
            *o = ka * r[which & 1];
        }
    }

    /// Write y'' at the 2N+1 evaluation points of the period starting at `t0_ns` (excitation clock)
    /// into `out[..2N+1]` and return the base motion at the period's end. Never allocates.
    #[inline]
    pub(crate) fn fill(&mut self, t0_ns: u64, out: &mut [f64]) -> BaseMotion {
        let n = self.n_points.min(out.len());
        let out = &mut out[..n];
        if n == 0 {
            return BaseMotion::default();
        }
        if let Some(a) = self.anchor(t0_ns) {
            let ka = self.accel_scale(a.seg);
            for (o, r) in out.iter_mut().zip(&self.rot) {
                *o = ka * (a.s0 * r[0] + a.c0 * r[1]);
            }
            out[n - 1] = a.end.a;
            return a.end;
        }
        // Point times from integer half-ns, so a point on a dwell boundary or a corner lands exactly.
        let t_of = |j: usize| (2 * t0_ns + j as u64 * self.step_ns) as f64 * 0.5e-9;
        let end = self.motion_s(t_of(n - 1));
        for (j, o) in out[..n - 1].iter_mut().enumerate() {
            *o = self.motion_s(t_of(j)).a;
        }
        out[n - 1] = end.a;
        end
    }

    /// Closed-form motion at `t` s, using the precomputed step phases for a stepped sine.
    fn motion_s(&self, t: f64) -> BaseMotion {
        match &self.exc {
            Excitation::SteppedSine { ramp_s, .. } if t >= 0.0 => {
                // Same step starts as `Excitation::motion`, precomputed.
                let i = self.segs.partition_point(|s| s.start_ns as f64 * 1e-9 <= t).saturating_sub(1);
                let Some(seg) = self.segs.get(i) else { return BaseMotion::default() };
                let tau = t - seg.start_ns as f64 * 1e-9;
                sine_motion(self.amp, frac(seg.phase0 + seg.freq * tau), seg.freq, 0.0, envelope(*ramp_s, t))
            }
            exc => exc.motion(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: u64 = 500_000;
    const STEP: u64 = 50_000;

    #[test]
    fn phasor_rotation_matches_sin_over_1000_s() {
        for f in [10.0, 7.25] {
            let amp = 1.0;
            let w = TAU * f;
            let exc = Excitation::Sine { amplitude_m: amp, freq_hz: f };
            let mut d = BaseDrive::new(&exc, PERIOD, STEP);
            let mut out = vec![0.0; 21];
            let quarter = (f * 4.0) as u128; // f = quarter / 4 exactly
            let mut worst = 0.0f64;
            let periods = 2_000_000u64; // 1000 s
            for k in 0..periods {
                let t0 = k * PERIOD;
                let end = d.fill(t0, &mut out);
                // Check every 97th period fully, and the end state of each.
                if k % 97 == 0 || k + 1 == periods {
                    for (j, &a) in out.iter().enumerate() {
                        let t_ns = t0 as u128 + j as u128 * STEP as u128 / 2;
                        let cyc = ((t_ns * quarter) % 4_000_000_000) as f64 / 4e9;
                        let exact = -w * w * amp * (TAU * cyc).sin();
                        worst = worst.max((a - exact).abs() / (w * w));
                    }
                    let t_ns = (t0 + PERIOD) as u128;
                    let cyc = ((t_ns * quarter) % 4_000_000_000) as f64 / 4e9;
                    worst = worst.max((end.y - (TAU * cyc).sin()).abs());
                    worst = worst.max((end.v / w - (TAU * cyc).cos()).abs());
                }
            }
            assert!(worst < 1e-12, "f {f}: worst {worst}");
        }
    }

    /// Fast and slow paths agree, and the slow path handles step boundaries and ramps.
    #[test]
    fn drive_matches_closed_form() {
        for e in super::super::tests::kinds() {
            let mut d = BaseDrive::new(&e, PERIOD, STEP);
            let mut out = vec![0.0; 21];
            for k in 0..6000u64 {
                let t0 = k * PERIOD;
                let end = d.fill(t0, &mut out);
                for (j, &a) in out.iter().enumerate() {
                    let m = e.motion((t0 + j as u64 * STEP / 2) as f64 * 1e-9);
                    assert!((a - m.a).abs() < 1e-9 * m.a.abs().max(1.0), "{e:?} k {k} j {j}: {a} vs {}", m.a);
                }
                let m = e.motion((t0 + PERIOD) as f64 * 1e-9);
                assert!((end.y - m.y).abs() < 1e-12 && (end.v - m.v).abs() < 1e-10);
            }
        }
    }
}

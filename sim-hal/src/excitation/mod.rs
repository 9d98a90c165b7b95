//! Prescribed base (shaker table) motion: y, y' and y'' in closed form.
//!
//! The shaker is electrodynamic and stiff compared with the bed, so the sim prescribes the base motion
//! instead of modelling the shaker. Every kind is analytic, so y, y' and y'' are exact at any instant.
//! Time is the excitation's own clock: 0 when it was configured or switched in
//! ([`crate::SimRig::set_excitation`]).
//!
//! The fast path that feeds the plant (a phasor per control period instead of `sin` per RK4 stage) lives
//! in `excitation/drive.rs`.

mod drive;

pub(crate) use drive::BaseDrive;

use serde::{Deserialize, Serialize};

use crate::error::{non_negative, positive, SimError};

const TAU: f64 = std::f64::consts::TAU;

/// Base motion at one instant: displacement (m), velocity (m/s), acceleration (m/s^2).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseMotion {
    /// Base displacement y, m.
    pub y: f64,
    /// Base velocity y', m/s.
    pub v: f64,
    /// Base acceleration y'', m/s^2.
    pub a: f64,
}

/// The prescribed base motion, selected by `kind = "..."` in config.
///
/// Sine-type kinds start at zero phase (y = 0, y' = A w at t = 0: the table is already moving; the
/// stepped sine and the sweeps take `ramp_s` to fade the amplitude in instead). Frequencies must be
/// below a quarter of the Nyquist frequency of the control rate ([`max_freq_hz`]), so every cycle has
/// at least 8 control samples. The triangle starts at y = 0 moving at +V.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Excitation {
    /// The base stays at rest.
    None,
    /// y = A sin(2 pi f t).
    Sine {
        /// Displacement amplitude A, m.
        amplitude_m: f64,
        /// Frequency, Hz.
        freq_hz: f64,
    },
    /// A sine dwelling at each frequency in turn, phase-continuous across steps. A step lasts
    /// `dwell_s` and then runs on to the next displacement peak (up to half a period more), where the
    /// frequency changes: y and y' stay continuous (at any other phase the table velocity A w cos(theta)
    /// would jump with w), y'' steps with w^2. After the last step it stays at the last frequency.
    /// Step starts are rounded to whole ns.
    SteppedSine {
        /// Displacement amplitude A, m.
        amplitude_m: f64,
        /// The frequencies in order, Hz.
        freqs_hz: Vec<f64>,
        /// Time at each frequency, s.
        dwell_s: f64,
        /// Amplitude fade-in from t = 0 (quintic smoothstep, so y'' stays continuous), s; 0 = none.
        #[serde(default)]
        ramp_s: f64,
    },
    /// Frequency linear in time from `f_start_hz` to `f_end_hz` over `duration_s`, then constant.
    LinearSweep {
        /// Displacement amplitude A, m.
        amplitude_m: f64,
        /// Start frequency, Hz.
        f_start_hz: f64,
        /// End frequency, Hz.
        f_end_hz: f64,
        /// Sweep time, s.
        duration_s: f64,
        /// Amplitude fade-in from t = 0, s; 0 = none.
        #[serde(default)]
        ramp_s: f64,
    },
    /// Frequency exponential in time (constant octaves per second) from `f_start_hz` to `f_end_hz`
    /// over `duration_s`, then constant. Phase = integral of frequency, in closed form.
    LogSweep {
        /// Displacement amplitude A, m.
        amplitude_m: f64,
        /// Start frequency, Hz.
        f_start_hz: f64,
        /// End frequency, Hz.
        f_end_hz: f64,
        /// Sweep time, s.
        duration_s: f64,
        /// Amplitude fade-in from t = 0, s; 0 = none.
        #[serde(default)]
        ramp_s: f64,
    },
    /// Triangle displacement between -A and +A at constant speed (the thesis 5.2.3 response-time test),
    /// with parabolic corners lasting `corner_s` (constant deceleration 2 V / corner_s) so y'' is finite.
    /// Starts at y = 0 moving up.
    Triangle {
        /// Peak displacement A, m (reached at the middle of each corner).
        amplitude_m: f64,
        /// Speed on the straight parts, m/s.
        velocity_mps: f64,
        /// Duration of each rounded corner, s; must be below 4 A / V.
        #[serde(default = "default_corner_s")]
        corner_s: f64,
    },
}

fn default_corner_s() -> f64 {
    0.005
}

impl Default for Excitation {
    /// Sine, 2 mm at 10 Hz.
    fn default() -> Self {
        Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.0 }
    }
}

/// Highest excitation frequency accepted at control period `period_ns`: a quarter of the Nyquist
/// frequency of the control rate (250 Hz at 2 kHz). Frequencies must be strictly below it.
pub fn max_freq_hz(period_ns: u64) -> f64 {
    1e9 / period_ns.max(1) as f64 / 8.0
}

/// Fractional part of `f * t_ns * 1e-9` (cycles of a frequency `f` after `t_ns`), accurate to about
/// 1e-15 cycles at any run length.
///
/// Plain `f * t` loses digits as t grows (1e-12 cycles after 1000 s at 10 Hz). Here the time is split
/// into whole seconds `s` and the remainder, and `f` into a 20-bit head and a tail (Veltkamp split),
/// so `head * s` is exact for s < 2^33 and its fractional part is exact too.
pub fn frac_cycles(f: f64, t_ns: u64) -> f64 {
    let s = (t_ns / 1_000_000_000) as f64;
    let rem_s = (t_ns % 1_000_000_000) as f64 * 1e-9;
    let c = f * 8_589_934_593.0; // 2^33 + 1
    let f_hi = c - (c - f);
    let f_lo = f - f_hi;
    let a = frac(f_hi * s);
    frac(a + (f_lo * s + f * rem_s))
}

/// x - floor(x), in [0, 1). Truncation through i64 is a single instruction on baseline x86-64,
/// where `floor` is a libm call.
#[inline]
pub(super) fn frac(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= 4.0e15 {
        // No fractional digits left (or NaN): treat as phase 0.
        return 0.0;
    }
    let r = x - (x as i64) as f64;
    let r = if r < 0.0 { r + 1.0 } else { r };
    // A tiny negative x gives 1.0 after rounding; keep the result in [0, 1).
    if r >= 1.0 {
        0.0
    } else {
        r
    }
}

/// Amplitude envelope w(t) and its two derivatives: a quintic smoothstep over `ramp_s`, 1 after.
#[inline]
pub(super) fn envelope(ramp_s: f64, t: f64) -> (f64, f64, f64) {
    if ramp_s > 0.0 && t < ramp_s {
        let s = t / ramp_s;
        let w = s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
        let w1 = 30.0 * s * s * (1.0 - s) * (1.0 - s) / ramp_s;
        let w2 = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (ramp_s * ramp_s);
        (w, w1, w2)
    } else {
        (1.0, 0.0, 0.0)
    }
}

/// y = A w(t) sin(theta(t)) with theta = 2 pi `cycles`, theta' = 2 pi `freq`, theta'' = 2 pi `dfreq`.
#[inline]
pub(super) fn sine_motion(amp: f64, cycles: f64, freq: f64, dfreq: f64, env: (f64, f64, f64)) -> BaseMotion {
    let (s, c) = (TAU * cycles).sin_cos();
    let (w, w1, w2) = env;
    let th1 = TAU * freq;
    let th2 = TAU * dfreq;
    BaseMotion {
        y: amp * w * s,
        v: amp * (w1 * s + w * th1 * c),
        a: amp * (w2 * s + 2.0 * w1 * th1 * c + w * (th2 * c - th1 * th1 * s)),
    }
}

/// Cycles, frequency and its rate of a linear sweep at `t`.
fn linear_phase(f0: f64, f1: f64, d: f64, t: f64) -> (f64, f64, f64) {
    if t < d {
        let k = (f1 - f0) / d;
        (f0 * t + 0.5 * k * t * t, f0 + k * t, k)
    } else {
        (0.5 * (f0 + f1) * d + f1 * (t - d), f1, 0.0)
    }
}

/// Cycles, frequency and its rate of a log (exponential) sweep at `t`.
fn log_phase(f0: f64, f1: f64, d: f64, t: f64) -> (f64, f64, f64) {
    let kappa = (f1 / f0).ln() / d;
    if kappa == 0.0 {
        (f0 * t, f0, 0.0)
    } else if t < d {
        let e = (kappa * t).exp();
        (f0 * (kappa * t).exp_m1() / kappa, f0 * e, f0 * kappa * e)
    } else {
        ((f1 - f0) / kappa + f1 * (t - d), f1, 0.0)
    }
}

/// Triangle with parabolic corners, `t` >= 0.
fn triangle_motion(amp: f64, vel: f64, corner: f64, t: f64) -> BaseMotion {
    let l = 2.0 * amp / vel - 0.5 * corner; // straight-part duration
    let period = 2.0 * l + 2.0 * corner;
    let ye = amp - 0.25 * vel * corner; // displacement where a corner starts
    let acc = 2.0 * vel / corner;
    let tau = t - (t / period).floor() * period;
    let (t1, t2, t3, t4) = (0.5 * l, 0.5 * l + corner, 1.5 * l + corner, 1.5 * l + 2.0 * corner);
    if tau < t1 {
        BaseMotion { y: vel * tau, v: vel, a: 0.0 }
    } else if tau < t2 {
        let s = tau - t1;
        BaseMotion { y: ye + vel * s - 0.5 * acc * s * s, v: vel - acc * s, a: -acc }
    } else if tau < t3 {
        let s = tau - t2;
        BaseMotion { y: ye - vel * s, v: -vel, a: 0.0 }
    } else if tau < t4 {
        let s = tau - t3;
        BaseMotion { y: -ye - vel * s + 0.5 * acc * s * s, v: -vel + acc * s, a: acc }
    } else {
        let s = tau - t4;
        BaseMotion { y: -ye + vel * s, v: vel, a: 0.0 }
    }
}

/// Dwell rounded to whole ns (at least 1 ns).
pub(super) fn dwell_ns(dwell_s: f64) -> u64 {
    ((dwell_s * 1e9).round() as u64).max(1)
}

/// Start (ns) and phase (cycles) of the step after one at frequency `f` that started at `start_ns` with
/// phase `phase0`: the first displacement peak (phase 1/4 or 3/4) at or after its dwell.
pub(super) fn next_step(f: f64, start_ns: u64, phase0: f64, dwell_ns: u64) -> (u64, f64) {
    let p_nom = frac(phase0 + frac_cycles(f, dwell_ns));
    let to_peak = (0.25 - p_nom).rem_euclid(0.5);
    let len = dwell_ns + (to_peak / f * 1e9).round() as u64;
    (start_ns.saturating_add(len), frac(phase0 + frac_cycles(f, len)))
}

/// The step of a stepped sine active at `t_s`: (index, start ns, phase at start). A time on a switch
/// belongs to the new step; after the last switch the last step runs on.
fn stepped_locate(freqs: &[f64], dwell_ns: u64, t_s: f64) -> Option<(usize, u64, f64)> {
    let (mut start, mut phase) = (0u64, 0.0);
    for (i, &f) in freqs.iter().enumerate() {
        if i + 1 == freqs.len() {
            return Some((i, start, phase));
        }
        let (next, next_phase) = next_step(f, start, phase, dwell_ns);
        if next as f64 * 1e-9 > t_s {
            return Some((i, start, phase));
        }
        (start, phase) = (next, next_phase);
    }
    None
}

impl Excitation {
    /// Check every field against `period_ns`, the control period the rig runs at.
    pub fn validate(&self, period_ns: u64) -> Result<(), SimError> {
        let fmax = max_freq_hz(period_ns);
        let freq = |name: &str, f: f64| {
            if f.is_finite() && f > 0.0 && f < fmax {
                Ok(())
            } else {
                Err(SimError::param(
                    name,
                    f,
                    format!("must be > 0 and < {fmax} Hz (a quarter of the Nyquist frequency of the control rate)"),
                ))
            }
        };
        match self {
            Excitation::None => Ok(()),
            Excitation::Sine { amplitude_m, freq_hz } => {
                positive("excitation.amplitude_m", *amplitude_m)?;
                freq("excitation.freq_hz", *freq_hz)
            }
            Excitation::SteppedSine { amplitude_m, freqs_hz, dwell_s, ramp_s } => {
                positive("excitation.amplitude_m", *amplitude_m)?;
                if freqs_hz.is_empty() {
                    return Err(SimError::param("excitation.freqs_hz", "[]", "must list at least one frequency"));
                }
                for (i, &f) in freqs_hz.iter().enumerate() {
                    freq(&format!("excitation.freqs_hz[{i}]"), f)?;
                }
                let t_min = period_ns as f64 * 1e-9;
                if !(dwell_s.is_finite() && *dwell_s >= t_min && *dwell_s <= 1e6) {
                    return Err(SimError::param(
                        "excitation.dwell_s",
                        dwell_s,
                        format!("must be in [{t_min}, 1e6] s (at least one control period)"),
                    ));
                }
                non_negative("excitation.ramp_s", *ramp_s)
            }
            Excitation::LinearSweep { amplitude_m, f_start_hz, f_end_hz, duration_s, ramp_s }
            | Excitation::LogSweep { amplitude_m, f_start_hz, f_end_hz, duration_s, ramp_s } => {
                positive("excitation.amplitude_m", *amplitude_m)?;
                freq("excitation.f_start_hz", *f_start_hz)?;
                freq("excitation.f_end_hz", *f_end_hz)?;
                positive("excitation.duration_s", *duration_s)?;
                non_negative("excitation.ramp_s", *ramp_s)
            }
            Excitation::Triangle { amplitude_m, velocity_mps, corner_s } => {
                positive("excitation.amplitude_m", *amplitude_m)?;
                positive("excitation.velocity_mps", *velocity_mps)?;
                let c_max = 4.0 * amplitude_m / velocity_mps;
                if !(corner_s.is_finite() && *corner_s > 0.0 && *corner_s < c_max) {
                    return Err(SimError::param(
                        "excitation.corner_s",
                        corner_s,
                        format!("must be > 0 and < 4 amplitude_m / velocity_mps = {c_max} s"),
                    ));
                }
                let f = velocity_mps / (4.0 * amplitude_m + velocity_mps * corner_s);
                if f >= fmax {
                    return Err(SimError::param(
                        "excitation.velocity_mps",
                        velocity_mps,
                        format!("gives a {f} Hz triangle; must stay below {fmax} Hz (lower the speed or raise the amplitude)"),
                    ));
                }
                Ok(())
            }
        }
    }

    /// The largest |y| the excitation reaches, m: its amplitude (the fade-ins only scale it down, the
    /// triangle peaks at A mid-corner), 0 at rest. What a shaker drive channel must be able to carry.
    pub fn peak_m(&self) -> f64 {
        match self {
            Excitation::None => 0.0,
            Excitation::Sine { amplitude_m, .. }
            | Excitation::SteppedSine { amplitude_m, .. }
            | Excitation::LinearSweep { amplitude_m, .. }
            | Excitation::LogSweep { amplitude_m, .. }
            | Excitation::Triangle { amplitude_m, .. } => amplitude_m.abs(),
        }
    }

    /// The base motion at `t_s` seconds of the excitation's clock (exact closed form; at rest for t < 0).
    pub fn motion(&self, t_s: f64) -> BaseMotion {
        if t_s.is_nan() || t_s < 0.0 {
            return BaseMotion::default();
        }
        match self {
            Excitation::None => BaseMotion::default(),
            Excitation::Sine { amplitude_m, freq_hz } => {
                sine_motion(*amplitude_m, frac(freq_hz * t_s), *freq_hz, 0.0, (1.0, 0.0, 0.0))
            }
            Excitation::SteppedSine { amplitude_m, freqs_hz, dwell_s, ramp_s } => {
                let Some((i, start, p)) = stepped_locate(freqs_hz, dwell_ns(*dwell_s), t_s) else {
                    return BaseMotion::default();
                };
                let (f, tau) = (freqs_hz[i], t_s - start as f64 * 1e-9);
                sine_motion(*amplitude_m, frac(p + f * tau), f, 0.0, envelope(*ramp_s, t_s))
            }
            Excitation::LinearSweep { amplitude_m, f_start_hz, f_end_hz, duration_s, ramp_s } => {
                let (c, f, df) = linear_phase(*f_start_hz, *f_end_hz, *duration_s, t_s);
                sine_motion(*amplitude_m, frac(c), f, df, envelope(*ramp_s, t_s))
            }
            Excitation::LogSweep { amplitude_m, f_start_hz, f_end_hz, duration_s, ramp_s } => {
                let (c, f, df) = log_phase(*f_start_hz, *f_end_hz, *duration_s, t_s);
                sine_motion(*amplitude_m, frac(c), f, df, envelope(*ramp_s, t_s))
            }
            Excitation::Triangle { amplitude_m, velocity_mps, corner_s } => {
                triangle_motion(*amplitude_m, *velocity_mps, *corner_s, t_s)
            }
        }
    }

    /// Index of the stepped-sine step active at `t_s` (the last one after the sequence ends);
    /// `None` for the other kinds.
    pub fn current_step(&self, t_s: f64) -> Option<usize> {
        match self {
            Excitation::SteppedSine { freqs_hz, dwell_s, .. } => {
                stepped_locate(freqs_hz, dwell_ns(*dwell_s), t_s.max(0.0)).map(|(i, _, _)| i)
            }
            _ => None,
        }
    }

    /// Instantaneous excitation frequency at `t_s`, Hz (the repetition rate for a triangle);
    /// `None` when at rest.
    pub fn frequency_hz(&self, t_s: f64) -> Option<f64> {
        let t = t_s.max(0.0);
        match self {
            Excitation::None => None,
            Excitation::Sine { freq_hz, .. } => Some(*freq_hz),
            Excitation::SteppedSine { freqs_hz, .. } => self.current_step(t).map(|i| freqs_hz[i]),
            Excitation::LinearSweep { f_start_hz, f_end_hz, duration_s, .. } => {
                Some(linear_phase(*f_start_hz, *f_end_hz, *duration_s, t).1)
            }
            Excitation::LogSweep { f_start_hz, f_end_hz, duration_s, .. } => {
                Some(log_phase(*f_start_hz, *f_end_hz, *duration_s, t).1)
            }
            Excitation::Triangle { amplitude_m, velocity_mps, corner_s } => {
                Some(velocity_mps / (4.0 * amplitude_m + velocity_mps * corner_s))
            }
        }
    }

    /// Start times of a stepped sine's steps, ns on the excitation's clock (the first is 0); empty for
    /// the other kinds. Step i + 1 starts at the first displacement peak at or after step i's dwell.
    pub fn step_starts_ns(&self) -> Vec<u64> {
        let Excitation::SteppedSine { freqs_hz, dwell_s, .. } = self else { return Vec::new() };
        let dn = dwell_ns(*dwell_s);
        let (mut start, mut phase) = (0u64, 0.0);
        let mut out = Vec::with_capacity(freqs_hz.len());
        for &f in freqs_hz {
            out.push(start);
            (start, phase) = next_step(f, start, phase, dn);
        }
        out
    }

    /// Length of a finite programme (stepped sine: up to the end of the last dwell; sweeps: the
    /// sweep), s. `None` for endless kinds. After it the excitation holds its last frequency.
    pub fn duration_s(&self) -> Option<f64> {
        match self {
            Excitation::SteppedSine { freqs_hz, dwell_s, .. } => {
                let dn = dwell_ns(*dwell_s);
                let (_, start, _) = stepped_locate(freqs_hz, dn, f64::INFINITY)?;
                Some((start + dn) as f64 * 1e-9)
            }
            Excitation::LinearSweep { duration_s, .. } | Excitation::LogSweep { duration_s, .. } => Some(*duration_s),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: u64 = 500_000;

    pub(super) fn kinds() -> Vec<Excitation> {
        vec![
            Excitation::None,
            Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.0 },
            Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![5.0, 7.5, 12.0], dwell_s: 1.0, ramp_s: 0.3 },
            Excitation::LinearSweep {
                amplitude_m: 1e-3,
                f_start_hz: 5.0,
                f_end_hz: 15.0,
                duration_s: 2.0,
                ramp_s: 0.2,
            },
            Excitation::LogSweep { amplitude_m: 1e-3, f_start_hz: 5.0, f_end_hz: 15.0, duration_s: 2.0, ramp_s: 0.0 },
            Excitation::Triangle { amplitude_m: 2e-3, velocity_mps: 0.047, corner_s: 0.01 },
        ]
    }

    /// Numerical derivatives (central differences) agree with the analytic y' and y''.
    #[test]
    fn derivatives_are_consistent_for_every_kind() {
        let dt = 1e-6;
        for e in kinds() {
            e.validate(PERIOD).unwrap();
            for k in 0..400 {
                let t = 0.0137 + k as f64 * 0.00731; // 0 .. 2.9 s, off the grid of any boundary
                                                     // Skip points within 2 dt of a kink (triangle corners, step and sweep ends).
                let (m0, mm, mp) = (e.motion(t), e.motion(t - dt), e.motion(t + dt));
                let dy = (mp.y - mm.y) / (2.0 * dt);
                let dv = (mp.v - mm.v) / (2.0 * dt);
                let ascale = m0.a.abs().max(1.0);
                let vscale = m0.v.abs().max(1e-3);
                let kink = (mp.a - m0.a).abs() > 1e-3 * ascale + (m0.a - mm.a).abs() * 10.0;
                if kink {
                    continue;
                }
                assert!((dy - m0.v).abs() < 1e-6 * vscale, "{e:?} t={t}: dy {dy} vs v {}", m0.v);
                assert!((dv - m0.a).abs() < 1e-4 * ascale, "{e:?} t={t}: dv {dv} vs a {}", m0.a);
            }
        }
    }

    #[test]
    fn triangle_shape() {
        let e = Excitation::Triangle { amplitude_m: 2e-3, velocity_mps: 0.05, corner_s: 0.01 };
        let mut ymax = f64::MIN;
        let mut ymin = f64::MAX;
        let mut t = 0.0;
        while t < 1.0 {
            let m = e.motion(t);
            ymax = ymax.max(m.y);
            ymin = ymin.min(m.y);
            assert!(m.v.abs() <= 0.05 + 1e-12);
            assert!(m.a.abs() <= 2.0 * 0.05 / 0.01 + 1e-9);
            t += 1e-5;
        }
        assert!((ymax - 2e-3).abs() < 1e-8 && (ymin + 2e-3).abs() < 1e-8, "{ymin} {ymax}");
        // Continuity of y and y' through every segment edge.
        let mut prev = e.motion(0.0);
        let mut t = 1e-6;
        while t < 0.5 {
            let m = e.motion(t);
            assert!((m.y - prev.y).abs() < 0.06 * 1e-6 + 1e-12);
            assert!((m.v - prev.v).abs() < 10.0 * 1e-6 + 1e-12);
            prev = m;
            t += 1e-6;
        }
    }

    #[test]
    fn stepped_sine_steps_at_peaks_and_is_continuous() {
        let e =
            Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![5.0, 7.3, 11.1], dwell_s: 0.52, ramp_s: 0.0 };
        // Step 0 (5 Hz from phase 0): dwell ends at phase 2.6 cycles, next peak at 2.75 -> 0.55 s.
        assert_eq!(e.current_step(0.0), Some(0));
        assert_eq!(e.current_step(0.5499), Some(0));
        assert_eq!(e.current_step(0.5501), Some(1));
        assert_eq!(e.current_step(100.0), Some(2));
        assert_eq!(Excitation::default().current_step(1.0), None);
        let mut switches = Vec::new();
        let mut t = 1e-4;
        while t < 2.0 {
            if e.current_step(t) != e.current_step(t - 1e-4) {
                // Bisect the switch instant, then compare both sides 1 ns around it.
                let (mut lo, mut hi) = (t - 1e-4, t);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if e.current_step(mid) == e.current_step(lo) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                let (a, b) = (e.motion(hi - 1e-9), e.motion(hi + 1e-9));
                assert!((a.y - b.y).abs() < 1e-12, "y jumps at {hi}");
                assert!((a.v - b.v).abs() < 1e-6, "v jumps at {hi}: {} {}", a.v, b.v);
                assert!((b.y.abs() - 1e-3).abs() < 1e-12, "switch off a peak at {hi}: y {}", b.y);
                assert!((a.a - b.a).abs() > 1.0, "y'' should step with w^2 at {hi}");
                switches.push(hi);
            }
            t += 1e-4;
        }
        assert_eq!(switches.len(), 2);
        assert!((switches[0] - 0.55).abs() < 2e-4, "{switches:?}");
        let d = e.duration_s().unwrap();
        assert!(d > switches[1] + 0.52 - 1e-3 && d < switches[1] + 0.52 + 1e-3, "{d} {switches:?}");
    }

    #[test]
    fn frac_cycles_is_exact_for_binary_frequencies() {
        // 7.25 Hz = 29/4: the exact phase after t_ns is (29 t_ns mod 4e9) / 4e9.
        for &t_ns in &[0u64, 1, 499_999, 1_000_000_000, 123_456_789_012, 999_999_999_999, 3_600_000_000_017] {
            let exact = ((t_ns as u128 * 29) % 4_000_000_000) as f64 / 4e9;
            let got = frac_cycles(7.25, t_ns);
            assert!((got - exact).abs() < 1e-15, "t_ns {t_ns}: {got} vs {exact}");
        }
    }

    /// The fast path (anchor + precomputed rotations) equals sin() of the exact phase to 1e-12 over
    /// 1000 s, at every RK4 evaluation point.
    #[test]
    fn validation_names_fields() {
        let bad = [
            (Excitation::Sine { amplitude_m: f64::NAN, freq_hz: 10.0 }, "amplitude_m"),
            (Excitation::Sine { amplitude_m: 1e-3, freq_hz: 250.0 }, "freq_hz"),
            (Excitation::Sine { amplitude_m: 1e-3, freq_hz: 0.0 }, "freq_hz"),
            (Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![], dwell_s: 1.0, ramp_s: 0.0 }, "freqs_hz"),
            (
                Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![5.0, 300.0], dwell_s: 1.0, ramp_s: 0.0 },
                "freqs_hz[1]",
            ),
            (Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![5.0], dwell_s: 0.0, ramp_s: 0.0 }, "dwell_s"),
            (Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![5.0], dwell_s: 1.0, ramp_s: -1.0 }, "ramp_s"),
            (
                Excitation::LinearSweep {
                    amplitude_m: 1e-3,
                    f_start_hz: 5.0,
                    f_end_hz: 1e3,
                    duration_s: 1.0,
                    ramp_s: 0.0,
                },
                "f_end_hz",
            ),
            (
                Excitation::LogSweep {
                    amplitude_m: 1e-3,
                    f_start_hz: -5.0,
                    f_end_hz: 15.0,
                    duration_s: 1.0,
                    ramp_s: 0.0,
                },
                "f_start_hz",
            ),
            (
                Excitation::LogSweep {
                    amplitude_m: 1e-3,
                    f_start_hz: 5.0,
                    f_end_hz: 15.0,
                    duration_s: 0.0,
                    ramp_s: 0.0,
                },
                "duration_s",
            ),
            (Excitation::Triangle { amplitude_m: -1e-3, velocity_mps: 0.05, corner_s: 0.01 }, "amplitude_m"),
            (Excitation::Triangle { amplitude_m: 1e-3, velocity_mps: 0.0, corner_s: 0.01 }, "velocity_mps"),
            (Excitation::Triangle { amplitude_m: 1e-3, velocity_mps: 0.05, corner_s: 0.1 }, "corner_s"),
            (Excitation::Triangle { amplitude_m: 1e-3, velocity_mps: 5.0, corner_s: 1e-4 }, "velocity_mps"),
        ];
        for (e, field) in bad {
            let msg = e.validate(PERIOD).expect_err(field).to_string();
            assert!(msg.contains(field), "{msg} should name {field}");
        }
        for e in kinds() {
            e.validate(PERIOD).unwrap();
        }
    }
}

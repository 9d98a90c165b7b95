//! Synchronous (phase-binned) averaging: the mean waveform of a signal over many excitation periods.
//!
//! Each sample goes into one of up to [`BINS`] bins by its phase in the excitation period; a bin's
//! mean is the periodic part at that phase, with the noise averaged down by the number of periods.
//! Unlike a truncated Fourier series it follows jumps (an on-off damper's force, an MR damper's
//! friction) without Gibbs overshoot; a jump is only smeared over one bin. Fixed size, so it streams.

/// Most phase bins per period (fewer when a period has fewer samples, so that every bin fills even
/// when the samples fall on the same phases in every period, e.g. 20 Hz at 2 kHz).
pub const BINS: usize = 128;

/// Phase-binned sums of `S` signals.
#[derive(Debug, Clone)]
pub struct PhaseAverage<const S: usize> {
    freq_hz: f64,
    bins: usize,
    /// Sums, bin-major: `sum[b * S + m]`.
    sum: Vec<f64>,
    n: Vec<u32>,
}

impl<const S: usize> PhaseAverage<S> {
    /// Averages over periods of `freq_hz` for samples every `dt_s`.
    pub fn new(freq_hz: f64, dt_s: f64) -> Self {
        let per_period = 1.0 / (freq_hz * dt_s);
        let bins = if per_period.is_finite() { (per_period.floor() as usize).clamp(1, BINS) } else { BINS };
        Self { freq_hz, bins, sum: vec![0.0; bins * S], n: vec![0; bins] }
    }

    /// Phase bins in use.
    pub fn bins(&self) -> usize {
        self.bins
    }

    /// Add the samples at `t_s` (seconds on any clock that is the same for the whole average).
    #[inline]
    pub fn push(&mut self, t_s: f64, y: [f64; S]) {
        let c = self.freq_hz * t_s;
        let phase = c - c.floor();
        let b = ((phase * self.bins as f64) as usize).min(self.bins - 1);
        self.n[b] += 1;
        for (m, v) in y.iter().enumerate() {
            self.sum[b * S + m] += v;
        }
    }

    /// Largest |bin mean| of signal `m`, less the mean of the bin means when `remove_mean`; NaN while a
    /// bin is empty (too short a window).
    pub fn max_abs(&self, m: usize, remove_mean: bool) -> f64 {
        if self.n.contains(&0) || m >= S {
            return f64::NAN;
        }
        let means: Vec<f64> = (0..self.bins).map(|b| self.sum[b * S + m] / self.n[b] as f64).collect();
        let offset = if remove_mean { means.iter().sum::<f64>() / self.bins as f64 } else { 0.0 };
        means.iter().map(|v| (v - offset).abs()).fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_a_square_wave_without_overshoot() {
        let (f, dt) = (7.3, 5e-4);
        let mut a = PhaseAverage::<1>::new(f, dt);
        assert_eq!(a.bins(), 128);
        for k in 0..40_000 {
            let t = k as f64 * dt;
            let sq = if (f * t).fract() < 0.5 { 1.0 } else { -1.0 };
            // Deterministic "noise" that averages out.
            a.push(t, [0.2 + sq + 0.3 * ((k * 7919 % 1000) as f64 / 500.0 - 1.0)]);
        }
        assert!((a.max_abs(0, true) - 1.0).abs() < 0.03, "{}", a.max_abs(0, true));
        assert!((a.max_abs(0, false) - 1.2).abs() < 0.03);
        assert!(PhaseAverage::<1>::new(1.0, dt).max_abs(0, false).is_nan());
    }

    #[test]
    fn commensurate_sampling_fills_every_bin() {
        // 20 Hz at 2 kHz: 100 samples per period, always at the same 100 phases.
        let mut a = PhaseAverage::<1>::new(20.0, 5e-4);
        assert_eq!(a.bins(), 100);
        for k in 0..2000 {
            let t = k as f64 * 5e-4;
            a.push(t, [(std::f64::consts::TAU * 20.0 * t).sin()]);
        }
        assert!((a.max_abs(0, false) - 1.0).abs() < 1e-3, "{}", a.max_abs(0, false));
    }
}

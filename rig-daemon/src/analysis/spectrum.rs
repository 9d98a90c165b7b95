//! Amplitude spectrum of x'' (thesis fig. 47: on-off laws put energy at 3 w, 5 w, ...).
//!
//! The window holds a whole number of excitation periods, so the harmonics fall on bins; a periodic
//! Hann window keeps what leaks from the mean and from non-synchronous content to the neighbouring bins.
//! Amplitudes are corrected for the window's coherent gain (a sine of amplitude A reads A on its bin).

use rustfft::num_complex::Complex;
use rustfft::FftPlanner;

use super::report::{Peak, Spectrum};

/// Most samples transformed (2^18: 131 s at 2 kHz).
pub const MAX_FFT: usize = 1 << 18;
/// Peaks reported.
const PEAKS: usize = 8;
/// Most points kept for the plot.
const CURVE_POINTS: usize = 4000;

/// Spectrum of `x` sampled every `dt` s, for an excitation at `f_exc` Hz; `wn2y` normalises amplitudes
/// to eta. Fewer than 16 samples give an empty spectrum.
pub fn amplitude_spectrum(x: &[f64], dt: f64, f_exc: f64, wn2y: f64) -> Spectrum {
    let n = x.len();
    let df = 1.0 / (n.max(1) as f64 * dt);
    if n < 16 {
        return Spectrum { samples: n, resolution_hz: df, peaks: Vec::new(), h3_over_h1: f64::NAN, curve: Vec::new() };
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let w = 0.5 * (1.0 - (std::f64::consts::TAU * i as f64 / n as f64).cos());
            Complex::new((v - mean) * w, 0.0)
        })
        .collect();
    FftPlanner::new().plan_fft_forward(n).process(&mut buf);
    // Coherent gain of the Hann window is 1/2: a one-sided amplitude is 2 |X| / (n / 2).
    let half = n / 2;
    let amp: Vec<f64> = buf[..=half].iter().map(|c| 4.0 * c.norm() / n as f64).collect();
    let bin_of = |f: f64| (f / df).round() as usize;
    let near_max = |k: usize| -> f64 {
        if k == 0 || k + 1 > half {
            return f64::NAN;
        }
        amp[k - 1].max(amp[k]).max(amp[k + 1])
    };
    let h1 = near_max(bin_of(f_exc));
    let h3 = near_max(bin_of(3.0 * f_exc));
    // Local maxima above rounding dust (a clean synthetic signal has no noise floor).
    let floor = 1e-9 * amp.iter().copied().fold(0.0, f64::max);
    let mut peaks: Vec<(usize, f64)> = (2..half)
        .filter(|&k| amp[k] > floor && amp[k] >= amp[k - 1] && amp[k] > amp[k + 1])
        .map(|k| (k, amp[k]))
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    peaks.truncate(PEAKS);
    let peaks = peaks
        .into_iter()
        .map(|(k, a)| {
            let f = k as f64 * df;
            Peak { freq_hz: f, order: f / f_exc, amplitude_mps2: a, eta: a / wn2y }
        })
        .collect();
    let top = bin_of(10.5 * f_exc).clamp(1, half);
    let step = top.div_ceil(CURVE_POINTS).max(1);
    let curve = (0..=top)
        .step_by(step)
        .map(|k| {
            let a = amp[k..(k + step).min(top + 1)].iter().copied().fold(0.0, f64::max);
            (k as f64 * df, a)
        })
        .collect();
    Spectrum { samples: n, resolution_hz: df, peaks, h3_over_h1: h3 / h1, curve }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harmonics_on_bins_read_their_amplitude() {
        let (dt, f) = (5e-4, 7.5);
        // 30 periods exactly.
        let n = (30.0 / f / dt) as usize;
        let w = std::f64::consts::TAU * f;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 * dt;
                0.2 + 2.0 * (w * t).sin() + 0.3 * (3.0 * w * t + 1.0).cos() + 0.1 * (5.0 * w * t).sin()
            })
            .collect();
        let s = amplitude_spectrum(&x, dt, f, 2.0);
        assert_eq!(s.samples, n);
        assert!((s.h3_over_h1 - 0.15).abs() < 1e-9, "{}", s.h3_over_h1);
        assert_eq!(s.peaks.len(), 3, "{:?}", s.peaks);
        let orders: Vec<f64> = s.peaks.iter().map(|p| p.order).collect();
        assert!((orders[0] - 1.0).abs() < 1e-9 && (orders[1] - 3.0).abs() < 1e-9 && (orders[2] - 5.0).abs() < 1e-9);
        assert!((s.peaks[0].amplitude_mps2 - 2.0).abs() < 1e-9 && (s.peaks[0].eta - 1.0).abs() < 1e-9);
        assert!(!s.curve.is_empty() && s.curve.len() <= CURVE_POINTS + 1);
    }

    #[test]
    fn tiny_input_is_empty_not_a_panic() {
        let s = amplitude_spectrum(&[1.0; 3], 5e-4, 10.0, 1.0);
        assert!(s.peaks.is_empty() && s.h3_over_h1.is_nan());
        let s = amplitude_spectrum(&[], 5e-4, 10.0, 1.0);
        assert_eq!(s.samples, 0);
    }
}

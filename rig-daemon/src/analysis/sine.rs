//! Steady-state figures of a sine step from the logged measured signals.
//!
//! The window starts at the first record at or after the step's start + settle and covers a whole
//! number of excitation periods, as many as fit before the step's planned end. Records are taken by
//! cycle index, so a dropped record leaves a hole rather than shifting the time base. Because the step
//! may end early (a killed run, a truncated file), the accumulator is checkpointed at every period
//! boundary: the figures always come from whole periods. Only records whose a_mass and x_rel are
//! fresh enter the fit; the others are counted.

use super::harmonic_fit::{Fit, HarmonicFit, HARMONICS};
use super::phase_average::PhaseAverage;
use super::report::SineResult;
use super::spectrum::{amplitude_spectrum, MAX_FFT};
use super::stats::fresh;
use crate::record::Record;
use crate::sweep::NONSYNC_FLAG;

/// What a sine step is and where it lies in the log.
#[derive(Debug, Clone)]
pub struct SineSetup {
    /// Excitation frequency, Hz.
    pub freq_hz: f64,
    /// Base amplitude Y, m.
    pub amplitude_m: f64,
    /// Settling time from the step's start, s.
    pub settle_s: f64,
    /// Also compute the FFT spectrum.
    pub spectrum: bool,
    /// Natural frequency, Hz (`None`: eta cannot be normalised).
    pub natural_freq_hz: Option<f64>,
    /// Control period, s.
    pub period_s: f64,
    /// Sample time of the step's first record, ns.
    pub start_t_ns: u64,
    /// Cycle at which the step ends (the next step's first cycle); `None`: at the end of the log.
    pub end_cycle: Option<u64>,
    /// Quadrant damping ratios for the averaging prediction (ideal damper only).
    pub quadrant_zetas: Option<[f64; 4]>,
}

#[derive(Debug, Clone)]
struct Acc {
    fit: HarmonicFit<2>,
    sync: PhaseAverage<2>,
    used: u64,
    skipped: u64,
    records: u64,
    i_sum: f64,
    fail_safe: u64,
}

/// Streaming analyser of one sine step.
#[derive(Debug, Clone)]
pub struct SineAnalyzer {
    setup: SineSetup,
    /// (cycle, t_ns) of the window's first record.
    w0: Option<(u64, u64)>,
    planned_periods: Option<u64>,
    n_planned: Option<u64>,
    acc: Acc,
    /// (periods, accumulator over them).
    checkpoint: Option<(u64, Acc)>,
    periods_done: u64,
    last_index: Option<u64>,
    spec_buf: Option<Vec<f64>>,
    last_a: f64,
}

impl SineAnalyzer {
    /// A new analyser.
    pub fn new(setup: SineSetup) -> SineAnalyzer {
        let acc = Acc {
            fit: HarmonicFit::new(setup.freq_hz),
            sync: PhaseAverage::new(setup.freq_hz, setup.period_s),
            used: 0,
            skipped: 0,
            records: 0,
            i_sum: 0.0,
            fail_safe: 0,
        };
        SineAnalyzer {
            spec_buf: setup.spectrum.then(Vec::new),
            setup,
            w0: None,
            planned_periods: None,
            n_planned: None,
            acc,
            checkpoint: None,
            periods_done: 0,
            last_index: None,
            last_a: 0.0,
        }
    }

    /// Sample index (from the window's start) at which period `j` starts.
    fn boundary(&self, j: u64) -> u64 {
        (j as f64 / (self.setup.freq_hz * self.setup.period_s)).round() as u64
    }

    /// Add the step's next record.
    pub fn push(&mut self, r: &Record) {
        let (c0, t0) = match self.w0 {
            Some(w) => w,
            None => {
                let settle_ns = (self.setup.settle_s * 1e9).round().max(0.0) as u64;
                if r.t_ns < self.setup.start_t_ns.saturating_add(settle_ns) {
                    return;
                }
                self.start_window(r);
                (r.cycle, r.t_ns)
            }
        };
        let Some(i) = r.cycle.checked_sub(c0) else { return };
        if self.n_planned.is_some_and(|n| i >= n) {
            return;
        }
        while self.planned_periods.is_none_or(|p| self.periods_done < p) && self.boundary(self.periods_done + 1) <= i {
            self.periods_done += 1;
            self.checkpoint = Some((self.periods_done, self.acc.clone()));
        }
        let a = &mut self.acc;
        a.records += 1;
        a.i_sum += r.current_a;
        a.fail_safe += r.fail_safe.is_some() as u64;
        let ok = fresh(r.status[1], r.a_mass) && fresh(r.status[2], r.x_rel);
        if ok {
            let t = r.t_ns.wrapping_sub(t0) as i64 as f64 * 1e-9;
            a.fit.push(t, [r.x_rel, r.a_mass]);
            a.sync.push(t, [r.x_rel, r.a_mass]);
            a.used += 1;
            self.last_a = r.a_mass;
        } else {
            a.skipped += 1;
        }
        if let Some(buf) = self.spec_buf.as_mut() {
            // Holes and non-fresh samples hold the last fresh value (the FFT needs uniform samples).
            let want = (i as usize).saturating_add(1).min(MAX_FFT);
            while buf.len() < want {
                buf.push(self.last_a);
            }
        }
        self.last_index = Some(i);
    }

    fn start_window(&mut self, r: &Record) {
        self.w0 = Some((r.cycle, r.t_ns));
        if let Some(end) = self.setup.end_cycle {
            let avail = end.saturating_sub(r.cycle);
            let p = (avail as f64 * self.setup.period_s * self.setup.freq_hz + 1e-6).floor() as u64;
            self.planned_periods = Some(p);
            self.n_planned = Some(self.boundary(p).min(avail));
        }
    }

    /// The figures over the whole periods measured, and warnings (cut short, skipped samples); an
    /// error text when there are none.
    pub fn finish(&self) -> Result<(SineResult, Vec<String>), String> {
        let s = &self.setup;
        let Some((_, t0)) = self.w0 else {
            return Err(format!("the step ended before its {} s of settling were over: nothing measured", s.settle_s));
        };
        let Some(fnat) = s.natural_freq_hz else {
            return Err("no natural frequency: the log's config does not parse and its plan gives none".into());
        };
        let n_seen = self.last_index.map_or(0, |i| i + 1);
        let complete = self.n_planned.is_some_and(|n| n_seen >= n);
        let (periods, acc, n_samples) = if complete {
            (self.planned_periods.unwrap_or(0), &self.acc, self.n_planned.unwrap_or(0))
        } else if self.boundary(self.periods_done + 1) == n_seen {
            (self.periods_done + 1, &self.acc, n_seen)
        } else {
            match &self.checkpoint {
                Some((p, a)) => (*p, a, self.boundary(*p)),
                None => (0, &self.acc, 0),
            }
        };
        if periods == 0 {
            return Err(format!("under one excitation period ({:.4} s) measured after settling", 1.0 / s.freq_hz));
        }
        let Some([xr, acc_fit]) = acc.fit.solve() else {
            return Err(format!("too few fresh samples ({}) to fit the mean and harmonics 1..7", acc.used));
        };
        let y = s.amplitude_m;
        let wn2y = (std::f64::consts::TAU * fnat).powi(2) * y;
        let r = s.freq_hz / fnat;
        let nonsync = 2f64.sqrt() * xr.residual_rms / y;
        let pred = s.quadrant_zetas.map(|z| controllers::averaging::predict(z, r));
        let mut eta_harmonics = [0.0; HARMONICS];
        for (h, a) in eta_harmonics.iter_mut().zip(acc_fit.amplitude.iter()) {
            *h = a / wn2y;
        }
        let spectrum = self.spec_buf.as_ref().map(|buf| {
            let n = if (n_samples as usize) <= MAX_FFT {
                n_samples as usize
            } else {
                let p = (MAX_FFT as f64 * s.freq_hz * s.period_s).floor() as u64;
                self.boundary(p) as usize
            };
            amplitude_spectrum(&buf[..n.min(buf.len())], s.period_s, s.freq_hz, wn2y)
        });
        let mut warnings = Vec::new();
        if let Some(p) = self.planned_periods.filter(|&p| periods < p) {
            warnings.push(format!("measured {periods} of {p} planned periods: the step ended early"));
        }
        if acc.skipped > 0 {
            warnings.push(format!(
                "{} of {} records in the window skipped (a_mass or x_rel not fresh)",
                acc.skipped, acc.records
            ));
        }
        let records = acc.records.max(1) as f64;
        let result = SineResult {
            freq_hz: s.freq_hz,
            amplitude_m: y,
            r,
            settle_s: s.settle_s,
            window_start_s: t0.saturating_sub(s.start_t_ns) as f64 * 1e-9,
            periods,
            planned_periods: self.planned_periods,
            samples: acc.used,
            skipped: acc.skipped,
            eta: acc_fit.max_abs / wn2y,
            lambda: xr.max_abs / y,
            // x' is periodic in a steady state, so x'' has no mean: a fitted one is the accelerometer's bias.
            eta_periodic: periodic_max_abs(&Fit { mean: 0.0, ..acc_fit }) / wn2y,
            accel_offset: acc_fit.mean / wn2y,
            eta_sync: acc.sync.max_abs(1, true) / wn2y,
            lambda_sync: acc.sync.max_abs(0, false) / y,
            lambda_periodic: periodic_max_abs(&xr) / y,
            eta_h1: acc_fit.amplitude[0] / wn2y,
            lambda_h1: xr.amplitude[0] / y,
            eta_harmonics,
            mean_offset: xr.mean / y,
            nonsync,
            nonsync_flag: nonsync > NONSYNC_FLAG,
            mean_current_a: acc.i_sum / records,
            fail_safe_share: acc.fail_safe as f64 / records,
            predicted_eta: pred.map(|p| p.eta),
            predicted_lambda: pred.map(|p| p.lambda),
            spectrum,
        };
        Ok((result, warnings))
    }
}

/// Points per period on which the fitted periodic part is evaluated (harmonic 7 gets 585 each).
const GRID: usize = 4096;

/// Largest |mean + sum_k A_k sin(k theta + phase_k)| over one period.
pub fn periodic_max_abs(fit: &Fit) -> f64 {
    let mut max: f64 = 0.0;
    for g in 0..GRID {
        let theta = std::f64::consts::TAU * g as f64 / GRID as f64;
        let mut v = fit.mean;
        for k in 0..HARMONICS {
            v += fit.amplitude[k] * ((k + 1) as f64 * theta + fit.phase[k]).sin();
        }
        max = max.max(v.abs());
    }
    max
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(end_cycle: Option<u64>) -> SineSetup {
        SineSetup {
            freq_hz: 10.0,
            amplitude_m: 1e-3,
            settle_s: 0.5,
            spectrum: true,
            natural_freq_hz: Some(5.0),
            period_s: 5e-4,
            start_t_ns: 0,
            end_cycle,
            quadrant_zetas: None,
        }
    }

    fn rec(k: u64, noise: f64) -> Record {
        let t = k as f64 * 5e-4;
        let w = std::f64::consts::TAU * 10.0;
        Record {
            cycle: k,
            t_ns: k * 500_000,
            x_rel: 2e-3 * (w * t).sin() + 1e-4,
            a_mass: 3.0 * (w * t + 0.3).sin()
                + 0.5 * (3.0 * w * t).sin()
                + noise * ((k * 7919 % 1000) as f64 / 500.0 - 1.0),
            ..Record::default()
        }
    }

    #[test]
    fn whole_periods_and_figures() {
        // 3 s step: 0.5 s settle, 2.5 s = 25 periods.
        let mut a = SineAnalyzer::new(setup(Some(6000)));
        for k in 0..6000 {
            a.push(&rec(k, 0.0));
        }
        let (r, w) = a.finish().unwrap();
        assert_eq!((r.periods, r.planned_periods, r.samples), (25, Some(25), 5000));
        assert!(w.is_empty(), "{w:?}");
        let wn2y = (std::f64::consts::TAU * 5.0).powi(2) * 1e-3;
        assert!((r.eta_h1 - 3.0 / wn2y).abs() < 1e-6 * r.eta_h1);
        assert!((r.eta_harmonics[2] - 0.5 / wn2y).abs() < 1e-6);
        assert!((r.lambda_h1 - 2.0).abs() < 1e-6 && (r.mean_offset - 0.1).abs() < 1e-6);
        assert!((r.lambda_periodic - 2.1).abs() < 1e-4 && (r.lambda - 2.1).abs() < 1e-3);
        assert!(r.nonsync < 1e-6);
        let sp = r.spectrum.unwrap();
        assert_eq!(sp.samples, 5000);
        assert!((sp.h3_over_h1 - 0.5 / 3.0).abs() < 1e-3, "{}", sp.h3_over_h1);
    }

    #[test]
    fn cut_short_uses_last_whole_period_and_noise_is_filtered() {
        let mut a = SineAnalyzer::new(setup(Some(20_000)));
        // Ends 12.3 periods into the window.
        for k in 0..(1000 + 2460) {
            a.push(&rec(k, 0.5));
        }
        let (r, w) = a.finish().unwrap();
        assert_eq!(r.periods, 12);
        assert_eq!(r.samples, 2400);
        assert!(w.iter().any(|w| w.contains("12 of")), "{w:?}");
        // Raw Max-Max carries the noise, the periodic part does not.
        let wn2y = (std::f64::consts::TAU * 5.0).powi(2) * 1e-3;
        let clean = {
            let mut b = SineAnalyzer::new(setup(Some(20_000)));
            for k in 0..3400 {
                b.push(&rec(k, 0.0));
            }
            b.finish().unwrap().0
        };
        assert!(r.eta > clean.eta + 0.3 / wn2y, "{} {}", r.eta, clean.eta);
        assert!((r.eta_periodic - clean.eta_periodic).abs() < 0.02 * clean.eta_periodic);
    }

    #[test]
    fn nothing_measured_is_an_error() {
        let mut a = SineAnalyzer::new(setup(Some(1200)));
        for k in 0..900 {
            a.push(&rec(k, 0.0));
        }
        assert!(a.finish().unwrap_err().contains("settling"));
        let mut a = SineAnalyzer::new(setup(None));
        for k in 0..1100 {
            a.push(&rec(k, 0.0));
        }
        assert!(a.finish().unwrap_err().contains("under one"));
    }
}

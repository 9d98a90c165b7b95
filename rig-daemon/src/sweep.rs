//! Stepped-sine sweeps in lockstep: one independent simulation per (law, frequency) point, run in
//! parallel, each settled and then measured over a whole number of excitation periods.
//!
//! Per point: Max-Max eta and lambda (thesis 3.1), first-harmonic eta and lambda, harmonics 3/5/7 of
//! x'', the mean offset of x_r, and the non-synchronous part of x_r (what a fit of the mean and
//! harmonics 1..7 leaves over). Over the sweep: RMS figures (eq. 3-22 / 3-23) and, for the ideal
//! damper, a prediction for comparison: on the bed the method of averaging, on the quarter car
//! (`[sim] model = "quarter-car"`, docs/quarter-car.md) the closed-form linear response for the
//! passive law (the switching laws have none). On the car x'' is the sprung mass's, x_r the stroke,
//! w_n its w_b = sqrt(k1 / m_b) and Y the road amplitude (thesis eq. 1-13, 1-14).

use controllers::averaging;
use controllers::current_map::CurrentMap;
use controllers::{LawKind, ParamError};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim_hal::{DamperConfig, Excitation, SimConfig, SimModel};

use crate::analysis::harmonic_fit::HarmonicFit;
use crate::cycle::{CycleConfig, SignSource};
use crate::lockstep::{Lockstep, LockstepError};

/// A non-synchronous part above this (amplitude over Y) flags a point as not periodic.
pub const NONSYNC_FLAG: f64 = 0.1;

/// What the sweep's points are given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Axis {
    /// Dimensionless frequency ratio r = w / w_n.
    R,
    /// Excitation frequency in Hz (rig units).
    Hz,
}

/// A sweep: laws x points on one simulated rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    /// The simulated rig (its excitation is replaced per point).
    pub sim: SimConfig,
    /// The cycle (its law is replaced by each of `laws`).
    pub cycle: CycleConfig,
    /// Laws to sweep.
    pub laws: Vec<LawKind>,
    /// Unit of `points`.
    pub axis: Axis,
    /// Sweep points, in `axis` units.
    pub points: Vec<f64>,
    /// Base displacement amplitude Y, m.
    pub amplitude_m: f64,
    /// Simulated time before measuring, s.
    pub settle_s: f64,
    /// Measured window, s (rounded down to whole excitation periods).
    pub measure_s: f64,
    /// Largest damping coefficients C_max, N s/m, to sweep every law at (thesis fig. 104): per value the
    /// ideal damper's zeta_max becomes C_max / (2 m w_n) (the car: 2 m_b w_b) and a fuzzy law's output
    /// universe [c_min_nspm, C_max]. Empty: the damper and laws as configured.
    pub c_max_nspm: Vec<f64>,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            sim: SimConfig::default(),
            cycle: CycleConfig::default(),
            laws: vec![
                LawKind::Passive { fraction: 1.0 },
                LawKind::RakhejaSankar { beta: 0.0 },
                LawKind::Nrs { beta: 0.0, gamma: 0.7 },
            ],
            axis: Axis::Hz,
            points: (0..=20).map(|i| 5.0 + 0.5 * i as f64).collect(),
            amplitude_m: 2e-3,
            settle_s: 4.0,
            measure_s: 4.0,
            c_max_nspm: Vec::new(),
        }
    }
}

/// Results at one sweep point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// Frequency ratio r.
    pub r: f64,
    /// Excitation frequency, Hz.
    pub freq_hz: f64,
    /// Max-Max acceleration transmissibility max|x''| / (w_n^2 Y).
    pub eta: f64,
    /// Max-Max displacement transmissibility max|x_r| / Y.
    pub lambda: f64,
    /// First-harmonic eta.
    pub eta_h1: f64,
    /// First-harmonic lambda.
    pub lambda_h1: f64,
    /// Amplitudes of harmonics 3, 5, 7 of x'', over w_n^2 Y.
    pub eta_h357: [f64; 3],
    /// Mean of x_r over the window, over Y.
    pub mean_offset: f64,
    /// Non-synchronous part of x_r as an equivalent amplitude (sqrt 2 x residual RMS) over Y.
    pub nonsync: f64,
    /// True when `nonsync` exceeds [`NONSYNC_FLAG`]: the steady state is not periodic and Max-Max
    /// figures describe an envelope, not a periodic response.
    pub nonsync_flag: bool,
    /// Mean damper current over the window, A.
    pub mean_current_a: f64,
    /// Share of the window in fail-safe.
    pub fail_safe_share: f64,
    /// Predicted eta (ideal damper only): the averaging method on the bed, the closed form for the
    /// passive law on the quarter car.
    pub predicted_eta: Option<f64>,
    /// Predicted lambda (as `predicted_eta`).
    pub predicted_lambda: Option<f64>,
}

/// RMS figures of one law over the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RmsFigures {
    /// RMS of Max-Max eta.
    pub eta: f64,
    /// RMS of Max-Max lambda.
    pub lambda: f64,
    /// RMS of first-harmonic eta.
    pub eta_h1: f64,
    /// RMS of first-harmonic lambda.
    pub lambda_h1: f64,
    /// RMS of the predicted eta over the same points (ideal damper only).
    pub predicted_eta: Option<f64>,
    /// RMS of the predicted lambda over the same points (ideal damper only).
    pub predicted_lambda: Option<f64>,
}

/// One law's sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawSweep {
    /// Law name.
    pub law: String,
    /// Law parameters as configured.
    pub params: LawKind,
    /// Per-point results in sweep order.
    pub points: Vec<PointResult>,
    /// RMS over the points.
    pub rms: RmsFigures,
    /// Number of flagged (non-periodic) points.
    pub nonsync_points: usize,
    /// The C_max this law was swept at (`c_max_nspm` sweeps only), N s/m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c_max_nspm: Option<f64>,
}

/// A whole sweep's results (the JSON document; schema in docs/sweep-json.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepResult {
    /// Schema version of this document.
    pub schema: u32,
    /// Which plant: `"bed"` or `"quarter-car"` (absent in documents written before the car).
    #[serde(default)]
    pub model: String,
    /// Natural frequency of the simulated bed (the quarter car: w_b / 2 pi), Hz.
    pub natural_freq_hz: f64,
    /// Base amplitude Y, m.
    pub amplitude_m: f64,
    /// Damper model name.
    pub damper: String,
    /// Sign source.
    pub signs: SignSource,
    /// Settling and measuring time per point, s.
    pub settle_s: f64,
    /// Measured window per point, s.
    pub measure_s: f64,
    /// Seed of the simulated sensors.
    pub seed: u64,
    /// Per law.
    pub laws: Vec<LawSweep>,
}

/// Errors from a sweep.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// Bad configuration.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Bad rig or cycle configuration.
    #[error(transparent)]
    Lockstep(#[from] LockstepError),
}

impl SweepConfig {
    /// Check the sweep's own fields (the rig and cycle are checked when built).
    pub fn validate(&self) -> Result<(), ParamError> {
        if self.laws.is_empty() {
            return Err(ParamError::new("sweep.laws", "[]", "must name at least one law"));
        }
        for law in &self.laws {
            law.validate()?;
        }
        if self.points.is_empty() {
            return Err(ParamError::new("sweep.points", "[]", "must hold at least one point"));
        }
        let fs = 1e9 / self.sim.period_ns as f64;
        let fmax = fs / 20.0;
        for (i, &p) in self.points.iter().enumerate() {
            let f = self.freq_hz(p);
            if !(f.is_finite() && f > 0.0 && f <= fmax) {
                return Err(ParamError::new(
                    format!("sweep.points[{i}]"),
                    p,
                    format!("must give a frequency in (0, {fmax}] Hz (1/20 of the {fs} Hz control rate)"),
                ));
            }
        }
        controllers::error::check_positive("sweep.amplitude_m", self.amplitude_m)?;
        controllers::error::check_range("sweep.settle_s", self.settle_s, 0.0, 3600.0)?;
        controllers::error::check_range("sweep.measure_s", self.measure_s, 0.1, 3600.0)?;
        for (i, &c) in self.c_max_nspm.iter().enumerate() {
            controllers::error::check_positive(&format!("sweep.c_max_nspm[{i}]"), c)?;
        }
        if !self.c_max_nspm.is_empty() && !matches!(self.sim.damper, DamperConfig::Ideal(_)) {
            return Err(ParamError::new(
                "sweep.c_max_nspm",
                format!("{:?}", self.c_max_nspm),
                format!(
                    "needs the ideal damper (sim.damper.model = \"ideal\", or --damper ideal), not \"{}\": a modelled MR damper's C_max is its own",
                    self.sim.damper.model_name()
                ),
            ));
        }
        if self.points.iter().any(|&p| self.measure_s * self.freq_hz(p) < 2.0) {
            return Err(ParamError::new(
                "sweep.measure_s",
                self.measure_s,
                "must cover at least 2 excitation periods at every point",
            ));
        }
        Ok(())
    }

    /// Natural frequency of the configured plant, Hz: the bed's, or the quarter car's w_b / 2 pi
    /// (the thesis's reference for the car's eta, not its body-mode frequency).
    pub fn natural_freq_hz(&self) -> f64 {
        match self.sim.model {
            SimModel::Bed => self.sim.plant.natural_freq_hz(),
            SimModel::QuarterCar => self.sim.quarter_car.omega_b() / std::f64::consts::TAU,
        }
    }

    /// The prediction of (eta, lambda) for `law` at `f` Hz, if there is one (see the module docs).
    fn prediction(&self, law: &LawKind, f: f64) -> Option<(f64, f64)> {
        let z = self.quadrant_zetas(law)?;
        match self.sim.model {
            SimModel::Bed => {
                let p = averaging::predict(z, f / self.natural_freq_hz());
                Some((p.eta, p.lambda))
            }
            // Constant damping is a linear car: its closed form. A switching law is not.
            SimModel::QuarterCar if z.iter().all(|&q| q == z[0]) => {
                let car = &self.sim.quarter_car;
                let r = car.frequency_response(car.damping_coeff(z[0]), f);
                Some((r.eta, r.lambda))
            }
            SimModel::QuarterCar => None,
        }
    }

    /// This sweep at one C_max (see [`SweepConfig::c_max_nspm`]): the ideal damper's zeta_max from it,
    /// every fuzzy law's upper end set to it, no C_max list.
    pub fn at_c_max(&self, c: f64) -> Result<SweepConfig, ParamError> {
        let mut v = self.clone();
        v.c_max_nspm.clear();
        let zeta = c / self.sim.damping_coeff(1.0);
        v.sim.damper.set_zeta_max(zeta).map_err(|e| ParamError::new("sweep.c_max_nspm", c, e.to_string()))?;
        for law in &mut v.laws {
            if let LawKind::Fuzzy(f) = law {
                f.c_max_nspm = c;
            }
            law.validate()?;
        }
        Ok(v)
    }

    /// Frequency in Hz of a point given in `axis` units.
    pub fn freq_hz(&self, p: f64) -> f64 {
        match self.axis {
            Axis::R => p * self.natural_freq_hz(),
            Axis::Hz => p,
        }
    }

    /// Quadrant damping ratios for the averaging prediction of `law`, when the damper is the ideal one.
    ///
    /// A fraction f commands f x (the map's I_max); the ideal damper turns current I into
    /// zeta_max x min(I / its own i_max, 1), so that ratio, not the safety limit, sets the scale.
    fn quadrant_zetas(&self, law: &LawKind) -> Option<[f64; 4]> {
        let DamperConfig::Ideal(d) = &self.sim.damper else { return None };
        let map_i_max = CurrentMap::new(&self.cycle.current_map).ok()?.i_max();
        let scale = d.zeta_max * (map_i_max / d.i_max).min(1.0);
        law.quadrant_fractions().map(|q| q.map(|f| f * scale))
    }
}

/// Run one point: build a fresh rig and cycle, settle, measure.
pub fn run_point(cfg: &SweepConfig, law: &LawKind, point_index: usize, p: f64) -> Result<PointResult, SweepError> {
    let f = cfg.freq_hz(p);
    let fnat = cfg.natural_freq_hz();
    let mut sim = cfg.sim.clone();
    sim.excitation = Excitation::Sine { amplitude_m: cfg.amplitude_m, freq_hz: f };
    // Decorrelate sensor noise between points but keep the sweep reproducible from one seed.
    sim.seed = cfg.sim.seed ^ (point_index as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut cycle = cfg.cycle.clone();
    cycle.law = *law;
    let mut run = Lockstep::new(&sim, &cycle)?;
    let period_s = sim.period_ns as f64 * 1e-9;
    let settle = (cfg.settle_s / period_s).round() as u64;
    run.run(settle, |_| {});
    // A whole number of excitation periods, so the harmonic basis is close to orthogonal.
    let periods = (cfg.measure_s * f).floor().max(1.0);
    let n = (periods / f / period_s).round() as u64;
    let mut fit = HarmonicFit::<2>::uniform(f, settle as f64 * period_s, period_s);
    let (mut isum, mut fs_count) = (0.0, 0u64);
    run.run(n, |s| {
        fit.push_next([s.truth.x_rel, s.truth.a_mass]);
        isum += s.record.current_a;
        fs_count += s.record.fail_safe.is_some() as u64;
    });
    let y = cfg.amplitude_m;
    let wn2y = (2.0 * std::f64::consts::PI * fnat).powi(2) * y;
    let [xr, acc] = fit
        .solve()
        .ok_or_else(|| ParamError::new("sweep.measure_s", cfg.measure_s, "too short to fit harmonics 1..7"))?;
    let r = f / fnat;
    let pred = cfg.prediction(law, f);
    let nonsync = 2f64.sqrt() * xr.residual_rms / y;
    Ok(PointResult {
        r,
        freq_hz: f,
        eta: acc.max_abs / wn2y,
        lambda: xr.max_abs / y,
        eta_h1: acc.amplitude[0] / wn2y,
        lambda_h1: xr.amplitude[0] / y,
        eta_h357: [acc.amplitude[2] / wn2y, acc.amplitude[4] / wn2y, acc.amplitude[6] / wn2y],
        mean_offset: xr.mean / y,
        nonsync,
        nonsync_flag: nonsync > NONSYNC_FLAG,
        mean_current_a: isum / n as f64,
        fail_safe_share: fs_count as f64 / n as f64,
        predicted_eta: pred.map(|p| p.0),
        predicted_lambda: pred.map(|p| p.1),
    })
}

/// Run the whole sweep in parallel over (law, point) pairs. `progress` is called once per finished point
/// (from worker threads). Results are in configuration order, so the output does not depend on
/// scheduling: the same config gives byte-identical JSON.
pub fn run_sweep(cfg: &SweepConfig, progress: &(dyn Fn() + Sync)) -> Result<SweepResult, SweepError> {
    cfg.validate()?;
    // One sweep per C_max (or the one as configured), all their points in one parallel pool.
    let variants: Vec<(Option<f64>, SweepConfig)> = if cfg.c_max_nspm.is_empty() {
        vec![(None, cfg.clone())]
    } else {
        cfg.c_max_nspm.iter().map(|&c| Ok((Some(c), cfg.at_c_max(c)?))).collect::<Result<_, ParamError>>()?
    };
    // Build once up front so a bad rig or cycle config fails before any work starts.
    for (_, v) in &variants {
        Lockstep::new(&v.sim, &CycleConfig { law: v.laws[0], ..v.cycle.clone() })?;
    }
    let (nl, np) = (cfg.laws.len(), cfg.points.len());
    let jobs: Vec<(usize, usize, usize)> =
        (0..variants.len()).flat_map(|v| (0..nl).flat_map(move |l| (0..np).map(move |p| (v, l, p)))).collect();
    let results: Vec<Result<PointResult, SweepError>> = jobs
        .par_iter()
        .map(|&(v, l, p)| {
            let c = &variants[v].1;
            let r = run_point(c, &c.laws[l], p, c.points[p]);
            progress();
            r
        })
        .collect();
    let mut results = results.into_iter();
    let mut laws = Vec::with_capacity(variants.len() * nl);
    for (c_max_nspm, v) in &variants {
        for law in &v.laws {
            let points: Vec<PointResult> = results.by_ref().take(np).collect::<Result<_, _>>()?;
            laws.push(LawSweep {
                law: law.name().to_string(),
                params: *law,
                rms: rms_figures(&points),
                nonsync_points: points.iter().filter(|p| p.nonsync_flag).count(),
                points,
                c_max_nspm: *c_max_nspm,
            });
        }
    }
    Ok(SweepResult {
        schema: 1,
        model: cfg.sim.model.name().to_string(),
        natural_freq_hz: cfg.natural_freq_hz(),
        amplitude_m: cfg.amplitude_m,
        damper: cfg.sim.damper.model_name().to_string(),
        signs: cfg.cycle.signs,
        settle_s: cfg.settle_s,
        measure_s: cfg.measure_s,
        seed: cfg.sim.seed,
        laws,
    })
}

/// RMS over the sweep's points in r by the trapezoidal rule of eq. 3-23 (a sweep's points need not be
/// evenly spaced).
pub fn rms_figures(points: &[PointResult]) -> RmsFigures {
    let r: Vec<f64> = points.iter().map(|p| p.r).collect();
    let rms = |f: &dyn Fn(&PointResult) -> f64| -> f64 {
        let v: Vec<f64> = points.iter().map(f).collect();
        if v.len() < 2 {
            v.first().map_or(f64::NAN, |x| x.abs())
        } else {
            averaging::rms_trapezoid(&r, &v)
        }
    };
    let has_pred = points.iter().all(|p| p.predicted_eta.is_some());
    RmsFigures {
        eta: rms(&|p| p.eta),
        lambda: rms(&|p| p.lambda),
        eta_h1: rms(&|p| p.eta_h1),
        lambda_h1: rms(&|p| p.lambda_h1),
        predicted_eta: has_pred.then(|| rms(&|p| p.predicted_eta.unwrap_or(f64::NAN))),
        predicted_lambda: has_pred.then(|| rms(&|p| p.predicted_lambda.unwrap_or(f64::NAN))),
    }
}

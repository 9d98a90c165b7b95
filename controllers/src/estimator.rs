//! The sign estimator: from two accelerometers and a string pot to the [`States`] a law decides on.
//!
//! # Why offset-removed states (thesis 4.1)
//! A switching law makes the damper asymmetric, and an asymmetric damper moves the mean of the relative
//! displacement (the "dynamic fixed point"); the string pot also carries an arbitrary static offset. Signs
//! taken about a wrong zero are wrong for a large part of each cycle, so the slowly moving mean is removed
//! (below `offset_cutoff_hz`) before anything else.
//!
//! # Two kinds
//! - [`EstimatorKind::Observer`] (default): a three-state complementary observer of relative position `p`,
//!   relative velocity `v` and relative-acceleration bias `b`, driven by `u = a_mass - a_base` and corrected
//!   by the offset-removed displacement `z`:
//!   predict `p += v dt + (u - b) dt^2 / 2`, `v += (u - b) dt` (u taken linear between samples), then
//!   `e = z - p`, `p += k1 e`, `v += k2 e`, `b -= k3 e`, gains from a triple pole at `crossover_hz`
//!   placed exactly in discrete time (the a-posteriori error dynamics have a triple eigenvalue at
//!   `exp(-w dt)`). Below the crossover it follows the displacement, above it the accelerations, so
//!   neither the string pot's noise (which differencing would amplify) nor the accelerometers' bias
//!   difference (which integration would turn into drift) reaches the output. Its `z` is `x_rel` minus a second-order low-pass mean, not a Butterworth
//!   high-pass: the high-pass's 3.2 deg lead at 5 Hz (0.2 Hz cutoff) is its mean estimate's ripple, and it
//!   turned into about 1.5 % of wrong signs at 5 Hz; the low-pass mean leaves 0.005 deg
//!   ([`MeanTrackerKind::LowPassMean`]).
//! - [`EstimatorKind::HighPass`]: the thesis-style estimator, for comparison: `x_rel` = second-order
//!   Butterworth high-pass of the displacement, `v_rel` = high-pass-integrated acceleration difference.
//!
//! In both kinds the absolute velocities are each sensor's acceleration through the third-order
//! [`LowLagIntegrator`] (`velocity_cutoff_hz`). Each sensor is integrated directly, rather than taking
//! `v_mass = v_base + v_rel`, so that the integrator's residual error stays proportional to the velocity
//! being estimated: above resonance, where skyhook needs `sign(v_mass)`, the mass velocity is several
//! times smaller than the base velocity, and the base's error would swamp it.
//!
//! # Settling
//! A 0.2 Hz filter primed on its first sample would carry the step `x(t0) - mean` for seconds, and an
//! integrator the unknown initial velocity. Instead, during the first `settle_s` the estimator fits the
//! mean of `x_rel` and, for each acceleration, the bias and initial velocity (Hann-weighted least squares
//! over the window, into which a sine of a few periods leaks less than 1 %), and at the end of the window
//! sets the filters' physical states from the fit. The outputs are therefore at their steady-state
//! accuracy from the moment `valid` turns true. Until then `valid` is false.
//!
//! # Robustness
//! - Time enters only as `t_ns`; every filter uses the real `dt` between samples, so a missed cycle is
//!   integrated over its real length. Coefficients are recomputed only when `dt` changes by more than
//!   [`DT_REL_TOL`].
//! - A repeated timestamp is ignored (the previous states are returned). A timestamp going backwards, a gap
//!   longer than `max_gap_s`, or a non-finite (or absurd, beyond 1e9 in SI) input resets the estimator: it
//!   reports `valid = false` and re-settles from the next good sample.
//! - No allocation, no panic, bit-identical outputs for identical inputs.

use core::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::check_range;
use crate::filters::{DriftFreeIntegrator, HysteresisSign, LowLagIntegrator, MeanTracker, MeanTrackerKind, DT_REL_TOL};
use crate::{ParamError, States};

/// Inputs beyond this magnitude (SI units) are treated like non-finite ones: no sensor on the rig can
/// produce them, and they could overflow the filters.
const INPUT_LIMIT: f64 = 1e9;

/// Which estimator structure to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EstimatorKind {
    /// Three-state complementary observer (position, velocity, acceleration bias). The default: it meets
    /// the sign and phase targets with margin where the high-pass estimator does not.
    #[default]
    Observer,
    /// Thesis-style: high-pass filtered displacement, high-pass-integrated acceleration difference.
    HighPass,
}

/// Estimator parameters. Defaults are tuned for the reference rig (reference.md section 6: 2 kHz, 14-bit
/// DAQ at +/-10 V, 100 mV/g accelerometers, 33 mV/mm string pot).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Estimator structure.
    pub kind: EstimatorKind,
    /// Cutoff of the offset removal on the displacement, Hz. Default 0.2.
    ///
    /// `observer`: the mean removed is the 2nd-order Butterworth low-pass of `x_rel` (phase error
    /// `sqrt(2) (fc / f)^3`, negligible); `high-pass`: a 2nd-order Butterworth high-pass (lead
    /// `atan(sqrt(2) r / (1 - r^2))`, `r = fc / f`: 3.2 deg at 5 Hz). Either follows a moving fixed point
    /// within about a second.
    pub offset_cutoff_hz: f64,
    /// Observer crossover (triple pole), Hz: below it the displacement is trusted, above it the
    /// accelerations. Default 5: the relative-velocity noise `3 n_a^2 / (8 w) + 7 n_x^2 w^3 / 8` (noise
    /// densities of the acceleration difference and of the displacement) is minimal near 6 Hz for the
    /// reference sensors and flat within 10 % from 4 to 8 Hz; the DAQ's 0.12 m/s^2 LSB makes the
    /// accelerations the noisier source below that.
    pub crossover_hz: f64,
    /// Corner of the velocity integrators, Hz. Default 0.5.
    ///
    /// Absolute velocities (both kinds) use the third-order low-lag integrator (phase error
    /// `8 (fc / f)^3`: 0.46 deg at 5 Hz; its low-frequency noise falls as `fc^-1/2`: 0.5 to 0.7 Hz gave
    /// the fewest sign errors on the simulated bed); `v_rel` of the `high-pass` kind uses the
    /// second-order high-pass integrator (lead `sqrt(2) fc / f`: 8 deg at 5 Hz, as in the thesis).
    pub velocity_cutoff_hz: f64,
    /// Hysteresis of `sx`, m. Default 5 um. A threshold delays a sign change by `h / (A w)`, i.e.
    /// `h / (pi A)` of the samples: 0.5 % at 0.3 mm amplitude. 3 um already stops all chatter on the
    /// reference sensors; 5 um leaves margin.
    pub x_hysteresis_m: f64,
    /// Hysteresis of `sv`, m/s. Default 0.5 mm/s (chatter stops at 0.3 mm/s; costs 0.2 % of samples at a
    /// 0.3 mm, 5 Hz motion).
    pub v_hysteresis_mps: f64,
    /// Hysteresis of the absolute-velocity signs `s_vmass`, `s_vbase`, m/s. Default 1 mm/s (one
    /// accelerometer, no displacement aid: noisier than `v_rel`; chatter stops at 0.5 mm/s).
    pub v_abs_hysteresis_mps: f64,
    /// Time after construction, reset or a fault before the outputs are valid, s; also the window over
    /// which offset, biases and initial velocities are fitted. Default 0.75: more than 3.5 periods at
    /// 5 Hz, so a sine leaks under 1 % into the fitted mean.
    pub settle_s: f64,
    /// -3 dB bandwidth of the accelerometers (single pole), Hz, compensated by a first-order lead (the
    /// pole lags 1.7 deg at 15 Hz for 500 Hz). 0 = no compensation. Default 500.
    pub accel_bandwidth_hz: f64,
    /// A gap between samples longer than this resets the estimator, s. Default 0.05 (100 cycles): missed
    /// cycles are integrated over, a stall is not.
    pub max_gap_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            kind: EstimatorKind::Observer,
            offset_cutoff_hz: 0.2,
            crossover_hz: 5.0,
            velocity_cutoff_hz: 0.5,
            x_hysteresis_m: 5e-6,
            v_hysteresis_mps: 0.5e-3,
            v_abs_hysteresis_mps: 1e-3,
            settle_s: 0.75,
            accel_bandwidth_hz: 500.0,
            max_gap_s: 0.05,
        }
    }
}

impl EstimatorConfig {
    /// Check every parameter on its own (relations to the sample rate are checked by [`Estimator::new`]).
    pub fn validate(&self) -> Result<(), ParamError> {
        check_range("estimator.offset_cutoff_hz", self.offset_cutoff_hz, 0.01, 5.0)?;
        check_range("estimator.crossover_hz", self.crossover_hz, 0.1, 100.0)?;
        if self.crossover_hz <= self.offset_cutoff_hz {
            return Err(ParamError::new(
                "estimator.crossover_hz",
                self.crossover_hz,
                format!("must be above estimator.offset_cutoff_hz ({})", self.offset_cutoff_hz),
            ));
        }
        check_range("estimator.velocity_cutoff_hz", self.velocity_cutoff_hz, 0.01, 10.0)?;
        check_range("estimator.x_hysteresis_m", self.x_hysteresis_m, 0.0, 0.1)?;
        check_range("estimator.v_hysteresis_mps", self.v_hysteresis_mps, 0.0, 10.0)?;
        check_range("estimator.v_abs_hysteresis_mps", self.v_abs_hysteresis_mps, 0.0, 10.0)?;
        check_range("estimator.settle_s", self.settle_s, 0.05, 60.0)?;
        if self.accel_bandwidth_hz != 0.0 {
            check_range("estimator.accel_bandwidth_hz", self.accel_bandwidth_hz, 1.0, 1e6).map_err(|mut e| {
                e.allowed = format!("{}, or 0 for no compensation", e.allowed);
                e
            })?;
        }
        check_range("estimator.max_gap_s", self.max_gap_s, 1e-4, 10.0)?;
        Ok(())
    }
}

/// Observer gains for one `dt`: the a-posteriori error dynamics `(I - K C) A` have a triple eigenvalue
/// at `lambda = exp(-w dt)`, the exact discrete image of the continuous triple pole at `-w`.
///
/// Derivation: with `c = 1 - lambda`, the characteristic polynomial of `(I - K C) A` in `q = z - 1` is
/// `q^3 + (k1 + dt k2 - dt^2 k3 / 2) q^2 + (dt k2 - 3 dt^2 k3 / 2) q - dt^2 k3` (bias entering as
/// `-b`); matching `(q + c)^3` gives the three gains below (`k3` here is `-K[2]`). For small `w dt` they
/// tend to the continuous `3w dt`, `3w^2 dt`, `w^3 dt`.
#[derive(Debug, Clone, Copy, Default)]
struct ObserverGains {
    dt: f64,
    k1: f64,
    k2: f64,
    k3: f64,
}

impl ObserverGains {
    fn for_dt(w: f64, dt: f64) -> Self {
        let lambda = (-w * dt).exp();
        let c = 1.0 - lambda;
        Self {
            dt,
            k1: 1.0 - lambda * lambda * lambda,
            k2: (3.0 * c * c - 1.5 * c * c * c) / dt,
            k3: c * c * c / (dt * dt),
        }
    }
}

/// Hann-weighted least-squares fits over the settle window: the mean of the displacement, and for each
/// acceleration its integral `J(t) = bias t + v(t) - v(0)` fitted by `c0 + c1 t`, giving the bias `c1` and
/// the current velocity `J - c0 - c1 t` (the oscillation is taken as zero-mean over the window).
#[derive(Debug, Clone, Copy, Default)]
struct SettleFit {
    s0: f64,
    s1: f64,
    s2: f64,
    sx: f64,
    /// Integrals of a_base, a_mass, u and their weighted sums `sum w J`, `sum w t J`.
    j: [f64; 3],
    sj: [f64; 3],
    stj: [f64; 3],
}

impl SettleFit {
    fn add(&mut self, t: f64, window: f64, dt: f64, x: f64) {
        let s = (PI * t / window).sin();
        let w = s * s * dt;
        self.s0 += w;
        self.s1 += w * t;
        self.s2 += w * t * t;
        self.sx += w * x;
        for i in 0..3 {
            self.sj[i] += w * self.j[i];
            self.stj[i] += w * t * self.j[i];
        }
    }

    /// Weighted mean of x (`fallback` if the window has no weight).
    fn mean(&self, fallback: f64) -> f64 {
        if self.s0 > 0.0 {
            self.sx / self.s0
        } else {
            fallback
        }
    }

    /// (velocity at time t, bias) for integral `i`.
    fn velocity_and_bias(&self, i: usize, t: f64) -> (f64, f64) {
        let det = self.s0 * self.s2 - self.s1 * self.s1;
        if det.is_nan() || det <= 1e-12 * self.s0 * self.s2 {
            return (0.0, 0.0);
        }
        let c0 = (self.s2 * self.sj[i] - self.s1 * self.stj[i]) / det;
        let c1 = (self.s0 * self.stj[i] - self.s1 * self.sj[i]) / det;
        (self.j[i] - c0 - c1 * t, c1)
    }
}

/// The estimator: one `update` per sample, see the module docs.
#[derive(Debug, Clone)]
pub struct Estimator {
    cfg: EstimatorConfig,
    w_obs: f64,
    tau_acc: f64,
    max_gap_ns: u64,
    settle_ns: u64,

    /// Timestamp of the last accepted sample; meaningful when `primed`.
    t_last: u64,
    primed: bool,
    settled: bool,
    /// Time since the settle window started, ns.
    since_ns: u64,
    /// Raw accelerations of the last sample (for the lag compensation's derivative).
    a_raw: [f64; 2],
    /// Compensated accelerations of the last sample (base, mass).
    a_comp: [f64; 2],
    x_first: f64,

    gains: ObserverGains,
    p: f64,
    v: f64,
    b: f64,

    x_hp: MeanTracker,
    v_rel_hp: DriftFreeIntegrator,
    v_base_hp: LowLagIntegrator,
    v_mass_hp: LowLagIntegrator,
    fit: SettleFit,

    sx: HysteresisSign,
    sv: HysteresisSign,
    s_vmass: HysteresisSign,
    s_vbase: HysteresisSign,
    last: States,
    /// Whether the last sample's lower-end acceleration was the unsprung mass's (a 2-DOF rig) rather
    /// than the base's; a change re-settles every filter.
    lower_is_unsprung: bool,
}

impl Estimator {
    /// An estimator for samples nominally `nominal_dt_s` apart (used to check the cutoffs against the
    /// sample rate and to precompute the coefficients; the real dt of each sample is used when running).
    pub fn new(cfg: &EstimatorConfig, nominal_dt_s: f64) -> Result<Estimator, ParamError> {
        cfg.validate()?;
        check_range("nominal_dt_s", nominal_dt_s, 1e-6, 1.0)?;
        // The observer's discrete design is exact for any dt, but the complementary split only means
        // something well below Nyquist.
        if cfg.crossover_hz * nominal_dt_s > 0.05 {
            return Err(ParamError::new(
                "estimator.crossover_hz",
                cfg.crossover_hz,
                format!("must be at most {} Hz (5 % of the sample rate)", 0.05 / nominal_dt_s),
            ));
        }
        if cfg.max_gap_s < 2.5 * nominal_dt_s {
            return Err(ParamError::new(
                "estimator.max_gap_s",
                cfg.max_gap_s,
                format!(
                    "must be at least 2.5 sample periods ({} s) so that one missed cycle is ridden through",
                    2.5 * nominal_dt_s
                ),
            ));
        }
        if cfg.settle_s < 20.0 * nominal_dt_s {
            return Err(ParamError::new(
                "estimator.settle_s",
                cfg.settle_s,
                format!("must be at least 20 sample periods ({} s)", 20.0 * nominal_dt_s),
            ));
        }
        let tau_acc = if cfg.accel_bandwidth_hz > 0.0 { 1.0 / (2.0 * PI * cfg.accel_bandwidth_hz) } else { 0.0 };
        let w_obs = 2.0 * PI * cfg.crossover_hz;
        let mut est = Estimator {
            cfg: cfg.clone(),
            w_obs,
            tau_acc,
            max_gap_ns: (cfg.max_gap_s * 1e9) as u64,
            settle_ns: (cfg.settle_s * 1e9) as u64,
            t_last: 0,
            primed: false,
            settled: false,
            since_ns: 0,
            a_raw: [0.0; 2],
            a_comp: [0.0; 2],
            x_first: 0.0,
            gains: ObserverGains::for_dt(w_obs, nominal_dt_s),
            p: 0.0,
            v: 0.0,
            b: 0.0,
            x_hp: MeanTracker::new(
                match cfg.kind {
                    EstimatorKind::Observer => MeanTrackerKind::LowPassMean,
                    EstimatorKind::HighPass => MeanTrackerKind::ButterworthHighPass,
                },
                cfg.offset_cutoff_hz,
            )?,
            v_rel_hp: DriftFreeIntegrator::new(cfg.velocity_cutoff_hz)?,
            v_base_hp: LowLagIntegrator::new(cfg.velocity_cutoff_hz)?,
            v_mass_hp: LowLagIntegrator::new(cfg.velocity_cutoff_hz)?,
            fit: SettleFit::default(),
            sx: HysteresisSign::new(cfg.x_hysteresis_m),
            sv: HysteresisSign::new(cfg.v_hysteresis_mps),
            s_vmass: HysteresisSign::new(cfg.v_abs_hysteresis_mps),
            s_vbase: HysteresisSign::new(cfg.v_abs_hysteresis_mps),
            last: invalid_states(0),
            lower_is_unsprung: false,
        };
        est.reset();
        Ok(est)
    }

    /// The configuration this estimator runs with.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// True once settled (the `valid` flag of the last output).
    pub fn is_valid(&self) -> bool {
        self.last.valid
    }

    /// Back to "settling": every filter is re-primed by the next sample and `valid` is false until
    /// `settle_s` of good samples have been seen.
    pub fn reset(&mut self) {
        self.primed = false;
        self.settled = false;
        self.since_ns = 0;
        self.p = 0.0;
        self.v = 0.0;
        self.b = 0.0;
        self.fit = SettleFit::default();
        self.x_hp.reset();
        self.v_rel_hp.reset();
        self.v_base_hp.reset();
        self.v_mass_hp.reset();
        self.sx.reset();
        self.sv.reset();
        self.s_vmass.reset();
        self.s_vbase.reset();
        self.last.valid = false;
    }

    /// One sample in SI: base and mass absolute accelerations (m/s^2), measured relative displacement (m).
    ///
    /// Returns the states at `t_ns`; `valid` is false while settling. A bad sample (see the module docs)
    /// returns the previous values marked invalid; a repeated timestamp returns the previous states.
    /// The same as [`Estimator::update_with_unsprung`] without an unsprung-mass acceleration.
    pub fn update(&mut self, t_ns: u64, a_base: f64, a_mass: f64, x_rel: f64) -> States {
        self.update_with_unsprung(t_ns, a_base, None, a_mass, x_rel)
    }

    /// One sample of a rig that may carry an accelerometer on the unsprung mass (a 2-DOF quarter
    /// car, whose damper sits between the sprung and the unsprung mass).
    ///
    /// With `a_unsprung = Some(a)` the damper's lower end is the unsprung mass: the relative
    /// acceleration is `a_mass - a` and the "base" velocity `v_base` (and its sign) is x1' = the
    /// integral of `a`, through the same lag compensation, settle fit and [`LowLagIntegrator`] the
    /// base acceleration goes through on the bed; `a_base` (the road's) is not used. With `None` it
    /// is exactly [`Estimator::update`] (bit-identical outputs). A change between the two from one
    /// sample to the next re-settles the estimator, as any other discontinuity of its inputs does.
    pub fn update_with_unsprung(
        &mut self,
        t_ns: u64,
        a_base: f64,
        a_unsprung: Option<f64>,
        a_mass: f64,
        x_rel: f64,
    ) -> States {
        if a_unsprung.is_some() != self.lower_is_unsprung {
            self.lower_is_unsprung = a_unsprung.is_some();
            self.reset();
        }
        self.step(t_ns, a_unsprung.unwrap_or(a_base), a_mass, x_rel)
    }

    /// One sample with `a_base` the absolute acceleration of the damper's lower end.
    fn step(&mut self, t_ns: u64, a_base: f64, a_mass: f64, x_rel: f64) -> States {
        let good = |v: f64| v.is_finite() && v.abs() < INPUT_LIMIT;
        if !(good(a_base) && good(a_mass) && good(x_rel)) {
            self.reset();
            return self.hold(t_ns);
        }
        if !self.primed {
            self.prime(t_ns, a_base, a_mass, x_rel);
            return self.last;
        }
        if t_ns == self.t_last {
            // A repeated sample carries no new time: nothing to integrate over.
            return self.last;
        }
        if t_ns < self.t_last || t_ns - self.t_last > self.max_gap_ns {
            // A clock step or a stall: the filters' history no longer describes the present.
            self.reset();
            self.prime(t_ns, a_base, a_mass, x_rel);
            return self.last;
        }
        let dt_ns = t_ns - self.t_last;
        let dt = dt_ns as f64 * 1e-9;
        self.t_last = t_ns;

        // Lead compensation of the accelerometers' single pole: (1 + s tau) applied as a backward
        // difference (its half-sample lag is far below the sensor's own at the rig's frequencies).
        let ab = a_base + self.tau_acc * (a_base - self.a_raw[0]) / dt;
        let am = a_mass + self.tau_acc * (a_mass - self.a_raw[1]) / dt;
        self.a_raw = [a_base, a_mass];
        let [ab0, am0] = self.a_comp;
        self.a_comp = [ab, am];
        let (u0, u1) = (am0 - ab0, am - ab);

        // During settling the offset reference is the first sample (constant, so the shift applied when
        // settling ends is exact); afterwards the mean tracker's.
        let z_tracked = self.x_hp.update(x_rel, dt);
        let z = if self.settled { z_tracked } else { x_rel - self.x_first };
        match self.cfg.kind {
            EstimatorKind::Observer => self.observe(dt, u0, u1, z),
            EstimatorKind::HighPass => {
                self.v_rel_hp.update(u1, dt);
            }
        }
        self.v_base_hp.update(ab, dt);
        self.v_mass_hp.update(am, dt);

        if !self.settled {
            for (i, (a0, a1)) in [(ab0, ab), (am0, am), (u0, u1)].into_iter().enumerate() {
                self.fit.j[i] += 0.5 * (a0 + a1) * dt;
            }
            self.since_ns = self.since_ns.saturating_add(dt_ns);
            let t = self.since_ns as f64 * 1e-9;
            self.fit.add(t, self.cfg.settle_s, dt, x_rel);
            if self.since_ns >= self.settle_ns {
                self.finish_settling(t);
            }
        }

        // Read the outputs after a possible end of settling, which moves the states.
        let (x_est, v_rel) = match self.cfg.kind {
            EstimatorKind::Observer => (self.p, self.v),
            EstimatorKind::HighPass => {
                let reference = if self.settled { self.x_hp.mean() } else { self.x_first };
                (x_rel - reference, self.v_rel_hp.output())
            }
        };
        let (v_base, v_mass) = (self.v_base_hp.output(), self.v_mass_hp.output());
        if !(x_est.is_finite() && v_rel.is_finite() && v_base.is_finite() && v_mass.is_finite()) {
            // Cannot happen with bounded inputs; never let a poisoned state stick.
            self.reset();
            return self.hold(t_ns);
        }
        self.last = States {
            t_ns,
            x_rel: x_est,
            v_rel,
            v_mass,
            v_base,
            a_mass: am,
            sx: self.sx.update(x_est),
            sv: self.sv.update(v_rel),
            s_vmass: self.s_vmass.update(v_mass),
            s_vbase: self.s_vbase.update(v_base),
            valid: self.settled,
        };
        self.last
    }

    /// The previous values, marked invalid, at time `t_ns`.
    fn hold(&mut self, t_ns: u64) -> States {
        self.last.t_ns = t_ns;
        self.last.valid = false;
        self.last
    }

    /// First sample after construction or reset: prime every filter on it.
    fn prime(&mut self, t_ns: u64, a_base: f64, a_mass: f64, x_rel: f64) {
        self.t_last = t_ns;
        self.primed = true;
        self.a_raw = [a_base, a_mass];
        self.a_comp = [a_base, a_mass];
        self.x_first = x_rel;
        self.x_hp.update(x_rel, 0.0);
        self.v_rel_hp.update(a_mass - a_base, 0.0);
        self.v_base_hp.update(a_base, 0.0);
        self.v_mass_hp.update(a_mass, 0.0);
        self.p = 0.0;
        self.v = 0.0;
        self.b = 0.0;
        self.last = invalid_states(t_ns);
    }

    /// One observer step over `dt` with relative accelerations `u0` (previous sample) and `u1` (this one),
    /// taken linear in between, then the correction by the displacement `z`.
    fn observe(&mut self, dt: f64, u0: f64, u1: f64, z: f64) {
        if (dt - self.gains.dt).abs() > DT_REL_TOL * self.gains.dt {
            self.gains = ObserverGains::for_dt(self.w_obs, dt);
        }
        let g = self.gains;
        let p = self.p + self.v * dt + ((2.0 * u0 + u1) / 6.0 - 0.5 * self.b) * dt * dt;
        let v = self.v + (0.5 * (u0 + u1) - self.b) * dt;
        let e = z - p;
        self.p = p + g.k1 * e;
        self.v = v + g.k2 * e;
        self.b -= g.k3 * e;
    }

    /// End of the settle window at window time `t`: move every filter onto the fitted state.
    fn finish_settling(&mut self, t: f64) {
        let mean = self.fit.mean(self.x_first);
        // The observer ran on x - x_first; re-reference it to the fitted mean, so the innovation is
        // unchanged and nothing jumps.
        self.p -= mean - self.x_first;
        self.x_hp.set_state(mean, 0.0);
        let (vb, bb) = self.fit.velocity_and_bias(0, t);
        let (vm, bm) = self.fit.velocity_and_bias(1, t);
        let (vr, br) = self.fit.velocity_and_bias(2, t);
        self.v_base_hp.set_state(vb, bb);
        self.v_mass_hp.set_state(vm, bm);
        self.v_rel_hp.set_state(vr, br);
        // Signs restart from the settled estimates rather than from whatever the transient left.
        self.sx.reset();
        self.sv.reset();
        self.s_vmass.reset();
        self.s_vbase.reset();
        self.settled = true;
    }
}

fn invalid_states(t_ns: u64) -> States {
    States { t_ns, sx: 1, sv: 1, s_vmass: 1, s_vbase: 1, valid: false, ..States::default() }
}

/// Sign without hysteresis, `sign(0) = +1`.
fn plain_sign(x: f64) -> i8 {
    if x < 0.0 {
        -1
    } else {
        1
    }
}

/// States taken from the true values (simulation runs that decide on the true signs): signs without
/// hysteresis (`sign(0) = +1`), `valid = true`; `a_mass` 0 (set it with [`States::with_a_mass`]).
pub fn truth_states(t_ns: u64, x_rel: f64, v_rel: f64, v_mass: f64, v_base: f64) -> States {
    States {
        t_ns,
        x_rel,
        v_rel,
        v_mass,
        v_base,
        sx: plain_sign(x_rel),
        sv: plain_sign(v_rel),
        s_vmass: plain_sign(v_mass),
        s_vbase: plain_sign(v_base),
        valid: true,
        a_mass: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::SQRT_2;

    const G: f64 = 9.80665;
    const DT: f64 = 0.0005;
    const DT_NS: u64 = 500_000;

    /// xorshift64* with Box-Muller: a tiny deterministic Gaussian source.
    struct Rng {
        s: u64,
        spare: Option<f64>,
    }

    impl Rng {
        fn new(seed: u64) -> Self {
            Self { s: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1, spare: None }
        }
        fn uniform(&mut self) -> f64 {
            self.s ^= self.s >> 12;
            self.s ^= self.s << 25;
            self.s ^= self.s >> 27;
            let r = self.s.wrapping_mul(0x2545_F491_4F6C_DD1D);
            ((r >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn gauss(&mut self) -> f64 {
            if let Some(g) = self.spare.take() {
                return g;
            }
            let (u1, u2) = (self.uniform(), self.uniform());
            let r = (-2.0 * u1.ln()).sqrt();
            self.spare = Some(r * (2.0 * PI * u2).sin());
            r * (2.0 * PI * u2).cos()
        }
    }

    /// Sensor chain of reference.md section 6.
    struct Sensors {
        rng: Rng,
        /// Accelerometer biases (base, mass), m/s^2.
        bias: [f64; 2],
        /// The 500 Hz pole acting on the accelerometers' own noise.
        noise_lp: [f64; 2],
        x_offset: f64,
    }

    const LSB: f64 = 20.0 / 16384.0;
    const ACC_TAU: f64 = 1.0 / (2.0 * PI * 500.0);

    impl Sensors {
        fn new(seed: u64) -> Self {
            Self { rng: Rng::new(seed), bias: [0.02 * G, -0.03 * G], noise_lp: [0.0; 2], x_offset: 0.040 }
        }
        /// 14-bit +/-10 V converter with 1.5 LSB rms noise.
        fn daq(&mut self, volts: f64) -> f64 {
            let v = volts + 1.5 * LSB * self.rng.gauss();
            ((v / LSB).round() * LSB).clamp(-10.0, 10.0)
        }
        /// An accelerometer reading (channel 0 base, 1 mass) whose true, already band-limited acceleration
        /// is `a_lp`: bias, 200 ug/sqrt(Hz) through the 500 Hz pole, 100 mV/g, DAQ.
        fn accel(&mut self, ch: usize, a_lp: f64) -> f64 {
            let sigma = 200e-6 * G * (0.5 / DT).sqrt();
            let alpha = 1.0 - (-DT / ACC_TAU).exp();
            self.noise_lp[ch] += alpha * (sigma * self.rng.gauss() - self.noise_lp[ch]);
            let a = a_lp + self.bias[ch] + self.noise_lp[ch];
            self.daq(a / G * 0.1) / 0.1 * G
        }
        /// String pot reading of relative displacement `x` (m): offset, 0.25 % FS bow, 0.05 mm noise,
        /// 33 mV/mm, DAQ.
        fn string_pot(&mut self, x: f64) -> f64 {
            let pos_mm = (self.x_offset + x) * 1e3;
            let nl_mm = 0.0025 * 305.0 * (PI * pos_mm / 305.0).sin();
            let mm = pos_mm + nl_mm + 0.05 * self.rng.gauss();
            self.daq(0.033 * mm) / 0.033 * 1e-3
        }
    }

    /// Steady-state response of the accelerometers' single pole to `amp sin(w t + ph)`.
    fn pole(amp: f64, w: f64, t: f64, ph: f64) -> f64 {
        amp / (1.0 + (w * ACC_TAU).powi(2)).sqrt() * (w * t + ph - (w * ACC_TAU).atan()).sin()
    }

    /// One sample: what the estimator gets and the truth (x, v_rel, v_mass, v_base).
    struct Frame {
        t_ns: u64,
        a_base: f64,
        a_mass: f64,
        x_meas: f64,
        truth: [f64; 4],
    }

    /// Sinusoidal relative motion `x_r = A sin(w t + ph)` under base motion `Y sin(w t)` (Y = 2 mm),
    /// sampled every `dt_ns` from `t0`; exact derivatives.
    fn sine_frames(f: f64, amp: f64, ph: f64, dur_s: f64, seed: u64) -> Vec<Frame> {
        sine_frames_jittered(f, amp, ph, dur_s, seed, 0)
    }

    /// As [`sine_frames`], with each sample taken up to `jitter_ns` (uniform, either way) off its slot.
    fn sine_frames_jittered(f: f64, amp: f64, ph: f64, dur_s: f64, seed: u64, jitter_ns: u64) -> Vec<Frame> {
        let (y, w) = (2e-3, 2.0 * PI * f);
        let mut sens = Sensors::new(seed);
        let mut jit = Rng::new(seed ^ 0xABCD);
        let n = (dur_s / DT) as usize;
        (0..n)
            .map(|k| {
                let off = if jitter_ns > 0 && k > 0 { (jit.uniform() * 2.0 - 1.0) * jitter_ns as f64 } else { 0.0 };
                let t_ns = (k as f64 * DT_NS as f64 + off).round() as u64;
                let t = t_ns as f64 * 1e-9;
                let a_base_lp = pole(-y * w * w, w, t, 0.0);
                let x_dd_lp = pole(-amp * w * w, w, t, ph);
                let x = amp * (w * t + ph).sin();
                let v = amp * w * (w * t + ph).cos();
                let vb = y * w * (w * t).cos();
                Frame {
                    t_ns,
                    a_base: sens.accel(0, a_base_lp),
                    a_mass: sens.accel(1, a_base_lp + x_dd_lp),
                    x_meas: sens.string_pot(x),
                    truth: [x, v, vb + v, vb],
                }
            })
            .collect()
    }

    /// The reference bed (6.78 kg, 11.3 kN/m) with the section-6 MR damper at a fixed current, base
    /// `Y sin(w t)`, RK4 with 10 sub-steps per sample; the accelerometers' pole is integrated too.
    fn plant_frames(f: f64, current_a: f64, dur_s: f64, seed: u64) -> Vec<Frame> {
        let (m, k, y, w) = (6.78, 11.3e3, 2e-3, 2.0 * PI * f);
        let force = |x: f64, v: f64| {
            let sg = if x > 0.0 {
                1.0
            } else if x < 0.0 {
                -1.0
            } else {
                0.0
            };
            (40.0 + 50.0 * current_a) * v + (3.0 + 40.0 * current_a) * (150.0 * v + 0.3 * sg).tanh()
        };
        // state: x_r, v_r, accelerometer outputs (base, mass)
        let deriv = |t: f64, s: [f64; 4]| {
            let ab = -y * w * w * (w * t).sin();
            let xdd = (-k * s[0] - force(s[0], s[1])) / m - ab;
            [s[1], xdd, (ab - s[2]) / ACC_TAU, (ab + xdd - s[3]) / ACC_TAU]
        };
        let mut st = [0.0, 0.0, 0.0, 0.0];
        let mut sens = Sensors::new(seed);
        let n = (dur_s / DT) as usize;
        let h = DT / 10.0;
        let mut out = Vec::with_capacity(n);
        for kk in 0..n {
            let t = kk as f64 * DT;
            let vb = y * w * (w * t).cos();
            out.push(Frame {
                t_ns: kk as u64 * DT_NS,
                a_base: sens.accel(0, st[2]),
                a_mass: sens.accel(1, st[3]),
                x_meas: sens.string_pot(st[0]),
                truth: [st[0], st[1], vb + st[1], vb],
            });
            for j in 0..10 {
                let tt = t + j as f64 * h;
                let add = |a: [f64; 4], b: [f64; 4], c: f64| {
                    [a[0] + c * b[0], a[1] + c * b[1], a[2] + c * b[2], a[3] + c * b[3]]
                };
                let k1 = deriv(tt, st);
                let k2 = deriv(tt + h / 2.0, add(st, k1, h / 2.0));
                let k3 = deriv(tt + h / 2.0, add(st, k2, h / 2.0));
                let k4 = deriv(tt + h, add(st, k3, h));
                for i in 0..4 {
                    st[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
                }
            }
        }
        out
    }

    /// Figures of one run over `[from_s, end)`: sign disagreement (x, v_rel, v_mass, v_base) in %, phase
    /// error of x_rel and v_rel in deg (positive = estimate leads), amplitude of the true x.
    #[derive(Debug, Clone, Copy)]
    struct Figures {
        dis: [f64; 4],
        phase: [f64; 2],
        amp_x: f64,
        settle_s: f64,
    }

    fn run(est: &mut Estimator, frames: &[Frame], f: f64, from_s: f64) -> Figures {
        let out: Vec<States> = frames.iter().map(|fr| est.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas)).collect();
        evaluate(&out, frames, f, from_s)
    }

    fn evaluate(out: &[States], frames: &[Frame], f: f64, from_s: f64) -> Figures {
        let settle_s = out.iter().position(|s| s.valid).map_or(f64::INFINITY, |i| frames[i].t_ns as f64 * 1e-9);
        let w = 2.0 * PI * f;
        let i0 = (from_s / DT) as usize;
        // Whole periods only, so the projections are clean.
        let periods = (((frames.len() - i0) as f64 * DT) * f).floor();
        let i1 = i0 + (periods / f / DT).round() as usize;
        let n = (i1 - i0) as f64;
        let mut mean = [0.0; 4];
        for fr in &frames[i0..i1] {
            for (m, t) in mean.iter_mut().zip(fr.truth) {
                *m += t / n;
            }
        }
        let sg = |x: f64| if x < 0.0 { -1i8 } else { 1 };
        let mut wrong = [0usize; 4];
        let mut proj = [[0.0f64; 2]; 4]; // est x, true x, est v, true v: (sin, cos)
        for (s, fr) in out[i0..i1].iter().zip(&frames[i0..i1]) {
            let est_signs = [s.sx, s.sv, s.s_vmass, s.s_vbase];
            for c in 0..4 {
                if est_signs[c] != sg(fr.truth[c] - mean[c]) || !s.valid {
                    wrong[c] += 1;
                }
            }
            let t = fr.t_ns as f64 * 1e-9;
            let (sn, cs) = ((w * t).sin(), (w * t).cos());
            for (j, val) in [s.x_rel, fr.truth[0], s.v_rel, fr.truth[1]].into_iter().enumerate() {
                proj[j][0] += val * sn;
                proj[j][1] += val * cs;
            }
        }
        let ph = |j: usize| proj[j][1].atan2(proj[j][0]);
        let wrap = |d: f64| (d + PI).rem_euclid(2.0 * PI) - PI;
        Figures {
            dis: wrong.map(|c| 100.0 * c as f64 / n),
            phase: [wrap(ph(0) - ph(1)).to_degrees(), wrap(ph(2) - ph(3)).to_degrees()],
            amp_x: 2.0 * proj[1][0].hypot(proj[1][1]) / n,
            settle_s,
        }
    }

    /// Sign flips per period of each estimated sign over `[from_s, end)` (2 = no chatter).
    fn flips_per_period(out: &[States], f: f64, from_s: f64) -> [f64; 4] {
        let i0 = (from_s / DT) as usize;
        let mut n = [0usize; 4];
        for w in out[i0..].windows(2) {
            let (a, b) = (w[0], w[1]);
            for (c, (x, y)) in
                [(a.sx, b.sx), (a.sv, b.sv), (a.s_vmass, b.s_vmass), (a.s_vbase, b.s_vbase)].into_iter().enumerate()
            {
                n[c] += usize::from(x != y);
            }
        }
        let periods = (out.len() - i0) as f64 * DT * f;
        n.map(|k| k as f64 / periods)
    }

    fn outputs(est: &mut Estimator, frames: &[Frame]) -> Vec<States> {
        frames.iter().map(|fr| est.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas)).collect()
    }

    fn report(label: &str, r: &Figures) {
        println!(
            "{label}: A_x {:.2} mm | sign disagreement x {:.2} %, v_rel {:.2} %, v_mass {:.2} %, v_base {:.2} % | \
             phase x {:+.2} deg, v_rel {:+.2} deg | valid after {:.4} s",
            r.amp_x * 1e3,
            r.dis[0],
            r.dis[1],
            r.dis[2],
            r.dis[3],
            r.phase[0],
            r.phase[1],
            r.settle_s
        );
    }

    /// The quality targets: (sign disagreement %, phase error deg) at frequency `f`.
    fn targets(f: f64) -> (f64, f64) {
        if f < 7.0 {
            (5.0, 6.0)
        } else {
            (3.0, 3.0)
        }
    }

    fn assert_within(label: &str, r: &Figures, f: f64, margin: f64) {
        let (dis, ph) = targets(f);
        assert!(
            r.dis[0] * margin <= dis && r.dis[1] * margin <= dis,
            "{label}: sign disagreement {:?} vs {dis} % / {margin}",
            r.dis
        );
        assert!(r.phase[0].abs() * margin <= ph, "{label}: x phase {} vs {ph} deg / {margin}", r.phase[0]);
        assert!(r.settle_s < 1.0, "{label}: settle {}", r.settle_s);
    }

    #[test]
    fn observer_meets_the_targets_on_sinusoids() {
        // (f, x_r amplitude, margin asserted): 0.3 mm at 5 Hz is the smallest motion the targets assume.
        let cases = [
            (5.03, 0.3e-3, 1.25),
            (5.03, 1e-3, 2.0),
            (10.07, 1e-3, 2.0),
            (10.07, 3e-3, 3.0),
            (15.11, 1e-3, 2.0),
            (15.11, 2.5e-3, 3.0),
        ];
        for (i, &(f, amp, margin)) in cases.iter().enumerate() {
            for seed in [1, 2] {
                let frames = sine_frames(f, amp, 0.3 + i as f64 + seed as f64, 8.0, seed);
                let mut est = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
                let out = outputs(&mut est, &frames);
                // From the first valid sample on: the settle transient counts.
                let r = evaluate(&out, &frames, f, 0.75);
                let label = format!("sine {f} Hz, {:.1} mm, seed {seed}", amp * 1e3);
                report(&label, &r);
                assert_within(&label, &r, f, margin);
                assert!(r.phase[1].abs() * margin <= targets(f).1, "{label}: v phase {}", r.phase[1]);
                assert!(r.dis[2] < 3.0 && r.dis[3] < 3.0, "{label}: absolute velocity signs {:?}", r.dis);
            }
        }
    }

    #[test]
    fn observer_meets_the_targets_on_the_mr_damper_bed() {
        for (cur, margin) in [(0.0, 3.0), (0.1, 3.0), (0.2, 1.5)] {
            for f in [5.03, 10.07, 15.11] {
                let frames = plant_frames(f, cur, 8.0, 11);
                let mut est = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
                // The bed itself settles for a couple of seconds from rest: judge the steady state.
                let r = run(&mut est, &frames, f, 3.0);
                let label = format!("bed {f} Hz at {cur} A");
                report(&label, &r);
                assert_within(&label, &r, f, margin);
            }
        }
        // Beyond the targets' premise: at 0.4 A the friction (19 N) locks the mass at 5 Hz and x_r is
        // 0.14 mm of stick-slip; reported, not asserted.
        let frames = plant_frames(5.03, 0.4, 8.0, 11);
        let mut est = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        report("bed 5.03 Hz at 0.4 A (locked, info only)", &run(&mut est, &frames, 5.03, 3.0));
    }

    #[test]
    fn high_pass_kind_shows_the_analytic_leads_and_loses_to_the_observer() {
        let hp_cfg = EstimatorConfig { kind: EstimatorKind::HighPass, ..Default::default() };
        for f in [5.03, 10.07, 15.11] {
            let frames = plant_frames(f, 0.1, 8.0, 5);
            let r_hp = run(&mut Estimator::new(&hp_cfg, DT).unwrap(), &frames, f, 3.0);
            let r_obs = run(&mut Estimator::new(&EstimatorConfig::default(), DT).unwrap(), &frames, f, 3.0);
            report(&format!("high-pass kind {f} Hz"), &r_hp);
            report(&format!("observer kind  {f} Hz"), &r_obs);
            // Its phases are those of the Butterworth high-pass (x) and high-pass integrator (v).
            let lead = |fc: f64| (SQRT_2 * fc / f).atan2(1.0 - (fc / f).powi(2)).to_degrees();
            assert!(
                (r_hp.phase[0] - lead(hp_cfg.offset_cutoff_hz)).abs() < 0.3,
                "x lead {} vs {}",
                r_hp.phase[0],
                lead(0.2)
            );
            assert!(
                (r_hp.phase[1] - lead(hp_cfg.velocity_cutoff_hz)).abs() < 0.3,
                "v lead {} vs {}",
                r_hp.phase[1],
                lead(0.5)
            );
            assert!(r_obs.dis[0] < r_hp.dis[0] && r_obs.dis[1] < r_hp.dis[1]);
        }
    }

    #[test]
    fn valid_exactly_after_settle_s_and_accurate_from_then_on() {
        let cfg = EstimatorConfig::default();
        for (f, amp, ph) in [(5.03, 1e-3, 0.0), (5.03, 1e-3, 1.57), (10.07, 1e-3, 2.5)] {
            let frames = sine_frames(f, amp, ph, 2.0, 9);
            let mut est = Estimator::new(&cfg, DT).unwrap();
            let out = outputs(&mut est, &frames);
            for (s, fr) in out.iter().zip(&frames) {
                let t = fr.t_ns as f64 * 1e-9;
                assert_eq!(s.valid, t >= cfg.settle_s - 1e-9, "valid at {t}");
            }
            // The second right after settling: the fitted start leaves no slow transient behind.
            let r = evaluate(&out, &frames, f, cfg.settle_s);
            report(&format!("first {:.2} s after settling, {f} Hz, phase {ph}", 2.0 - cfg.settle_s), &r);
            assert_within("after settling", &r, f, 2.0);
        }
    }

    #[test]
    fn non_finite_input_invalidates_then_recovers() {
        let f = 10.07;
        let frames = sine_frames(f, 1e-3, 0.2, 6.0, 4);
        for bad in [f64::NAN, f64::INFINITY, -1e300] {
            let mut est = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
            let mut out = Vec::new();
            for (k, fr) in frames.iter().enumerate() {
                let s = match k {
                    4000 => est.update(fr.t_ns, bad, fr.a_mass, fr.x_meas),
                    4001 => est.update(fr.t_ns, fr.a_base, fr.a_mass, bad),
                    4500 => est.update(fr.t_ns, fr.a_base, bad, fr.x_meas),
                    _ => est.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas),
                };
                assert!(s.x_rel.is_finite() && s.v_rel.is_finite() && s.v_mass.is_finite() && s.v_base.is_finite());
                out.push(s);
            }
            assert!(out[3999].valid);
            if let Some(k) = out[4000..4501 + 1500].iter().position(|s| s.valid) {
                panic!("{bad}: valid at {}", 4000 + k);
            }
            // Re-settled settle_s after the last bad sample (4501 + 1500 samples)...
            assert!(out[4501 + 1500].valid, "{bad}: not re-settled");
            // ... and as good as before.
            let r = evaluate(&out, &frames, f, (4501.0 + 1500.0) * DT);
            report(&format!("after {bad:e} inputs"), &r);
            assert_within("after recovery", &r, f, 2.0);
        }
    }

    #[test]
    fn a_dropped_sample_does_not_upset_it() {
        for (f, amp) in [(5.03, 1e-3), (15.11, 1e-3)] {
            let frames = sine_frames(f, amp, 0.7, 4.0, 6);
            let drop_at = [3001usize, 5003, 5004];
            let mut full = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
            let mut gappy = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
            let (mut dx, mut dv, mut sign_diff) = (0.0f64, 0.0f64, 0usize);
            let mut last = States::default();
            for (k, fr) in frames.iter().enumerate() {
                let a = full.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas);
                if !drop_at.contains(&k) {
                    last = gappy.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas);
                    assert!(last.valid || k < 1500);
                    dx = dx.max((a.x_rel - last.x_rel).abs());
                    dv = dv.max((a.v_rel - last.v_rel).abs());
                    sign_diff += usize::from(a.sx != last.sx) + usize::from(a.sv != last.sv);
                }
            }
            let v_amp = amp * 2.0 * PI * f;
            println!(
                "{f} Hz, samples {drop_at:?} dropped: max |dx| {:.2} % of A, max |dv| {:.2} % of A w, {sign_diff} sign samples differ",
                100.0 * dx / amp,
                100.0 * dv / v_amp
            );
            assert!(dx < 0.02 * amp && dv < 0.02 * v_amp && sign_diff <= 6, "{f} Hz");
            assert!(last.valid);
        }
    }

    #[test]
    fn jittered_timestamps_meet_the_targets() {
        // Samples taken up to +/-50 us off their 500 us slots (real dt used; no resampling).
        for (f, amp) in [(5.03, 1e-3), (15.11, 1e-3)] {
            let frames = sine_frames_jittered(f, amp, 0.4, 6.0, 8, 50_000);
            let r = run(&mut Estimator::new(&EstimatorConfig::default(), DT).unwrap(), &frames, f, 0.75);
            report(&format!("jittered +/-50 us, {f} Hz"), &r);
            assert_within("jitter", &r, f, 2.0);
        }
    }

    #[test]
    fn identical_inputs_give_bit_identical_outputs() {
        let frames = plant_frames(10.07, 0.2, 3.0, 21);
        let mut a = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        let mut b = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        let bits = |s: &States| {
            (
                s.t_ns,
                s.x_rel.to_bits(),
                s.v_rel.to_bits(),
                s.v_mass.to_bits(),
                s.v_base.to_bits(),
                s.sx,
                s.sv,
                s.s_vmass,
                s.s_vbase,
                s.valid,
            )
        };
        for fr in &frames {
            let (x, y) = (
                a.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas),
                b.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas),
            );
            assert_eq!(bits(&x), bits(&y));
        }
        // A clone mid-run continues identically too (replay from a snapshot).
        let mut c = a.clone();
        for fr in &frames[..2000] {
            let t = fr.t_ns + 3_000_000_000;
            assert_eq!(
                bits(&a.update(t, fr.a_base, fr.a_mass, fr.x_meas)),
                bits(&c.update(t, fr.a_base, fr.a_mass, fr.x_meas))
            );
        }
    }

    #[test]
    fn timestamp_edge_cases() {
        let frames = sine_frames(10.07, 1e-3, 0.1, 3.0, 12);
        let cfg = EstimatorConfig::default();
        let mut est = Estimator::new(&cfg, DT).unwrap();
        let mut k = 0;
        let mut next = |est: &mut Estimator, t_ns: u64| {
            let fr = &frames[k];
            k += 1;
            est.update(t_ns, fr.a_base, fr.a_mass, fr.x_meas)
        };
        let mut last = States::default();
        for i in 0..2000u64 {
            last = next(&mut est, i * DT_NS);
        }
        assert!(last.valid);
        // Repeated timestamp: nothing to integrate, the previous states come back unchanged.
        assert_eq!(next(&mut est, 1999 * DT_NS), last);
        // A gap of 20 cycles (10 ms) is ridden through.
        let s = next(&mut est, 2020 * DT_NS);
        assert!(s.valid && s.x_rel.is_finite());
        // A gap beyond max_gap_s resets: invalid, then valid again settle_s later.
        let t0 = 2020 * DT_NS + (cfg.max_gap_s * 1e9) as u64 + DT_NS;
        assert!(!next(&mut est, t0).valid);
        for i in 1..1500u64 {
            assert!(!next(&mut est, t0 + i * DT_NS).valid, "sample {i} after the stall");
        }
        assert!(next(&mut est, t0 + 1500 * DT_NS).valid);
        // Time going backwards resets as well.
        assert!(!next(&mut est, t0).valid);
        // reset() goes back to settling.
        let t1 = t0 + 10 * DT_NS;
        next(&mut est, t1);
        est.reset();
        assert!(!est.is_valid());
        assert!(!next(&mut est, t1 + DT_NS).valid);
        // Timestamps near u64::MAX neither panic nor overflow.
        let mut e2 = Estimator::new(&cfg, DT).unwrap();
        e2.update(u64::MAX - 1, 0.0, 0.0, 0.0);
        e2.update(u64::MAX, 0.0, 0.0, 0.0);
        e2.update(0, 0.0, 0.0, 0.0);
    }

    #[test]
    fn config_errors_name_the_parameter() {
        let d = EstimatorConfig::default();
        assert_eq!(d.validate(), Ok(()));
        let cases: [(EstimatorConfig, &str); 9] = [
            (EstimatorConfig { offset_cutoff_hz: 0.0, ..d.clone() }, "estimator.offset_cutoff_hz"),
            (EstimatorConfig { crossover_hz: f64::NAN, ..d.clone() }, "estimator.crossover_hz"),
            (EstimatorConfig { crossover_hz: 0.15, ..d.clone() }, "estimator.crossover_hz"),
            (EstimatorConfig { velocity_cutoff_hz: -1.0, ..d.clone() }, "estimator.velocity_cutoff_hz"),
            (EstimatorConfig { x_hysteresis_m: -1e-6, ..d.clone() }, "estimator.x_hysteresis_m"),
            (EstimatorConfig { v_hysteresis_mps: f64::INFINITY, ..d.clone() }, "estimator.v_hysteresis_mps"),
            (EstimatorConfig { settle_s: 0.0, ..d.clone() }, "estimator.settle_s"),
            (EstimatorConfig { accel_bandwidth_hz: 0.5, ..d.clone() }, "estimator.accel_bandwidth_hz"),
            (EstimatorConfig { max_gap_s: 0.0, ..d.clone() }, "estimator.max_gap_s"),
        ];
        for (cfg, name) in cases {
            let e = cfg.validate().unwrap_err();
            println!("{e}");
            assert_eq!(e.param, name);
            assert_eq!(Estimator::new(&cfg, DT).unwrap_err().param, name);
        }
        // Relations to the sample rate.
        // 10 Hz crossover at a 100 Hz sample rate: past 5 % of it.
        assert_eq!(
            Estimator::new(&EstimatorConfig { crossover_hz: 10.0, max_gap_s: 0.5, ..d.clone() }, 0.01)
                .unwrap_err()
                .param,
            "estimator.crossover_hz"
        );
        assert_eq!(
            Estimator::new(&EstimatorConfig { max_gap_s: 1e-3, ..d.clone() }, DT).unwrap_err().param,
            "estimator.max_gap_s"
        );
        assert_eq!(Estimator::new(&d, 0.0).unwrap_err().param, "nominal_dt_s");
        assert_eq!(Estimator::new(&d, f64::NAN).unwrap_err().param, "nominal_dt_s");
        assert_eq!(Estimator::new(&EstimatorConfig { accel_bandwidth_hz: 0.0, ..d.clone() }, DT).map(|_| ()), Ok(()));
        let est = Estimator::new(&d, DT).unwrap();
        assert_eq!(est.config(), &d);
    }

    #[test]
    fn observer_gains_place_a_triple_discrete_pole() {
        for (w, dt) in [(2.0 * PI * 5.0, DT), (2.0 * PI * 5.0, 2.0 * DT), (2.0 * PI * 20.0, 0.01)] {
            let g = ObserverGains::for_dt(w, dt);
            // (I - K C) A with K = (k1, k2, -k3), A = [[1, dt, -dt^2/2], [0, 1, -dt], [0, 0, 1]].
            let a = [[1.0, dt, -dt * dt / 2.0], [0.0, 1.0, -dt], [0.0, 0.0, 1.0]];
            let k = [g.k1, g.k2, -g.k3];
            let mut m = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    m[i][j] = a[i][j] - k[i] * a[0][j];
                }
            }
            let trace = m[0][0] + m[1][1] + m[2][2];
            let minors = (m[0][0] * m[1][1] - m[0][1] * m[1][0])
                + (m[0][0] * m[2][2] - m[0][2] * m[2][0])
                + (m[1][1] * m[2][2] - m[1][2] * m[2][1]);
            let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
            let l = (-w * dt).exp();
            assert!(
                (trace - 3.0 * l).abs() < 1e-12
                    && (minors - 3.0 * l * l).abs() < 1e-12
                    && (det - l * l * l).abs() < 1e-12
            );
            if w * dt < 0.02 {
                // Continuous limit: 3 w dt, 3 w^2 dt, w^3 dt.
                assert!((g.k1 / (3.0 * w * dt) - 1.0).abs() < 0.05);
                assert!((g.k2 / (3.0 * w * w * dt) - 1.0).abs() < 0.05);
                assert!((g.k3 / (w * w * w * dt) - 1.0).abs() < 0.05);
            }
        }
    }

    #[test]
    fn config_deserialises_with_defaults_and_rejects_unknown_fields() {
        use serde::de::value::{Error, MapDeserializer, StrDeserializer};
        use serde::de::IntoDeserializer;
        let cfg = |pairs: Vec<(&'static str, f64)>| {
            EstimatorConfig::deserialize(MapDeserializer::<_, Error>::new(pairs.into_iter()))
        };
        let c = cfg(vec![("crossover_hz", 4.0), ("settle_s", 0.5)]).unwrap();
        assert_eq!(c, EstimatorConfig { crossover_hz: 4.0, settle_s: 0.5, ..Default::default() });
        assert!(cfg(vec![("crossover", 4.0)]).unwrap_err().to_string().contains("unknown field"));
        let kind = |s: &'static str| EstimatorKind::deserialize::<StrDeserializer<'_, Error>>(s.into_deserializer());
        assert_eq!(kind("high-pass").unwrap(), EstimatorKind::HighPass);
        assert_eq!(kind("observer").unwrap(), EstimatorKind::Observer);
        assert!(kind("HighPass").is_err());
    }

    #[test]
    fn truth_states_take_plain_signs() {
        let s = truth_states(7, 0.0, -1e-9, 2.0, -0.0);
        assert_eq!((s.t_ns, s.sx, s.sv, s.s_vmass, s.s_vbase, s.valid), (7, 1, -1, 1, 1, true));
        assert_eq!((s.x_rel, s.v_rel, s.v_mass), (0.0, -1e-9, 2.0));
    }

    #[test]
    #[ignore = "tuning sweep behind the defaults; run with --ignored --nocapture"]
    fn tuning_sweep() {
        for xo in [3.0, 4.0, 5.0, 6.0, 8.0] {
            for (hx, hv, hva) in [(0.0, 0.0, 0.0), (3e-6, 0.3e-3, 0.5e-3), (5e-6, 0.5e-3, 1e-3), (8e-6, 0.8e-3, 2e-3)] {
                let cfg = EstimatorConfig {
                    crossover_hz: xo,
                    x_hysteresis_m: hx,
                    v_hysteresis_mps: hv,
                    v_abs_hysteresis_mps: hva,
                    ..Default::default()
                };
                let mut line = format!("xo {xo:3.1} h {:3.0}um {:3.1} {:3.1}mm/s |", hx * 1e6, hv * 1e3, hva * 1e3);
                for (f, amp) in [(5.03, 0.3e-3), (5.03, 1e-3), (10.07, 3e-3), (15.11, 2.5e-3)] {
                    let frames = sine_frames(f, amp, 0.4, 8.0, 7);
                    let out = outputs(&mut Estimator::new(&cfg, DT).unwrap(), &frames);
                    let r = evaluate(&out, &frames, f, 1.0);
                    let fl = flips_per_period(&out, f, 1.0);
                    line += &format!(
                        " {f:.0}/{:.1} x{:4.2}% v{:4.2}% vm{:4.2} vb{:4.2} ph{:+4.2}/{:+4.2} fl{:.1}/{:.1}/{:.1}/{:.1} |",
                        amp * 1e3, r.dis[0], r.dis[1], r.dis[2], r.dis[3], r.phase[0], r.phase[1], fl[0], fl[1], fl[2], fl[3]
                    );
                }
                println!("{line}");
            }
        }
        for vc in [0.2, 0.3, 0.5, 0.7, 1.0] {
            let cfg = EstimatorConfig { velocity_cutoff_hz: vc, ..Default::default() };
            let mut line = format!("velocity corner {vc:3.1} |");
            for f in [5.03, 10.07, 15.11] {
                for cur in [0.0, 0.4] {
                    let frames = plant_frames(f, cur, 8.0, 3);
                    let r = run(&mut Estimator::new(&cfg, DT).unwrap(), &frames, f, 1.0);
                    line += &format!(" {f:.0}Hz {cur}A vm{:4.2}% vb{:4.2}% |", r.dis[2], r.dis[3]);
                }
            }
            println!("{line}");
        }
    }

    /// 2-DOF samples from 1-DOF frames: the frame's "base" becomes the unsprung mass (the damper's
    /// lower end, `a_unsprung`), and the sample's `a_base` is a road acceleration that is not it
    /// (3 x the amplitude, a quarter period ahead): (road acceleration, frame).
    fn two_dof(frames: &[Frame], f: f64) -> Vec<(f64, &Frame)> {
        let w = 2.0 * PI * f;
        frames.iter().map(|fr| (-3.0 * 2e-3 * w * w * (w * fr.t_ns as f64 * 1e-9).cos(), fr)).collect()
    }

    #[test]
    fn unsprung_acceleration_is_the_lower_end_everywhere() {
        // In the band the default tuning is for (5 to 15 Hz), where v_base is accurate to a few %.
        let f = 10.07;
        let frames = sine_frames(f, 1e-3, 0.9, 4.0, 31);
        let mut bed = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        let mut car = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        let mut road_fed = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        let vb_amp = 2e-3 * 2.0 * PI * f;
        let (mut err_car, mut err_road) = (0.0f64, 0.0f64);
        for (k, (road, fr)) in two_dof(&frames, f).into_iter().enumerate() {
            let a = bed.update(fr.t_ns, fr.a_base, fr.a_mass, fr.x_meas);
            let b = car.update_with_unsprung(fr.t_ns, road, Some(fr.a_base), fr.a_mass, fr.x_meas);
            let c = road_fed.update(fr.t_ns, road, fr.a_mass, fr.x_meas);
            // The same filters on the same lower-end acceleration: the road's is not read at all.
            assert_eq!(
                (a.x_rel.to_bits(), a.v_rel.to_bits(), a.v_mass.to_bits(), a.v_base.to_bits(), a.s_vbase, a.valid),
                (b.x_rel.to_bits(), b.v_rel.to_bits(), b.v_mass.to_bits(), b.v_base.to_bits(), b.s_vbase, b.valid),
                "sample {k}"
            );
            if k as f64 * DT >= 1.0 {
                err_car = err_car.max((b.v_base - fr.truth[3]).abs());
                err_road = err_road.max((c.v_base - fr.truth[3]).abs());
            }
        }
        println!(
            "v_base vs x1': from a_unsprung max error {:.2} % of x1' amplitude, from the road's {:.0} %",
            100.0 * err_car / vb_amp,
            100.0 * err_road / vb_amp
        );
        assert!(err_car < 0.1 * vb_amp, "v_base integrates x1' from a_unsprung");
        assert!(err_road > 1.0 * vb_amp, "the road's acceleration would give another velocity");
    }

    #[test]
    fn switching_the_lower_end_re_settles() {
        let f = 3.1;
        let frames = sine_frames(f, 1e-3, 0.9, 4.0, 32);
        let mut est = Estimator::new(&EstimatorConfig::default(), DT).unwrap();
        let settle = (EstimatorConfig::default().settle_s / DT) as usize;
        let switch = settle + 1000;
        let mut valid = Vec::new();
        for (k, (road, fr)) in two_dof(&frames, f).into_iter().enumerate() {
            let unsprung = (k >= switch).then_some(fr.a_base);
            valid.push(est.update_with_unsprung(fr.t_ns, road, unsprung, fr.a_mass, fr.x_meas).valid);
        }
        assert!(valid[switch - 1], "settled on the road's acceleration before the switch");
        assert!(!valid[switch] && !valid[switch + settle - 2], "re-settling after the switch");
        assert!(valid[switch + settle + 1], "settled again on the unsprung mass's");
    }
}

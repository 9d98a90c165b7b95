//! Sensor and DAQ models: what the real HAL would hand the daemon for the simulated bed.
//!
//! Each signal goes physical value -> transducer -> volts -> DAQ code -> back to SI with the *nominal*
//! calibration (sensitivity only, as the real HAL does), so bias, non-linearity, noise, bandwidth and
//! quantisation all show up in the reading:
//!
//! 1. bandwidth (accelerometers): a single pole run at the physics sub-step rate on the physical value;
//! 2. bias (SI units) is added;
//! 3. the transducer saturates at its range (a reading there is `OutOfRange`);
//! 4. non-linearity (string pot): a smooth quadratic bow e(x) = x + NL FS (x / R)^2, with FS the full
//!    travel and R half of it. The nominal calibration is the tangent at mid-stroke, so the error is 0
//!    at the centre and NL FS (0.25 % of 305 mm = 0.76 mm) at either end;
//! 5. volts = e x sensitivity, plus Gaussian noise: the transducer's noise (accelerometers: density x
//!    sqrt(fs / 2) at the control rate fs) and the DAQ's (in LSB) are independent, so they are drawn as
//!    one normal with the combined variance, one draw per channel and sample;
//! 6. the DAQ rounds to the nearest code of `bits` over +/- `range_v` (code 0 .. 2^bits - 1, 0 V = code
//!    2^(bits-1); a tie, which needs an exact half-LSB input, goes to the even code) and clips at its
//!    rails; a code at either rail is `OutOfRange`;
//! 7. SI = (code LSB - range_v) / nominal sensitivity.
//!
//! Every factor of that chain (sensitivity over LSB, bow, noise in LSB, the code of 0 V, LSB over
//! sensitivity) is precomputed per channel, so a conversion is one normal draw and a few
//! multiply-adds, compares and selects: no division and no libm call.
//!
//! Noise draws are made in a fixed order each sample (base, mass, string pot, load cell when enabled)
//! from one seeded generator (xoshiro256++ through a ziggurat, see `noise`), so a run is
//! bit-reproducible from `seed`.
//! The `ideal` preset bypasses all of this: readings are the exact truth, always `Fresh`, and the
//! generator is never touched.

use hal::{Signal, SignalStatus};
use serde::{Deserialize, Serialize};

use crate::error::{finite, non_negative, positive, SimError};
use crate::noise::Gaussian;
use crate::plant::SubstepSink;

/// Standard gravity, m/s^2 (accelerometer g).
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// A piezo/MEMS accelerometer (reference.md section 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AccelerometerConfig {
    /// Measuring range, +/- g.
    pub range_g: f64,
    /// Sensitivity, V/g.
    pub sensitivity_v_per_g: f64,
    /// Noise spectral density, g/sqrt(Hz).
    pub noise_density_g_per_rthz: f64,
    /// Single-pole bandwidth, Hz; 0 = unlimited.
    pub bandwidth_hz: f64,
    /// Zero-g offset, g.
    pub bias_g: f64,
}

impl Default for AccelerometerConfig {
    /// +/-10 g, 100 mV/g, 200 ug/sqrt(Hz), 500 Hz, +20 mg.
    fn default() -> Self {
        Self {
            range_g: 10.0,
            sensitivity_v_per_g: 0.1,
            noise_density_g_per_rthz: 200e-6,
            bandwidth_hz: 500.0,
            bias_g: 0.02,
        }
    }
}

/// The string potentiometer on x_r (the "LVDT" of the docs), mounted at mid-travel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StringPotConfig {
    /// Full travel, m (centred: +/- half of it around x_r = 0).
    pub range_m: f64,
    /// Sensitivity, V/m (33 mV/mm = 33 V/m).
    pub sensitivity_v_per_m: f64,
    /// Non-linearity as a fraction of full scale (maximum deviation, at the ends of travel).
    pub nonlinearity_fs: f64,
    /// Noise, m rms.
    pub noise_rms_m: f64,
}

impl Default for StringPotConfig {
    /// 305 mm, 33 mV/mm, 0.25 % FS, 0.05 mm rms.
    fn default() -> Self {
        Self { range_m: 0.305, sensitivity_v_per_m: 33.0, nonlinearity_fs: 0.0025, noise_rms_m: 5e-5 }
    }
}

/// An optional load cell in series with the damper (the real bed has none).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadCellConfig {
    /// Whether the sample carries a force signal (`Missing` when false).
    pub enabled: bool,
    /// Measuring range, +/- N.
    pub range_n: f64,
    /// Sensitivity, V/N.
    pub sensitivity_v_per_n: f64,
    /// Noise, N rms.
    pub noise_rms_n: f64,
    /// Zero offset, N.
    pub bias_n: f64,
}

impl Default for LoadCellConfig {
    /// Present, +/-500 N, 10 mV/N, 0.05 N rms, no offset.
    fn default() -> Self {
        Self { enabled: true, range_n: 500.0, sensitivity_v_per_n: 0.01, noise_rms_n: 0.05, bias_n: 0.0 }
    }
}

/// The analog input (Sensoray 626: 14 bit, +/-10 V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaqConfig {
    /// Resolution, bits.
    pub bits: u32,
    /// Input range, +/- V.
    pub range_v: f64,
    /// Input noise, LSB rms.
    pub noise_lsb_rms: f64,
}

impl Default for DaqConfig {
    /// 14 bit, +/-10 V, 1.5 LSB rms.
    fn default() -> Self {
        Self { bits: 14, range_v: 10.0, noise_lsb_rms: 1.5 }
    }
}

impl DaqConfig {
    /// One code step, V.
    pub fn lsb_v(&self) -> f64 {
        2.0 * self.range_v / (1u64 << self.bits.min(62)) as f64
    }
}

/// All sensors of the bed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorsConfig {
    /// Return the exact truth (no noise, bias, lag, quantisation or rails); the rest is ignored.
    pub ideal: bool,
    /// Accelerometer on the base (shaker table).
    pub base_accel: AccelerometerConfig,
    /// Accelerometer on the sprung mass.
    pub mass_accel: AccelerometerConfig,
    /// Relative displacement sensor.
    pub string_pot: StringPotConfig,
    /// Damper force sensor.
    pub load_cell: LoadCellConfig,
    /// The DAQ all of them go through.
    pub daq: DaqConfig,
}

impl Default for SensorsConfig {
    /// [`SensorsConfig::realistic`].
    fn default() -> Self {
        Self::realistic()
    }
}

impl SensorsConfig {
    /// Exact truth, no RNG: for science runs and speed.
    pub fn ideal() -> Self {
        Self { ideal: true, ..Self::realistic() }
    }

    /// The reference.md section 6 figures: base accelerometer bias +20 mg, mass -30 mg.
    pub fn realistic() -> Self {
        Self {
            ideal: false,
            base_accel: AccelerometerConfig { bias_g: 0.02, ..AccelerometerConfig::default() },
            mass_accel: AccelerometerConfig { bias_g: -0.03, ..AccelerometerConfig::default() },
            string_pot: StringPotConfig::default(),
            load_cell: LoadCellConfig::default(),
            daq: DaqConfig::default(),
        }
    }

    /// Check the fields.
    pub fn validate(&self) -> Result<(), SimError> {
        for (name, a) in [("sensors.base_accel", &self.base_accel), ("sensors.mass_accel", &self.mass_accel)] {
            positive(&format!("{name}.range_g"), a.range_g)?;
            positive(&format!("{name}.sensitivity_v_per_g"), a.sensitivity_v_per_g)?;
            non_negative(&format!("{name}.noise_density_g_per_rthz"), a.noise_density_g_per_rthz)?;
            non_negative(&format!("{name}.bandwidth_hz"), a.bandwidth_hz)?;
            finite(&format!("{name}.bias_g"), a.bias_g)?;
        }
        let p = &self.string_pot;
        positive("sensors.string_pot.range_m", p.range_m)?;
        positive("sensors.string_pot.sensitivity_v_per_m", p.sensitivity_v_per_m)?;
        non_negative("sensors.string_pot.nonlinearity_fs", p.nonlinearity_fs)?;
        non_negative("sensors.string_pot.noise_rms_m", p.noise_rms_m)?;
        let l = &self.load_cell;
        positive("sensors.load_cell.range_n", l.range_n)?;
        positive("sensors.load_cell.sensitivity_v_per_n", l.sensitivity_v_per_n)?;
        non_negative("sensors.load_cell.noise_rms_n", l.noise_rms_n)?;
        finite("sensors.load_cell.bias_n", l.bias_n)?;
        if !(2..=24).contains(&self.daq.bits) {
            return Err(SimError::param("sensors.daq.bits", self.daq.bits, "must be in 2..=24"));
        }
        positive("sensors.daq.range_v", self.daq.range_v)?;
        non_negative("sensors.daq.noise_lsb_rms", self.daq.noise_lsb_rms)
    }
}

/// The physical quantities a sample measures.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Physical {
    pub(crate) a_base: f64,
    pub(crate) a_mass: f64,
    pub(crate) x_rel: f64,
    pub(crate) force: f64,
}

/// One transducer and its DAQ input, with every factor precomputed so a conversion is a handful of
/// multiply-adds and no division: `code = round(x (k1 + x k2) + n kn + off)` for the clamped SI value x
/// and a standard normal n, then `SI = code q - r0`.
#[derive(Debug, Clone, Copy)]
struct Channel {
    bias: f64,
    range: f64,
    /// sens / LSB: codes per SI unit.
    k1: f64,
    /// bow sens / LSB (0 for linear transducers).
    k2: f64,
    /// Combined transducer + DAQ noise, LSB rms.
    kn: f64,
    /// range_v / LSB: the code of 0 V.
    off: f64,
    /// LSB / sens: SI per code.
    q: f64,
    /// range_v / sens: SI of code 0, negated.
    r0: f64,
}

impl Channel {
    /// A transducer of sensitivity `sens` (V per SI unit), `bias` and `range` (SI), quadratic bow
    /// coefficient `bow` (1/SI) and noise `sigma_v` (V rms), through a DAQ of step `lsb` and rails
    /// +/- `rail_v` (V).
    fn new(sens: f64, bias: f64, range: f64, bow: f64, sigma_v: f64, lsb: f64, rail_v: f64) -> Self {
        let inv_lsb = 1.0 / lsb;
        Channel {
            bias,
            range,
            k1: sens * inv_lsb,
            k2: bow * sens * inv_lsb,
            kn: sigma_v * inv_lsb,
            off: rail_v * inv_lsb,
            q: lsb / sens,
            r0: rail_v / sens,
        }
    }
}

/// The accelerometers' bandwidth poles, advanced at every physics sub-step.
#[derive(Debug, Clone)]
pub(crate) struct AccelPoles {
    pub(crate) base: f64,
    pub(crate) mass: f64,
    kb: f64,
    km: f64,
}

impl SubstepSink for AccelPoles {
    const ACTIVE: bool = true;
    #[inline]
    fn push(&mut self, a_base: f64, a_mass: f64) {
        self.base += self.kb * (a_base - self.base);
        self.mass += self.km * (a_mass - self.mass);
    }
    #[inline]
    fn gains(&self) -> (f64, f64) {
        (self.kb, self.km)
    }
    #[inline]
    fn state(&self) -> (f64, f64) {
        (self.base, self.mass)
    }
    #[inline]
    fn set_state(&mut self, base: f64, mass: f64) {
        (self.base, self.mass) = (base, mass);
    }
}

/// 1.5 2^52: adding and subtracting it rounds a value in [0, 2^51) to the nearest integer.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// Pole gain 1 - exp(-2 pi fc h) (exact for a held input), 1 = no filter.
fn pole_gain(fc: f64, h: f64) -> f64 {
    if fc > 0.0 {
        -(-std::f64::consts::TAU * fc * h).exp_m1()
    } else {
        1.0
    }
}

/// Runtime sensor chain.
#[derive(Debug, Clone)]
pub(crate) struct Sensors {
    pub(crate) ideal: bool,
    load_cell: bool,
    /// a_base, a_mass, string pot, load cell, and a second accelerometer of the `base_accel` type
    /// (the quarter car's road accelerometer; read only by [`Sensors::read_extra_accel`]).
    ch: [Channel; 5],
    /// The top code, 2^bits - 1 (exact in f64).
    max_code: f64,
    gauss: Gaussian,
    pub(crate) poles: AccelPoles,
}

impl Sensors {
    /// Build for control period `period_s` and sub-step `h` (s), filters settled on `initial`.
    pub(crate) fn new(cfg: &SensorsConfig, seed: u64, period_s: f64, h: f64, initial: Physical) -> Self {
        let lsb = cfg.daq.lsb_v();
        let daq_sigma = cfg.daq.noise_lsb_rms * lsb;
        let combine = |s: f64| (s * s + daq_sigma * daq_sigma).sqrt();
        let half_band = (0.5 / period_s).sqrt();
        let rail = cfg.daq.range_v;
        let accel = |a: &AccelerometerConfig| {
            let sigma = combine(a.noise_density_g_per_rthz * half_band * a.sensitivity_v_per_g);
            let sens = a.sensitivity_v_per_g / STANDARD_GRAVITY;
            Channel::new(sens, a.bias_g * STANDARD_GRAVITY, a.range_g * STANDARD_GRAVITY, 0.0, sigma, lsb, rail)
        };
        let p = &cfg.string_pot;
        let half = 0.5 * p.range_m;
        let bow = p.nonlinearity_fs * p.range_m / (half * half);
        let pot_sigma = combine(p.noise_rms_m * p.sensitivity_v_per_m);
        let pot = Channel::new(p.sensitivity_v_per_m, 0.0, half, bow, pot_sigma, lsb, rail);
        let l = &cfg.load_cell;
        let cell_sigma = combine(l.noise_rms_n * l.sensitivity_v_per_n);
        let cell = Channel::new(l.sensitivity_v_per_n, l.bias_n, l.range_n, 0.0, cell_sigma, lsb, rail);
        Self {
            ideal: cfg.ideal,
            load_cell: cfg.load_cell.enabled,
            ch: [accel(&cfg.base_accel), accel(&cfg.mass_accel), pot, cell, accel(&cfg.base_accel)],
            max_code: ((1u64 << cfg.daq.bits.min(52)) - 1) as f64,
            gauss: Gaussian::new(seed),
            poles: AccelPoles {
                base: initial.a_base,
                mass: initial.a_mass,
                kb: pole_gain(cfg.base_accel.bandwidth_hz, h),
                km: pole_gain(cfg.mass_accel.bandwidth_hz, h),
            },
        }
    }

    /// One channel through transducer and DAQ: one normal draw, then a few multiply-adds, compares
    /// and selects (each clamp one `minsd`/`maxsd`), no division, no libm call, no float-to-int cast.
    /// `BOW`: whether the channel has a non-linearity term (only the string pot does).
    #[inline(always)]
    fn convert<const BOW: bool>(&mut self, i: usize, phys: f64) -> Signal {
        let c = self.ch[i];
        let noise = self.gauss.next();
        let x = phys + c.bias;
        let saturated = x.is_nan() || x.abs() >= c.range;
        let x = if x > -c.range { x } else { -c.range }; // NaN -> -range
        let x = if x < c.range { x } else { c.range };
        let lin = if BOW { x * (c.k1 + x * c.k2) } else { x * c.k1 };
        let raw = lin + noise * c.kn + c.off;
        // Clip to the rails, then round to the nearest code by the 2^52 trick (exact below 2^52).
        let raw = if raw < self.max_code { raw } else { self.max_code };
        let raw = if raw > 0.0 { raw } else { 0.0 };
        let code = (raw + ROUND) - ROUND;
        let at_rail = code <= 0.0 || code >= self.max_code;
        let value = code * c.q - c.r0;
        let status = if saturated | at_rail { SignalStatus::OutOfRange } else { SignalStatus::Fresh };
        Signal { value, status }
    }

    /// Read all four signals: a_base, a_mass, x_rel, force. Never allocates.
    #[inline]
    pub(crate) fn read(&mut self, truth: Physical) -> [Signal; 4] {
        if self.ideal {
            let f = if self.load_cell { Signal::fresh(truth.force) } else { Signal::missing() };
            return [Signal::fresh(truth.a_base), Signal::fresh(truth.a_mass), Signal::fresh(truth.x_rel), f];
        }
        let a_base = self.convert::<false>(0, self.poles.base);
        let a_mass = self.convert::<false>(1, self.poles.mass);
        let x_rel = self.convert::<true>(2, truth.x_rel);
        let f = if self.load_cell { self.convert::<false>(3, truth.force) } else { Signal::missing() };
        [a_base, a_mass, x_rel, f]
    }

    /// One more accelerometer of the `base_accel` type reading `a` (m/s^2), drawn after the four of
    /// [`Sensors::read`] so the bed's noise sequence is untouched. Its bandwidth pole is not modelled
    /// (the value is taken at the sample instant). Never allocates.
    #[inline]
    pub(crate) fn read_extra_accel(&mut self, a: f64) -> Signal {
        if self.ideal {
            return Signal::fresh(a);
        }
        self.convert::<false>(4, a)
    }
}

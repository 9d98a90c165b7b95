//! The sensor chain: determinism, noise levels, quantisation, rails, bandwidth, the ideal preset.

use hal::{Command, Rig, Sample, SignalStatus};

use super::{amplitude_at, ideal_bed};
use crate::sensors::STANDARD_GRAVITY as G;
use crate::{DamperConfig, Excitation, SensorsConfig, SimConfig, SimRig};

fn samples(cfg: &SimConfig, n: usize, current: f64) -> Vec<Sample> {
    let mut rig = SimRig::new(cfg).unwrap();
    (0..n)
        .map(|_| {
            let s = rig.read().unwrap();
            rig.write(&Command { current, shaker: None }).unwrap();
            s
        })
        .collect()
}

fn bits(s: &Sample) -> [u64; 4] {
    [s.a_base.value.to_bits(), s.a_mass.value.to_bits(), s.x_rel.value.to_bits(), s.force.value.to_bits()]
}

/// The bed at rest (ideal damper, no excitation) with realistic sensors.
fn at_rest(sensors: SensorsConfig) -> SimConfig {
    SimConfig { sensors, ..ideal_bed(0.5, Excitation::None) }
}

#[test]
fn same_seed_same_bits_other_seed_differs() {
    let cfg = SimConfig::default(); // MR damper, realistic sensors, sine
    let a = samples(&cfg, 10_000, 0.3);
    let b = samples(&cfg, 10_000, 0.3);
    assert!(a.iter().zip(&b).all(|(x, y)| bits(x) == bits(y) && x.t_ns == y.t_ns));
    let c = samples(&SimConfig { seed: 2, ..cfg }, 10_000, 0.3);
    let differ = a.iter().zip(&c).filter(|(x, y)| bits(x) != bits(y)).count();
    assert!(differ > 9_000, "only {differ} samples differ with another seed");
}

/// Standard deviation of `xs`.
fn rms_dev(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = xs.clone().count() as f64;
    let mean = xs.clone().sum::<f64>() / n;
    ((xs.map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt(), mean)
}

/// Noise rms is the configured sensor + DAQ noise (plus the quantisation's LSB^2 / 12), within 10 %;
/// the bias is where it is configured.
#[test]
fn noise_rms_and_bias_match_config() {
    let cfg = at_rest(SensorsConfig::realistic());
    let s = cfg.sensors.clone();
    let v = samples(&cfg, 10_000, 0.0);
    let lsb = s.daq.lsb_v();
    let total = |sensor_v: f64, sens: f64| {
        (sensor_v.powi(2) + (s.daq.noise_lsb_rms * lsb).powi(2) + lsb * lsb / 12.0).sqrt() / sens
    };
    let fs_half: f64 = 1000.0;
    let acc_sens = s.base_accel.sensitivity_v_per_g / G;
    let acc =
        total(s.base_accel.noise_density_g_per_rthz * fs_half.sqrt() * s.base_accel.sensitivity_v_per_g, acc_sens);
    let pot = total(s.string_pot.noise_rms_m * s.string_pot.sensitivity_v_per_m, s.string_pot.sensitivity_v_per_m);
    let cell = total(s.load_cell.noise_rms_n * s.load_cell.sensitivity_v_per_n, s.load_cell.sensitivity_v_per_n);
    let checks = [
        ("a_base", rms_dev(v.iter().map(|s| s.a_base.value)), acc, s.base_accel.bias_g * G),
        ("a_mass", rms_dev(v.iter().map(|s| s.a_mass.value)), acc, s.mass_accel.bias_g * G),
        ("x_rel", rms_dev(v.iter().map(|s| s.x_rel.value)), pot, 0.0),
        ("force", rms_dev(v.iter().map(|s| s.force.value)), cell, 0.0),
    ];
    for (name, (rms, mean), want, bias) in checks {
        assert!((rms / want - 1.0).abs() < 0.1, "{name}: rms {rms} vs {want}");
        assert!((mean - bias).abs() < 3.0 * want / 100.0 + 1e-12, "{name}: mean {mean} vs bias {bias}");
    }
    assert!(v.iter().all(|s| s.a_base.status == SignalStatus::Fresh && s.x_rel.status == SignalStatus::Fresh));
    // Sensor noise alone (no DAQ noise, far above one LSB).
    let mut quiet = SensorsConfig::realistic();
    quiet.daq.noise_lsb_rms = 0.0;
    quiet.string_pot.noise_rms_m = 1e-3;
    let v = samples(&at_rest(quiet), 10_000, 0.0);
    let (rms, _) = rms_dev(v.iter().map(|s| s.x_rel.value));
    assert!((rms / 1e-3 - 1.0).abs() < 0.1, "string pot noise {rms}");
}

/// Noise-free sensors: every reading is a DAQ code, and neighbouring codes are one LSB apart.
#[test]
fn quantisation_step_is_one_lsb() {
    let mut s = SensorsConfig::realistic();
    s.daq.noise_lsb_rms = 0.0;
    s.string_pot.noise_rms_m = 0.0;
    s.string_pot.nonlinearity_fs = 0.0;
    let cfg = SimConfig { initial_x_rel_m: 1e-3, ..at_rest(s.clone()) };
    let cfg = SimConfig { damper: DamperConfig::from_name("ideal").unwrap(), ..cfg };
    let v = samples(&cfg, 4000, 0.0); // undamped: x_r swings +/- 1 mm
    let lsb = s.daq.lsb_v();
    let sens = s.string_pot.sensitivity_v_per_m;
    let mut codes: Vec<i64> = v
        .iter()
        .map(|x| {
            let c = (x.x_rel.value * sens + s.daq.range_v) / lsb;
            assert!((c - c.round()).abs() < 1e-6, "not on a code: {c}");
            c.round() as i64
        })
        .collect();
    codes.sort();
    codes.dedup();
    assert!(codes.len() > 40, "{} codes", codes.len());
    assert!(codes.windows(2).all(|w| w[1] - w[0] == 1), "missing codes");
    let mut vals: Vec<f64> = v.iter().map(|x| x.x_rel.value).collect();
    vals.sort_by(f64::total_cmp);
    vals.dedup();
    let step = vals.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    assert!((step - lsb / sens).abs() < 1e-12, "step {step} vs LSB {}", lsb / sens);
}

#[test]
fn rails_give_out_of_range() {
    // Accelerometer beyond +/-10 g: 2 mm at 40 Hz is 12.9 g.
    let cfg = SimConfig {
        sensors: SensorsConfig::realistic(),
        ..ideal_bed(0.5, Excitation::Sine { amplitude_m: 2e-3, freq_hz: 40.0 })
    };
    let v = samples(&cfg, 2000, 0.4);
    let oor: Vec<_> = v.iter().filter(|s| s.a_base.status == SignalStatus::OutOfRange).collect();
    assert!(!oor.is_empty() && oor.len() < v.len() / 2, "{} of {}", oor.len(), v.len());
    assert!(oor.iter().all(|s| s.a_base.value.abs() > 9.9 * G && s.a_base.value.abs() < 10.1 * G));
    // String pot beyond its travel (+/-152.5 mm).
    let cfg =
        SimConfig { initial_x_rel_m: 0.2, sensors: SensorsConfig::realistic(), ..ideal_bed(0.0, Excitation::None) };
    let v = samples(&cfg, 400, 0.0);
    assert!(v.iter().any(|s| s.x_rel.status == SignalStatus::OutOfRange));
    assert!(v.iter().any(|s| s.x_rel.status == SignalStatus::Fresh));
    assert!(v.iter().all(|s| s.x_rel.value.abs() <= 0.1525 + 1e-3));
    // DAQ rail: 15 V from a load cell offset.
    let mut s = SensorsConfig::realistic();
    s.load_cell.sensitivity_v_per_n = 0.1;
    s.load_cell.bias_n = 150.0;
    s.load_cell.range_n = 1000.0;
    let v = samples(&at_rest(s), 10, 0.0);
    assert!(v.iter().all(|s| s.force.status == SignalStatus::OutOfRange && (s.force.value - 99.98).abs() < 0.02));
    // And a disabled load cell is missing.
    let mut s = SensorsConfig::realistic();
    s.load_cell.enabled = false;
    let v = samples(&at_rest(s), 10, 0.0);
    assert!(v.iter().all(|s| s.force.status == SignalStatus::Missing));
}

/// The accelerometers' 500 Hz pole, run at the sub-step rate: 100 Hz reads |H| = 0.9806.
#[test]
fn accelerometer_bandwidth() {
    let mut s = SensorsConfig::realistic();
    s.daq.noise_lsb_rms = 0.0;
    s.base_accel.noise_density_g_per_rthz = 0.0;
    s.base_accel.bias_g = 0.0;
    let f = 100.0;
    for current in [0.4, 0.0] {
        let cfg =
            SimConfig { sensors: s.clone(), ..ideal_bed(0.5, Excitation::Sine { amplitude_m: 5e-5, freq_hz: f }) };
        let v = samples(&cfg, 4000, current);
        let w = std::f64::consts::TAU * f;
        let pts: Vec<(f64, f64)> = v[1000..].iter().map(|s| (s.t_ns as f64 * 1e-9, s.a_base.value)).collect();
        let ratio = amplitude_at(w, &pts) / (w * w * 5e-5);
        let h = 1.0 / (1.0 + (f / 500.0f64).powi(2)).sqrt();
        assert!((ratio / h - 1.0).abs() < 3e-3, "ratio {ratio} vs {h}");
    }
}

/// `SensorsConfig::ideal()` returns the truth exactly, always fresh.
#[test]
fn ideal_preset_is_exact_truth() {
    for model in ["ideal", "mr", "bouc-wen"] {
        let cfg = SimConfig {
            damper: DamperConfig::from_name(model).unwrap(),
            sensors: SensorsConfig::ideal(),
            ..SimConfig::default()
        };
        let mut rig = SimRig::new(&cfg).unwrap();
        for k in 0..2000 {
            let s = rig.read().unwrap();
            let t = rig.truth();
            assert_eq!(s.a_base.value, t.a_base);
            assert_eq!(s.a_mass.value, t.a_mass);
            assert_eq!(s.x_rel.value, t.x_rel);
            assert_eq!(s.force.value, t.force);
            assert!(s.core_usable() && s.force.usable());
            rig.write(&Command { current: if k % 100 < 50 { 0.4 } else { 0.0 }, shaker: None }).unwrap();
        }
    }
}

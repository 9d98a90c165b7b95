//! The bed against closed forms and against a plain stage-by-stage RK4.

use hal::{Command, Rig};

use super::{amplitude_at, ideal_bed, run};
use crate::{DamperConfig, Excitation, IdealDamperConfig, PlantConfig, SimConfig, SimRig};

/// Steady-state amplitudes of x_r and x'' of the passive ideal damper match
/// lambda = r^2 / sqrt((1 - r^2)^2 + (2 zeta r)^2) and eta = r^2 sqrt(1 + (2 zeta r)^2) / sqrt(...).
#[test]
fn passive_sine_matches_transmissibility() {
    let plant = PlantConfig::default();
    let wn = plant.omega_n();
    let y = 2e-3;
    for zeta in [0.1, 0.8] {
        for r in [0.5, 1.0, 2.0, 3.0] {
            let f = r * plant.natural_freq_hz();
            let mut rig = SimRig::new(&ideal_bed(zeta, Excitation::Sine { amplitude_m: y, freq_hz: f })).unwrap();
            // 4 s settles the zeta = 0.1 transient to e^-16; then fit 2 s.
            run(&mut rig, 8000, 0.4, |_| {});
            let (mut xr, mut acc) = (Vec::new(), Vec::new());
            run(&mut rig, 4000, 0.4, |t| {
                xr.push((t.t_s, t.x_rel));
                acc.push((t.t_s, t.a_mass));
            });
            let w = std::f64::consts::TAU * f;
            let den = ((1.0 - r * r).powi(2) + (2.0 * zeta * r).powi(2)).sqrt();
            let lambda = r * r / den;
            let eta = r * r * (1.0 + (2.0 * zeta * r).powi(2)).sqrt() / den;
            let got_l = amplitude_at(w, &xr) / y;
            let got_e = amplitude_at(w, &acc) / (wn * wn * y);
            assert!((got_l / lambda - 1.0).abs() < 2e-3, "zeta {zeta} r {r}: lambda {got_l} vs {lambda}");
            assert!((got_e / eta - 1.0).abs() < 2e-3, "zeta {zeta} r {r}: eta {got_e} vs {eta}");
        }
    }
}

/// With no damping and no excitation the oscillator keeps its energy: RK4's error at w h = 0.002 is
/// about 1e-19 per step, Euler's or a wrong stage weight's would be visible.
#[test]
fn undamped_oscillator_conserves_energy() {
    let cfg = SimConfig { initial_x_rel_m: 1e-3, initial_v_rel_mps: 0.02, ..ideal_bed(0.0, Excitation::None) };
    let (k, m) = (cfg.plant.stiffness_n_per_m, cfg.plant.mass_kg);
    let energy = |x: f64, v: f64| 0.5 * k * x * x + 0.5 * m * v * v;
    let mut rig = SimRig::new(&cfg).unwrap();
    let e0 = energy(1e-3, 0.02);
    let mut worst = 0.0f64;
    run(&mut rig, 20_000, 0.4, |t| worst = worst.max((energy(t.x_rel, t.v_rel) / e0 - 1.0).abs()));
    assert!(worst < 1e-6, "relative energy drift {worst}");
    // And it really oscillated at w_n: after 10 s the phase is w_n * 10.
    let t = rig.truth();
    let wn = cfg.plant.omega_n();
    let a = (1e-3f64.powi(2) + (0.02 / wn).powi(2)).sqrt();
    let phi = (1e-3 / a).asin();
    assert!((t.x_rel - a * (wn * 10.0 + phi).sin()).abs() < 1e-9, "x {} vs {}", t.x_rel, a * (wn * 10.0 + phi).sin());
}

/// Reference: the stage-by-stage RK4 of the ideal-damper bed with y'' from `Excitation::motion` and the
/// lag evaluated in closed form, at `n` sub-steps per period and command `current(k)`. Returns x_r, x_r'
/// and the accelerometer poles (gains `kb`, `km`) run on the sub-step ends.
fn reference(cfg: &SimConfig, periods: u64, current: impl Fn(u64) -> f64, (kb, km): (f64, f64)) -> [f64; 4] {
    let DamperConfig::Ideal(d) = &cfg.damper else { panic!("ideal only") };
    let w2 = cfg.plant.omega_n().powi(2);
    let pmax = 2.0 * d.zeta_max * cfg.plant.omega_n();
    let n = cfg.substeps();
    let h = cfg.physics_step_ns as f64 * 1e-9;
    let tau = d.response_time_s / std::f64::consts::LN_10;
    let (mut x, mut v, mut p) = (cfg.initial_x_rel_m, cfg.initial_v_rel_mps, 0.0);
    let a = |t: f64| cfg.excitation.motion(t).a;
    let (mut fb, mut fm) = (a(0.0), -w2 * x);
    for k in 0..periods {
        let pc = pmax * (current(k) / d.i_max).clamp(0.0, 1.0);
        if tau == 0.0 {
            p = pc;
        }
        for i in 0..n {
            let t0 = (k * n + i) as f64 * h;
            let lag = |s: f64| if tau > 0.0 { pc + (p - pc) * (-s / tau).exp() } else { pc };
            let f = |t: f64, p: f64, x: f64, v: f64| -w2 * x - p * v - a(t);
            let k1 = f(t0, lag(0.0), x, v);
            let (x2, v2) = (x + h / 2.0 * v, v + h / 2.0 * k1);
            let k2 = f(t0 + h / 2.0, lag(h / 2.0), x2, v2);
            let (x3, v3) = (x + h / 2.0 * v2, v + h / 2.0 * k2);
            let k3 = f(t0 + h / 2.0, lag(h / 2.0), x3, v3);
            let (x4, v4) = (x + h * v3, v + h * k3);
            let k4 = f(t0 + h, lag(h), x4, v4);
            x += h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
            v += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            p = lag(h);
            fb += kb * (a(t0 + h) - fb);
            fm += km * (-(w2 * x + p * v) - fm);
        }
    }
    [x, v, fb, fm]
}

/// The fast paths (period maps, lag polynomials, anchor rotations) are RK4 at the physics step: they
/// agree with the plain reference over 3 s of a switching command, with and without a lag, on a sine, a
/// stepped sine and a sweep.
#[test]
fn fast_paths_equal_stagewise_rk4() {
    let excitations = [
        Excitation::Sine { amplitude_m: 2e-3, freq_hz: 9.3 },
        Excitation::SteppedSine { amplitude_m: 2e-3, freqs_hz: vec![5.0, 11.0], dwell_s: 1.0, ramp_s: 0.1 },
        Excitation::LogSweep { amplitude_m: 2e-3, f_start_hz: 5.0, f_end_hz: 15.0, duration_s: 3.0, ramp_s: 0.0 },
    ];
    // Three levels held 37 periods each, and a stretch of a command that moves every period.
    let current =
        |k: u64| if k > 5000 { 0.2 + 0.1 * ((k % 7) as f64) / 7.0 } else { [0.4, 0.05, 0.25][(k / 37 % 3) as usize] };
    for exc in excitations {
        for t90 in [0.0, 8e-3] {
            let cfg = SimConfig {
                damper: DamperConfig::Ideal(IdealDamperConfig { response_time_s: t90, ..IdealDamperConfig::default() }),
                initial_x_rel_m: 1e-3,
                ..ideal_bed(0.8, exc.clone())
            };
            // Compare at the end of the switching stretch (maps in use) and after the moving one.
            let mut rig = SimRig::new(&cfg).unwrap();
            let mut k = 0;
            for periods in [5000, 6000] {
                while k < periods {
                    rig.read().unwrap();
                    rig.write(&Command { current: current(k), shaker: None }).unwrap();
                    k += 1;
                }
                let [x, v, ..] = reference(&cfg, periods, current, (0.0, 0.0));
                let t = rig.truth();
                // Rounding differences only: about 1e-17 m and 1e-15 m/s here.
                assert!((t.x_rel - x).abs() < 1e-14, "{exc:?} t90 {t90} at {k}: x {} vs {x}", t.x_rel);
                assert!((t.v_rel - v).abs() < 1e-12, "{exc:?} t90 {t90} at {k}: v {} vs {v}", t.v_rel);
            }
        }
    }
}

/// The same with realistic sensors (noise-free, 24-bit DAQ): the accelerometer poles ride along in the
/// period maps (4x4) and in the sub-step loops; readings match the reference poles to two LSB.
#[test]
fn fast_paths_carry_the_sensor_poles() {
    let mut sensors = crate::SensorsConfig::realistic();
    sensors.daq.bits = 24;
    sensors.daq.noise_lsb_rms = 0.0;
    for a in [&mut sensors.base_accel, &mut sensors.mass_accel] {
        a.noise_density_g_per_rthz = 0.0;
        a.bias_g = 0.0;
    }
    let lsb_si = sensors.daq.lsb_v() / (sensors.base_accel.sensitivity_v_per_g / crate::sensors::STANDARD_GRAVITY);
    let h = 50e-6;
    let k = -(-std::f64::consts::TAU * 500.0 * h).exp_m1();
    let current = |k: u64| [0.4, 0.05, 0.25][(k / 37 % 3) as usize];
    for t90 in [0.0, 8e-3] {
        let cfg = SimConfig {
            damper: DamperConfig::Ideal(IdealDamperConfig { response_time_s: t90, ..IdealDamperConfig::default() }),
            sensors: sensors.clone(),
            initial_x_rel_m: 1e-3,
            ..ideal_bed(0.8, Excitation::Sine { amplitude_m: 2e-3, freq_hz: 9.3 })
        };
        let mut rig = SimRig::new(&cfg).unwrap();
        for periods in [1000u64, 1500] {
            while rig.time_ns() < periods * 500_000 {
                let kk = rig.time_ns() / 500_000;
                rig.read().unwrap();
                rig.write(&Command { current: current(kk), shaker: None }).unwrap();
            }
            let [.., fb, fm] = reference(&cfg, periods, current, (k, k));
            let s = rig.read().unwrap();
            assert!((s.a_base.value - fb).abs() < 2.0 * lsb_si, "t90 {t90}: base {} vs {fb}", s.a_base.value);
            assert!((s.a_mass.value - fm).abs() < 2.0 * lsb_si, "t90 {t90}: mass {} vs {fm}", s.a_mass.value);
        }
    }
}

/// Truth bookkeeping: time stamps, the base motion, x'' = -(k x_r + F) / m, and the relation between
/// relative and absolute quantities.
#[test]
fn truth_and_sample_times_are_consistent() {
    let exc = Excitation::Sine { amplitude_m: 2e-3, freq_hz: 7.0 };
    let mut rig = SimRig::new(&ideal_bed(0.3, exc.clone())).unwrap();
    for k in 0..2000u64 {
        let s = rig.read().unwrap();
        let t = rig.truth();
        assert_eq!(s.t_ns, k * 500_000);
        assert_eq!(t.t_s, (k * 500_000) as f64 * 1e-9);
        let m = exc.motion(t.t_s);
        assert!((t.y - m.y).abs() < 1e-15 && (t.v_base - m.v).abs() < 1e-13 && (t.a_base - m.a).abs() < 1e-10);
        let p = &rig.config().plant;
        assert!((t.a_mass + (p.stiffness_n_per_m * t.x_rel + t.force) / p.mass_kg).abs() < 1e-12);
        assert!((t.force - p.damping_coeff(t.zeta) * t.v_rel).abs() < 1e-12);
        rig.write(&Command { current: 0.4, shaker: None }).unwrap();
    }
    assert_eq!(rig.time_ns(), 2000 * 500_000);
}

/// Bad commands are 0 A, and the shaker field is ignored.
#[test]
fn nan_and_negative_currents_are_zero_and_shaker_is_ignored() {
    let cfg = SimConfig { initial_x_rel_m: 2e-3, ..SimConfig::default() };
    let mut a = SimRig::new(&cfg).unwrap();
    let mut b = SimRig::new(&cfg).unwrap();
    for k in 0..3000 {
        let bad = [f64::NAN, -1.0, f64::NEG_INFINITY, f64::INFINITY][k % 4];
        let (sa, sb) = (a.read().unwrap(), b.read().unwrap());
        assert_eq!(sa, sb);
        a.write(&Command { current: bad, shaker: Some(0.01) }).unwrap();
        b.write(&Command { current: 0.0, shaker: None }).unwrap();
        // Bit-equal (Debug prints every digit; zeta is NaN for the MR damper, so == would not do).
        assert_eq!(format!("{:?}", a.truth()), format!("{:?}", b.truth()));
        assert_eq!(a.truth().current, 0.0);
    }
}

/// Switching excitation keeps x_r, the mass's absolute velocity and the clock; the new excitation
/// starts at its own t = 0.
#[test]
fn set_excitation_keeps_state_and_time() {
    let mut rig = SimRig::new(&ideal_bed(0.2, Excitation::Sine { amplitude_m: 2e-3, freq_hz: 8.0 })).unwrap();
    run(&mut rig, 1234, 0.4, |_| {});
    let before = rig.truth();
    let new = Excitation::Sine { amplitude_m: 1e-3, freq_hz: 12.0 };
    rig.set_excitation(new.clone()).unwrap();
    let after = rig.truth();
    assert_eq!((after.x_rel, after.t_s), (before.x_rel, before.t_s));
    assert!((after.v_rel + after.v_base - (before.v_rel + before.v_base)).abs() < 1e-15, "x' kept");
    assert_ne!(after.v_rel, before.v_rel, "the table's velocity jumped, so x_r' did");
    assert_eq!(rig.excitation_time_s(), 0.0);
    assert_eq!(after.v_base, new.motion(0.0).v);
    assert_eq!(rig.config().excitation, new);
    // And it runs on the new clock.
    run(&mut rig, 100, 0.4, |_| {});
    assert!((rig.truth().y - new.motion(0.05).y).abs() < 1e-15);
    let bad = Excitation::Sine { amplitude_m: 1e-3, freq_hz: 1e4 };
    assert!(rig.set_excitation(bad).unwrap_err().to_string().contains("freq_hz"));
    // Stepped sine index through the rig.
    rig.set_excitation(Excitation::SteppedSine {
        amplitude_m: 1e-3,
        freqs_hz: vec![5.0, 6.0],
        dwell_s: 0.2,
        ramp_s: 0.0,
    })
    .unwrap();
    assert_eq!(rig.current_step(), Some(0));
    run(&mut rig, 600, 0.4, |_| {});
    assert_eq!(rig.current_step(), Some(1));
}

/// Plain-old-data checks on presets driven through a rig.
#[test]
fn presets_run() {
    for name in ["test-bed", "test-bed-effective", "table1", "heavy-vehicle"] {
        let plant = PlantConfig::preset(name).unwrap();
        let cfg = SimConfig { plant, ..ideal_bed(0.3, Excitation::Sine { amplitude_m: 1e-3, freq_hz: 3.0 }) };
        let mut rig = SimRig::new(&cfg).unwrap();
        run(&mut rig, 4000, 0.4, |t| assert!(t.x_rel.is_finite() && t.x_rel.abs() < 0.05, "{name}"));
    }
}

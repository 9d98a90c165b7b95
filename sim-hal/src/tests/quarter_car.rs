//! The 2-DOF quarter car against closed forms, energy, its eigenvalues, itself (determinism) and the
//! allocator.

use std::f64::consts::TAU;

use hal::{Command, Rig};

use super::alloc_count::allocs;
use super::amplitude_at;
use crate::{
    DamperConfig, Excitation, IdealDamperConfig, QuarterCarConfig, QuarterCarRig, QuarterCarSimConfig, QuarterCarTruth,
    SensorsConfig,
};

/// The car with the ideal damper at a constant `c` (N s/m, instant), ideal sensors and `exc`.
fn linear_car(plant: QuarterCarConfig, c: f64, exc: Excitation) -> QuarterCarSimConfig {
    let zeta_max = plant.damping_ratio(c);
    QuarterCarSimConfig {
        plant,
        damper: DamperConfig::Ideal(IdealDamperConfig { zeta_max, ..IdealDamperConfig::default() }),
        sensors: SensorsConfig::ideal(),
        excitation: exc,
        ..QuarterCarSimConfig::default()
    }
}

/// Run `n` periods at constant `current`, calling `f` with the truth at each sampling instant.
fn run(rig: &mut QuarterCarRig, n: u64, current: f64, mut f: impl FnMut(&QuarterCarTruth)) {
    for _ in 0..n {
        rig.read().unwrap();
        f(&rig.truth());
        rig.write(&Command { current, shaker: None }).unwrap();
    }
}

/// One frequency, faded in over 1 s so the start excites little transient.
fn road_sine(amplitude_m: f64, freq_hz: f64) -> Excitation {
    Excitation::SteppedSine { amplitude_m, freqs_hz: vec![freq_hz], dwell_s: 1e3, ramp_s: 1.0 }
}

/// Steady-state amplitudes of x_b'', x_w'' and the stroke match the closed-form transfer functions
/// within 0.5 % (what RK4 at 50 us gives is far inside that; a wrong coupling term, mass or sign is
/// not), over the body mode, between the modes, at wheel hop and above, with and without tyre damping.
#[test]
fn linear_car_matches_closed_form_response() {
    let y = 0.01;
    let mut worst = 0.0f64;
    for (c, c2) in [(8000.0, 0.0), (2000.0, 0.0), (8000.0, 1500.0)] {
        let plant = QuarterCarConfig { tyre_damping_n_s_per_m: c2, ..QuarterCarConfig::default() };
        let freqs: &[f64] =
            if c2 == 0.0 && c == 8000.0 { &[0.5, 1.0, 1.6, 3.0, 6.0, 10.0, 15.8, 25.0] } else { &[1.0, 15.8] };
        for &f in freqs {
            let mut rig = QuarterCarRig::new(&linear_car(plant.clone(), c, road_sine(y, f))).unwrap();
            // 1 s ramp, then 15 s: the body mode at zeta 0.075 (c = 2000) decays by e^-7.5, and the
            // fit over whole seconds rejects the rest well below the tolerance.
            run(&mut rig, 32_000, 0.4, |_| {});
            let (mut ab, mut aw, mut r) = (Vec::new(), Vec::new(), Vec::new());
            run(&mut rig, 8000, 0.4, |t| {
                ab.push((t.t_s, t.a_sprung));
                aw.push((t.t_s, t.a_unsprung));
                r.push((t.t_s, t.stroke));
            });
            let w = TAU * f;
            let want = plant.frequency_response(c, f);
            let errs = [
                amplitude_at(w, &ab) / y / want.sprung_accel_per_m - 1.0,
                amplitude_at(w, &aw) / y / want.unsprung_accel_per_m - 1.0,
                amplitude_at(w, &r) / y / want.lambda - 1.0,
            ];
            eprintln!(
                "c {c} c2 {c2} f {f}: rel. errors x_b'' {:.2e} x_w'' {:.2e} stroke {:.2e}",
                errs[0], errs[1], errs[2]
            );
            for e in errs {
                assert!(e.abs() < 5e-3, "c {c} c2 {c2} f {f}: errors {errs:?}");
                worst = worst.max(e.abs());
            }
        }
    }
    eprintln!("worst relative error {worst:.2e}");
}

/// The transfer functions are the thesis's eq. 1-13 for eta, and lambda = w^2 w_w^2 / Delta with
/// eq. 1-13's Delta (the stroke transfer function -m_b s^2 k2 / D). Eq. 1-16 as printed,
/// w^2 w_b sqrt(w_b^2 + (2 zeta w)^2) / Delta, is eta w_b^2 / w_w^2, not the stroke: at low frequency
/// it goes as w^2 / w_w^2 where the stroke goes as w^2 / w_b^2.
#[test]
fn closed_form_is_thesis_eq_1_13() {
    let p = QuarterCarConfig::default();
    let (wb, ww) = (p.omega_b(), p.omega_w());
    let rm = p.sprung_mass_kg / p.unsprung_mass_kg;
    for c in [0.0, 4000.0, 20_000.0] {
        let z = p.damping_ratio(c);
        for f in [0.1, 0.9, 1.0, 2.5, 7.0, 15.0, 40.0] {
            let w = TAU * f;
            let a = -wb * wb * ww * ww;
            let b = 2.0 * wb * ww * ww * w * z;
            let cc = w.powi(4) - (rm * wb * wb + ww * ww + wb * wb) * w * w + ww * ww * wb * wb;
            let d = 2.0 * w * wb * ww * (z * ww) - 2.0 * w.powi(3) * (z * wb + rm * z * wb);
            let delta = cc.hypot(d);
            let eta = w * w * a.hypot(b) / (wb * wb * delta);
            let lambda = w * w * ww * ww / delta;
            let got = p.frequency_response(c, f);
            assert!((got.eta / eta - 1.0).abs() < 1e-9, "c {c} f {f}: eta {} vs {eta}", got.eta);
            assert!((got.lambda / lambda - 1.0).abs() < 1e-9, "c {c} f {f}: lambda {} vs {lambda}", got.lambda);
            assert!((got.sprung_accel_per_m / (eta * wb * wb) - 1.0).abs() < 1e-9);
        }
    }
    // Far above both modes the tyre takes the road (tyre deflection -> 1) and both masses stay still.
    let hi = p.frequency_response(4000.0, 200.0);
    let still = |accel_per_m: f64| accel_per_m / (TAU * 200.0).powi(2);
    assert!((hi.tyre_deflection - 1.0).abs() < 0.01 && hi.lambda < 0.01, "{hi:?}");
    assert!(still(hi.sprung_accel_per_m) < 1e-4 && still(hi.unsprung_accel_per_m) < 0.01, "{hi:?}");
}

/// The Table 17 car's two natural frequencies are the roots of det(K - w^2 M), and started on either
/// mode shape the undamped car oscillates at that frequency and stays on that shape.
#[test]
fn natural_frequencies_are_the_undamped_eigenvalues() {
    let p = QuarterCarConfig::preset("quarter-car-table17").unwrap();
    assert_eq!(p, QuarterCarConfig::default());
    let (f1, f2) = p.natural_freqs_hz();
    let (mb, mw, k1, k2) =
        (p.sprung_mass_kg, p.unsprung_mass_kg, p.suspension_stiffness_n_per_m, p.tyre_stiffness_n_per_m);
    let det = |w2: f64| (k1 - w2 * mb) * (k1 + k2 - w2 * mw) - k1 * k1;
    for f in [f1, f2] {
        let w2 = (TAU * f).powi(2);
        // Relative to the size of the determinant's terms.
        let scale = (k1 + k2) * k1 + w2 * w2 * mb * mw;
        assert!(det(w2).abs() < 1e-12 * scale, "det at {f} Hz = {}", det(w2));
    }
    eprintln!("Table 17 natural frequencies: body {f1:.5} Hz, wheel hop {f2:.5} Hz");
    assert!(f1 < (k1 / mb).sqrt() / TAU && f2 > ((k1 + k2) / mw).sqrt() / TAU, "{f1} {f2}");
    for f in [f1, f2] {
        let w = TAU * f;
        // Mode shape from the first row of (K - w^2 M) phi = 0, phi_b = 1.
        let phi_w = (k1 - w * w * mb) / k1;
        let a = 0.01;
        let cfg = QuarterCarSimConfig {
            initial_stroke_m: a * (1.0 - phi_w),
            initial_tyre_deflection_m: a * phi_w,
            ..linear_car(p.clone(), 0.0, Excitation::None)
        };
        let mut rig = QuarterCarRig::new(&cfg).unwrap();
        let mut worst = 0.0f64;
        run(&mut rig, 10_000, 0.0, |t| {
            let c = (w * t.t_s).cos();
            worst = worst.max((t.x_sprung - a * c).abs()).max((t.x_unsprung - a * phi_w * c).abs());
        });
        let scale = a * phi_w.abs().max(1.0);
        assert!(worst < 1e-6 * scale, "mode at {f} Hz: worst deviation {worst} m");
    }
}

/// Energy of the car from its truth (road at rest).
fn energy(p: &QuarterCarConfig, t: &QuarterCarTruth) -> f64 {
    0.5 * p.sprung_mass_kg * t.v_sprung.powi(2)
        + 0.5 * p.unsprung_mass_kg * t.v_unsprung.powi(2)
        + 0.5 * p.suspension_stiffness_n_per_m * t.stroke.powi(2)
        + 0.5 * p.tyre_stiffness_n_per_m * t.tyre_deflection.powi(2)
}

/// Undamped and unexcited, the car keeps its energy; RK4's drift at w h = 0.005 is tiny, Euler's or a
/// wrong coupling sign's is not.
#[test]
fn undamped_car_conserves_energy() {
    let p = QuarterCarConfig::default();
    let cfg = QuarterCarSimConfig {
        initial_stroke_m: 0.05,
        initial_tyre_deflection_m: -0.01,
        initial_tyre_deflection_velocity_mps: 0.3,
        ..linear_car(p.clone(), 0.0, Excitation::None)
    };
    let mut rig = QuarterCarRig::new(&cfg).unwrap();
    let e0 = energy(&p, &rig.truth());
    let mut worst = 0.0f64;
    run(&mut rig, 40_000, 0.4, |t| worst = worst.max((energy(&p, t) / e0 - 1.0).abs()));
    assert!(worst < 1e-7, "relative energy drift {worst}");
}

/// Free decay with each damper model: the energy lost equals the work the damper absorbed,
/// integral of F x_r' dt (trapezoid over the 2 kHz samples), and the ideal damper only ever absorbs
/// (the MR model's displacement-sign term and Bouc-Wen's accumulator spring and hysteresis can hand
/// energy back for a moment).
#[test]
fn free_decay_balances_energy_for_every_damper() {
    let p = QuarterCarConfig::default();
    for model in ["ideal", "mr", "bouc-wen"] {
        let mut damper = DamperConfig::from_name(model).unwrap();
        if let DamperConfig::Ideal(c) = &mut damper {
            c.zeta_max = p.damping_ratio(6000.0);
        }
        let cfg = QuarterCarSimConfig {
            damper,
            sensors: SensorsConfig::ideal(),
            excitation: Excitation::None,
            initial_stroke_m: 0.05,
            initial_tyre_deflection_m: 0.002,
            ..QuarterCarSimConfig::default()
        };
        let mut rig = QuarterCarRig::new(&cfg).unwrap();
        let first = rig.truth();
        let e0 = energy(&p, &first);
        let (mut work, mut prev) = (0.0, first.force * first.v_stroke);
        let dt = cfg.period_ns as f64 * 1e-9;
        let mut e_prev = e0;
        let mut rises = 0;
        run(&mut rig, 6000, 0.4, |t| {
            let pw = t.force * t.v_stroke;
            work += 0.5 * dt * (pw + prev);
            prev = pw;
            let e = energy(&p, t);
            if e > e_prev * (1.0 + 1e-12) {
                rises += 1;
            }
            e_prev = e;
        });
        // `run` saw the state before each write; take the last one in too.
        let last = rig.truth();
        let pw = last.force * last.v_stroke;
        work += 0.5 * dt * (pw + prev);
        let lost = e0 - energy(&p, &last);
        eprintln!("{model}: E0 {e0:.3} J, lost {lost:.6} J, damper work {work:.6} J");
        assert!(lost > 0.0, "{model}: no energy lost");
        assert!((lost - work).abs() < 2e-3 * lost + 1e-6 * e0, "{model}: lost {lost} J vs work {work} J");
        if model == "ideal" {
            assert_eq!(rises, 0, "{model}: energy rose {rises} times");
        }
    }
}

/// The damper between the masses keeps the ideal damper's lag: zeta reaches 90 % of a step at
/// `response_time_s`.
#[test]
fn ideal_lag_reaches_90_percent_at_response_time() {
    let mut cfg = linear_car(QuarterCarConfig::default(), 12_000.0, Excitation::None);
    cfg.damper.set_response_time(10e-3).unwrap();
    let zeta_max = cfg.plant.damping_ratio(12_000.0);
    let mut rig = QuarterCarRig::new(&cfg).unwrap();
    run(&mut rig, 20, 0.4, |_| {});
    assert!((rig.truth().zeta / zeta_max - 0.9).abs() < 1e-9, "zeta {} of {zeta_max}", rig.truth().zeta);
}

/// What a sample carries: the road's acceleration as a_base, the unsprung mass's as a_unsprung, the
/// sprung as a_mass, the stroke as x_rel; and the truth's absolute velocities are the derivatives of its absolute displacements and
/// integrate to its accelerations (central differences at 2 kHz).
#[test]
fn samples_and_truth_are_consistent() {
    let cfg = linear_car(QuarterCarConfig::default(), 8000.0, road_sine(0.05, 3.0));
    let mut rig = QuarterCarRig::new(&cfg).unwrap();
    let mut hist: Vec<QuarterCarTruth> = Vec::new();
    for _ in 0..6000 {
        let s = rig.read().unwrap();
        let t = rig.truth();
        assert_eq!(s.a_base.value, t.a_road);
        assert_eq!(s.a_unsprung.value, t.a_unsprung);
        assert_eq!(s.a_mass.value, t.a_sprung);
        assert_eq!(s.x_rel.value, t.stroke);
        assert!((t.x_sprung - t.x_unsprung - t.stroke).abs() < 1e-15);
        assert!((t.x_unsprung - t.y - t.tyre_deflection).abs() < 1e-15);
        hist.push(t);
        rig.write(&Command { current: 0.4, shaker: None }).unwrap();
    }
    let dt = cfg.period_ns as f64 * 1e-9;
    let mut worst = 0.0f64;
    for w in hist.windows(3) {
        let d = |f: fn(&QuarterCarTruth) -> f64| (f(&w[2]) - f(&w[0])) / (2.0 * dt);
        let checks = [
            (d(|t| t.x_sprung), w[1].v_sprung, 0.1),
            (d(|t| t.x_unsprung), w[1].v_unsprung, 0.1),
            (d(|t| t.v_sprung), w[1].a_sprung, 10.0),
            (d(|t| t.v_unsprung), w[1].a_unsprung, 10.0),
        ];
        for (num, exact, scale) in checks {
            worst = worst.max((num - exact).abs() / scale);
        }
    }
    // Central differences at 3 Hz and wheel-hop content: error ~ (w dt)^2 / 6 of the amplitude.
    assert!(worst < 1e-3, "worst scaled derivative mismatch {worst}");
}

/// Same config and seed, same bits: realistic sensors, each damper model, a switching command.
#[test]
fn runs_are_bit_identical() {
    for model in ["ideal", "mr", "bouc-wen"] {
        let cfg = QuarterCarSimConfig {
            damper: DamperConfig::from_name(model).unwrap(),
            sensors: SensorsConfig::realistic(),
            excitation: Excitation::LinearSweep {
                amplitude_m: 0.01,
                f_start_hz: 0.5,
                f_end_hz: 12.0,
                duration_s: 2.0,
                ramp_s: 0.2,
            },
            seed: 7,
            ..QuarterCarSimConfig::default()
        };
        let trace = |cfg: &QuarterCarSimConfig| {
            let mut rig = QuarterCarRig::new(cfg).unwrap();
            let mut out = Vec::new();
            for k in 0..5000u64 {
                let s = rig.read().unwrap();
                let t = rig.truth();
                out.extend(
                    [
                        s.a_base.value,
                        s.a_unsprung.value,
                        s.a_mass.value,
                        s.x_rel.value,
                        t.a_sprung,
                        t.v_unsprung,
                        t.force,
                    ]
                    .map(f64::to_bits),
                );
                let current = if (k / 37) % 2 == 0 { 0.4 } else { 0.05 };
                rig.write(&Command { current, shaker: None }).unwrap();
            }
            out
        };
        let (a, b) = (trace(&cfg), trace(&cfg));
        assert_eq!(a, b, "{model}: runs differ");
        let other = trace(&QuarterCarSimConfig { seed: 8, ..cfg.clone() });
        assert_ne!(a, other, "{model}: the seed changes nothing (are the sensors realistic?)");
    }
}

/// `read` and `write` never allocate, for every damper, both sensor chains and the excitation kinds.
#[test]
fn stepping_does_not_allocate() {
    let excitations = [
        Excitation::Sine { amplitude_m: 0.01, freq_hz: 2.0 },
        Excitation::SteppedSine { amplitude_m: 0.01, freqs_hz: vec![1.0, 4.0, 9.0], dwell_s: 0.3, ramp_s: 0.1 },
        Excitation::LinearSweep { amplitude_m: 0.01, f_start_hz: 0.5, f_end_hz: 10.0, duration_s: 1.0, ramp_s: 0.0 },
        Excitation::None,
    ];
    for model in ["ideal", "mr", "bouc-wen"] {
        for sensors in [SensorsConfig::ideal(), SensorsConfig::realistic()] {
            for exc in &excitations {
                let mut damper = DamperConfig::from_name(model).unwrap();
                if model == "ideal" {
                    damper.set_response_time(5e-3).unwrap();
                }
                let cfg = QuarterCarSimConfig {
                    damper,
                    sensors: sensors.clone(),
                    excitation: exc.clone(),
                    ..QuarterCarSimConfig::default()
                };
                let mut rig = QuarterCarRig::new(&cfg).unwrap();
                let before = allocs();
                for k in 0..3000u64 {
                    rig.read().unwrap();
                    let _ = rig.truth();
                    let current = [0.4, 0.0, f64::NAN, 0.2][(k / 50 % 4) as usize];
                    rig.write(&Command { current, shaker: None }).unwrap();
                }
                assert_eq!(allocs(), before, "{model} {exc:?} allocated");
                assert!(rig.truth().a_sprung.is_finite());
            }
        }
    }
}

/// TOML: the preset with an override, unknown keys refused, bad values named.
#[test]
fn config_parses_and_names_bad_fields() {
    let cfg: QuarterCarSimConfig = toml::from_str(
        r#"
        period_ns = 500000
        [plant]
        preset = "quarter-car-table17"
        tyre_damping_n_s_per_m = 300.0
        [damper]
        model = "ideal"
        zeta_max = 0.5
        [excitation]
        kind = "sine"
        amplitude_m = 0.1
        freq_hz = 2.0
        "#,
    )
    .unwrap();
    assert_eq!(cfg.plant.sprung_mass_kg, 2000.0);
    assert_eq!(cfg.plant.tyre_damping_n_s_per_m, 300.0);
    cfg.validate().unwrap();

    let e = toml::from_str::<QuarterCarSimConfig>("[plant]\nmass_kg = 3.0\n").unwrap_err().to_string();
    assert!(e.contains("mass_kg"), "{e}");
    let e = toml::from_str::<QuarterCarSimConfig>("[plant]\npreset = \"test-bed\"\n").unwrap_err().to_string();
    assert!(e.contains("quarter-car-table17"), "{e}");
    let e = toml::from_str::<QuarterCarSimConfig>("initial_x_rel_m = 0.1\n").unwrap_err().to_string();
    assert!(e.contains("initial_x_rel_m"), "{e}");

    let d = QuarterCarSimConfig::default();
    let bad = [
        (
            QuarterCarSimConfig {
                plant: QuarterCarConfig { tyre_stiffness_n_per_m: -1.0, ..QuarterCarConfig::default() },
                ..d.clone()
            },
            "plant.tyre_stiffness_n_per_m",
        ),
        (
            QuarterCarSimConfig {
                plant: QuarterCarConfig { tyre_damping_n_s_per_m: f64::NAN, ..QuarterCarConfig::default() },
                ..d.clone()
            },
            "plant.tyre_damping_n_s_per_m",
        ),
        (QuarterCarSimConfig { physics_step_ns: 30_000, ..d.clone() }, "physics_step_ns"),
        (
            QuarterCarSimConfig { excitation: Excitation::Sine { amplitude_m: 0.1, freq_hz: 0.0 }, ..d.clone() },
            "excitation.freq_hz",
        ),
        (QuarterCarSimConfig { initial_tyre_deflection_m: f64::INFINITY, ..d.clone() }, "initial_tyre_deflection_m"),
    ];
    for (cfg, key) in bad {
        let e = QuarterCarRig::new(&cfg).expect_err(key).to_string();
        assert!(e.contains(key), "{e} should name {key}");
    }
}

/// A prepared road swapped in mid-run: the springs and both masses' speeds are kept, the new road's
/// clock starts at the swap and the car then runs on it.
#[test]
fn swapping_the_road_keeps_the_car_and_restarts_the_clock() {
    let cfg = linear_car(QuarterCarConfig::default(), 8000.0, road_sine(0.05, 3.0));
    let mut rig = QuarterCarRig::new(&cfg).unwrap();
    for _ in 0..1001 {
        rig.read().unwrap();
        rig.write(&Command { current: 0.4, shaker: None }).unwrap();
    }
    let before = rig.truth();
    let road = Excitation::Sine { amplitude_m: 0.02, freq_hz: 5.0 };
    let mut p = rig.prepare_excitation(road).unwrap();
    rig.swap_excitation(&mut p);
    assert_eq!(p.excitation(), &road_sine(0.05, 3.0), "the old road comes back in the prepared slot");
    let after = rig.truth();
    assert_eq!(
        (after.stroke, after.v_stroke, after.tyre_deflection),
        (before.stroke, before.v_stroke, before.tyre_deflection)
    );
    assert_eq!((after.v_unsprung, after.v_sprung), (before.v_unsprung, before.v_sprung), "no mass changes speed");
    assert!(
        after.y.abs() < 1e-15 && (after.v_road - 0.02 * TAU * 5.0).abs() < 1e-12,
        "the new sine starts at its t = 0"
    );
    assert_eq!(rig.excitation_time_s(), 0.0);
    assert!(rig.prepare_excitation(Excitation::Sine { amplitude_m: -1.0, freq_hz: 5.0 }).is_err());
    for _ in 0..150 {
        rig.read().unwrap();
        rig.write(&Command { current: 0.4, shaker: None }).unwrap();
    }
    let t = rig.truth();
    let want_y = 0.02 * (TAU * 5.0 * 0.075).sin();
    assert!((t.y - want_y).abs() < 1e-12, "y {} after 75 ms on the new road, want {want_y}", t.y);
}

//! Damper dynamics: the ideal damper's lag, the MR driver + field lag, the Bouc-Wen loop.

use hal::{Command, Rig};

use super::{ideal_bed, run};
use crate::{
    BoucWenConfig, DamperConfig, Excitation, IdealDamperConfig, MrDamperConfig, SensorsConfig, SimConfig, SimRig,
};

/// A current step makes zeta reach 90 % of its command exactly at `response_time_s` (a sample
/// instant here) and not one sub-step earlier.
#[test]
fn ideal_lag_reaches_90_percent_at_response_time() {
    for t90 in [1e-3, 10e-3, 20e-3] {
        let cfg = SimConfig {
            damper: DamperConfig::Ideal(IdealDamperConfig { response_time_s: t90, ..IdealDamperConfig::default() }),
            ..ideal_bed(0.8, Excitation::None)
        };
        let mut rig = SimRig::new(&cfg).unwrap();
        let mut zeta = Vec::new();
        run(&mut rig, 100, 0.4, |t| zeta.push(t.zeta));
        let k90 = (t90 / 5e-4).round() as usize;
        // The lag is integrated exactly per sub-step, so the crossing is at t90 to rounding: a sub-step
        // of error would show as 0.8 ln(10) / t90 * 0.1 * 50 us = 1e-3 (at 10 ms) here.
        assert!((zeta[k90] / 0.8 - 0.9).abs() < 1e-12, "t90 {t90}: zeta {} at the response time", zeta[k90]);
        assert!(zeta[k90 - 1] < 0.72 && zeta[k90 + 1] > 0.72);
        // The effective current is the current equivalent of the lagged zeta.
        let z = rig.truth().zeta;
        assert!((rig.effective_current() / 0.4 - z / 0.8).abs() < 1e-12);
    }
    // Without a lag the damping follows the command within the period it is written in.
    let mut rig = SimRig::new(&ideal_bed(0.8, Excitation::None)).unwrap();
    rig.write(&Command { current: 0.2, shaker: None }).unwrap();
    assert!((rig.truth().zeta - 0.4).abs() < 1e-15);
}

/// Time at which `y(k)` (sampled every `dt`) first reaches `level`, linearly interpolated.
fn crossing(y: &[f64], level: f64, dt: f64) -> f64 {
    let k = y.iter().position(|&v| v >= level).expect("never reached");
    let (a, b) = (y[k - 1], y[k]);
    ((k - 1) as f64 + (level - a) / (b - a)) * dt
}

/// Driver (2.3 ms) then field (4.3 ms): 90 % of a 0 -> 0.4 A step at 13 ms.
#[test]
fn mr_driver_and_field_reach_90_percent_at_13_ms() {
    let cfg = SimConfig { excitation: Excitation::None, sensors: SensorsConfig::ideal(), ..SimConfig::default() };
    let mut rig = SimRig::new(&cfg).unwrap();
    let (mut eff, mut drv) = (Vec::new(), Vec::new());
    for _ in 0..200 {
        rig.read().unwrap();
        eff.push(rig.effective_current());
        drv.push(rig.truth().current);
        rig.write(&Command { current: 0.4, shaker: None }).unwrap();
    }
    let t90 = crossing(&eff, 0.36, 5e-4);
    assert!((11e-3..=15e-3).contains(&t90), "driver + field 90 % at {t90} s");
    assert!((t90 - 13.0e-3).abs() < 0.1e-3, "{t90}");
    // The driver alone is the electrical 2.3 ms lag (90 % at 5.3 ms), clamped at i_max.
    let t90d = crossing(&drv, 0.36, 5e-4);
    assert!((t90d - 2.3e-3 * std::f64::consts::LN_10).abs() < 0.1e-3, "driver 90 % at {t90d}");
    rig.write(&Command { current: 5.0, shaker: None }).unwrap();
    for _ in 0..200 {
        rig.write(&Command { current: 5.0, shaker: None }).unwrap();
    }
    assert!(rig.truth().current <= 0.4 + 1e-15 && rig.effective_current() <= 0.4 + 1e-15);
}

/// The MR force follows its formula at the truth state.
#[test]
fn mr_force_matches_formula() {
    let cfg = SimConfig { sensors: SensorsConfig::ideal(), ..SimConfig::default() };
    let DamperConfig::Mr(m) = cfg.damper.clone() else { unreachable!() };
    let mut rig = SimRig::new(&cfg).unwrap();
    run(&mut rig, 3000, 0.3, |_| {});
    let t = rig.truth();
    let i = rig.effective_current();
    let sgn = if t.x_rel > 0.0 { 1.0 } else { -1.0 };
    let f = (m.c0 + m.c1 * i) * t.v_rel + (m.f0 + m.f1 * i) * (m.v_gain * t.v_rel + m.x_sign_term * sgn).tanh();
    assert!((t.force - f).abs() < 1e-12, "{} vs {f}", t.force);
    assert!(t.zeta.is_nan());
}

/// `steady_force` is the force the running model gives once its lags settled: the MR model's with
/// the displacement-sign term averaged, the ideal damper's c v exactly; none for bouc-wen.
#[test]
fn steady_force_is_the_settled_model_force() {
    let cfg = SimConfig { sensors: SensorsConfig::ideal(), ..SimConfig::default() };
    let DamperConfig::Mr(m) = cfg.damper.clone() else { unreachable!() };
    let mut rig = SimRig::new(&cfg).unwrap();
    run(&mut rig, 3000, 0.3, |_| {});
    let (t, i) = (rig.truth(), rig.effective_current());
    assert!((i - 0.3).abs() < 1e-9, "settled at {i}");
    let f =
        |sgn: f64| (m.c0 + m.c1 * i) * t.v_rel + (m.f0 + m.f1 * i) * (m.v_gain * t.v_rel + m.x_sign_term * sgn).tanh();
    let sgn = if t.x_rel > 0.0 { 1.0 } else { -1.0 };
    assert!((t.force - f(sgn)).abs() < 1e-12);
    let steady = cfg.damper.steady_force(t.v_rel, 0.3, 1.0).unwrap();
    assert!((steady - 0.5 * (f(1.0) + f(-1.0))).abs() < 1e-6, "{steady}");
    // Clamped to the driver's range; odd in velocity.
    assert_eq!(cfg.damper.steady_force(0.1, 9.0, 1.0), cfg.damper.steady_force(0.1, cfg.damper.i_max(), 1.0));
    assert_eq!(cfg.damper.steady_force(-0.1, 0.2, 1.0).unwrap(), -cfg.damper.steady_force(0.1, 0.2, 1.0).unwrap());

    let bed = ideal_bed(0.8, Excitation::Sine { amplitude_m: 2e-3, freq_hz: 8.0 });
    let mut rig = SimRig::new(&bed).unwrap();
    run(&mut rig, 500, 0.1, |_| {});
    let t = rig.truth();
    let p = &bed.plant;
    let c_crit = 2.0 * (p.stiffness_n_per_m * p.mass_kg).sqrt();
    let steady = bed.damper.steady_force(t.v_rel, 0.1, c_crit).unwrap();
    assert!((t.force - steady).abs() < 1e-9 * steady.abs().max(1.0), "{} vs {steady}", t.force);
    assert_eq!(DamperConfig::BoucWen(BoucWenConfig::default()).steady_force(0.1, 0.2, 1.0), None);
}

/// Under a sine the Bouc-Wen force is bounded, dissipates energy and is hysteretic in the
/// force-velocity plane (a viscous damper's F-v loop has no area).
#[test]
fn bouc_wen_loop_is_bounded_and_hysteretic() {
    for (scale, amp, freq) in [(0.02, 5e-3, 4.0), (1.0, 10e-3, 10.0)] {
        let cfg = SimConfig {
            damper: DamperConfig::BoucWen(BoucWenConfig { force_scale: scale, ..BoucWenConfig::default() }),
            sensors: SensorsConfig::ideal(),
            excitation: Excitation::Sine { amplitude_m: amp, freq_hz: freq },
            ..SimConfig::default()
        };
        let mut rig = SimRig::new(&cfg).unwrap();
        run(&mut rig, 4000, 0.2, |t| assert!(t.force.is_finite() && t.x_rel.is_finite()));
        let mut pts = Vec::new();
        let cycle = (2000.0 / freq).round() as u64; // one excitation period in samples
        run(&mut rig, 2 * cycle, 0.2, |t| pts.push((t.x_rel, t.v_rel, t.force)));
        let fmax = pts.iter().map(|p| p.2.abs()).fold(0.0, f64::max);
        let vmax = pts.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
        let xmax = pts.iter().map(|p| p.0.abs()).fold(0.0, f64::max);
        // Bounded: below the published damper's force at this velocity and full field, scaled.
        assert!(fmax < scale * 2500.0, "scale {scale}: |F| up to {fmax}");
        assert!(fmax > scale * 20.0, "scale {scale}: no force ({fmax})");
        // Work per cycle (loop area in F-x) is positive: it dissipates.
        let work: f64 = pts.windows(2).map(|w| 0.5 * (w[0].2 + w[1].2) * (w[1].0 - w[0].0)).sum();
        assert!(work > 0.1 * fmax * xmax, "scale {scale}: work {work}");
        // Hysteresis: the F-v loop encloses area.
        let fv: f64 = pts.windows(2).map(|w| 0.5 * (w[0].2 + w[1].2) * (w[1].1 - w[0].1)).sum();
        assert!(fv.abs() > 0.05 * fmax * vmax, "scale {scale}: F-v loop area {fv} vs {}", fmax * vmax);
        // Periodic: the second cycle repeats the first.
        let c = cycle as usize;
        for k in 0..c {
            assert!((pts[k].2 - pts[k + c].2).abs() < 0.02 * fmax, "scale {scale}: not periodic at {k}");
        }
    }
}

/// `set_response_time` solves the field lag so driver + field hit the requested 90 % time.
#[test]
fn mr_response_time_setter() {
    let mut d = DamperConfig::Mr(MrDamperConfig::default());
    d.set_response_time(16e-3).unwrap();
    let cfg =
        SimConfig { damper: d, excitation: Excitation::None, sensors: SensorsConfig::ideal(), ..SimConfig::default() };
    let mut rig = SimRig::new(&cfg).unwrap();
    let mut eff = Vec::new();
    for _ in 0..200 {
        eff.push(rig.effective_current());
        rig.write(&Command { current: 0.4, shaker: None }).unwrap();
    }
    assert!((crossing(&eff, 0.36, 5e-4) - 16e-3).abs() < 0.05e-3);
    let mut d = DamperConfig::from_name("mr").unwrap();
    assert!(d.set_response_time(3e-3).unwrap_err().to_string().contains("response_time_s"));
    assert!(d.set_zeta_max(0.5).is_err());
    let mut i = DamperConfig::from_name("ideal").unwrap();
    i.set_zeta_max(0.3).unwrap();
    i.set_response_time(5e-3).unwrap();
    i.set_i_max(1.0);
    assert_eq!(i, DamperConfig::Ideal(IdealDamperConfig { zeta_max: 0.3, i_max: 1.0, response_time_s: 5e-3 }));
    assert_eq!(i.model_name(), "ideal");
    assert!(DamperConfig::from_name("magic").unwrap_err().to_string().contains("damper.model"));
}

//! The damper maps against the MR model they were built from (tests/support/mr_model.rs).

#[path = "support/mr_model.rs"]
mod mr_model;

use controllers::damper_map::TrainConfig;
use controllers::{DamperMap, DamperMapConfig, DamperMapKind, Inverse, Saturation};

fn table() -> DamperMap {
    DamperMap::new(&DamperMapConfig::fit(DamperMapKind::Table, &mr_model::grid(), &TrainConfig::default()).unwrap())
        .unwrap()
}

/// Index of the cell of `axis` holding `x` (clamped).
fn cell(axis: &[f64], x: f64) -> usize {
    axis.partition_point(|&a| a <= x).clamp(1, axis.len() - 1) - 1
}

/// Max of t (1 - t^2) for t in [t0, t1] (0 <= t0 <= t1 <= 1): it rises to 1/sqrt(3), then falls.
fn max_g(t0: f64, t1: f64) -> f64 {
    let g = |t: f64| t * (1.0 - t * t);
    let peak = 1.0 / 3f64.sqrt();
    if t0 <= peak && peak <= t1 {
        g(peak)
    } else {
        g(t0).max(g(t1))
    }
}

#[test]
fn table_inverse_recovers_the_current_within_the_interpolation_bound() {
    // The bound. The table's forward map F_t is the bilinear interpolant of the model F, so in the cell
    // holding (v, I*) |F_t - F| <= E = h_v^2/8 max|F_vv| + h_I^2/8 max|F_II| (tensor-product linear
    // interpolation; the maxima over the cell are exact: F_vv = -2 Fy(I) 150^2 g(tanh 150 v) and
    // F_II = -2 (40 / 0.5) g(tanh(I / 0.5)) tanh(150 v), g(t) = t (1 - t^2), g's one peak at 1/sqrt 3).
    // The inverse returns I^ with F_t(v, I^) = f = F(v, I*) (or the range end when f is beyond F_t's
    // band, which only shortens the distance), so S |I^ - I*| <= |F_t(v, I*) - f| <= E, S the smallest
    // slope dF_t/dI at v over the current segments: |I^ - I*| <= E / S.
    let m = table();
    let g = mr_model::grid();
    let (va, ca) = (&g.velocities_mps, &g.currents_a);
    let fy_max = mr_model::yield_force(mr_model::I_MAX);
    let (mut worst_ratio, mut worst_err_5, mut worst_bound_5, mut checked) = (0.0f64, 0.0f64, 0.0f64, 0);
    for (v, i_true) in mr_model::held_out(99, 20_000) {
        if v == 0.0 {
            continue;
        }
        let j = cell(va, v);
        let k = cell(ca, i_true);
        let (a0, a1) = (va[j].abs().min(va[j + 1].abs()), va[j].abs().max(va[j + 1].abs()));
        let (hv, hi) = (va[j + 1] - va[j], ca[k + 1] - ca[k]);
        let fvv = 2.0 * fy_max * 150.0 * 150.0 * max_g((150.0 * a0).tanh(), (150.0 * a1).tanh());
        let fii = 2.0 * 80.0 * max_g((ca[k] / 0.5).tanh(), (ca[k + 1] / 0.5).tanh()) * (150.0 * a1).tanh();
        let e = hv * hv / 8.0 * fvv + hi * hi / 8.0 * fii;
        let s = (0..ca.len() - 1)
            .map(|q| (m.force(v, ca[q + 1]) - m.force(v, ca[q])) * v.signum() / (ca[q + 1] - ca[q]))
            .fold(f64::INFINITY, f64::min);
        assert!(s > 0.0, "the table is strictly monotone in current at {v}");
        let bound = e / s;
        let got = m.current(v, mr_model::force(v, i_true));
        let err = (got.current_a - i_true).abs();
        assert!(err <= bound * (1.0 + 1e-9) + 1e-12, "v {v} I* {i_true}: error {err} > bound {bound} ({got:?})");
        worst_ratio = worst_ratio.max(err / bound);
        if v.abs() >= 5e-3 {
            worst_err_5 = worst_err_5.max(err);
            worst_bound_5 = worst_bound_5.max(bound);
        }
        checked += 1;
    }
    println!(
        "{checked} points: |v| >= 5 mm/s: error <= {:.2} mA, bound <= {:.2} mA; worst error / bound {:.2}",
        1e3 * worst_err_5,
        1e3 * worst_bound_5,
        worst_ratio
    );
    assert!(checked > 19_000);
    // The bound is not vacuous: over the useful range it is a few mA of the 400 mA span.
    assert!(worst_bound_5 < 0.01, "{worst_bound_5}");
}

#[test]
fn unreachable_forces_saturate_at_the_range_ends() {
    let m = table();
    for (v, _) in mr_model::held_out(7, 2000) {
        if v.abs() < 1e-3 {
            continue;
        }
        let (f_lo, f_hi) = (mr_model::force(v, 0.0), mr_model::force(v, mr_model::I_MAX));
        // Beyond the most the damper gives (10 % past the model's force at I_max).
        assert_eq!(m.current(v, 1.1 * f_hi), Inverse { current_a: mr_model::I_MAX, saturation: Saturation::High });
        // Less than the passive force, and a force with the motion (a damper cannot push).
        assert_eq!(m.current(v, 0.9 * f_lo), Inverse { current_a: 0.0, saturation: Saturation::Low });
        assert_eq!(m.current(v, -f_lo), Inverse { current_a: 0.0, saturation: Saturation::Low });
        // Well inside the band: not flagged.
        assert_eq!(m.current(v, 0.5 * (f_lo + f_hi)).saturation, Saturation::None);
    }
    for (v, f) in [(f64::NAN, 10.0), (0.1, f64::NAN), (f64::INFINITY, f64::INFINITY), (-1e300, 1e300)] {
        let inv = m.current(v, f);
        assert!((0.0..=mr_model::I_MAX).contains(&inv.current_a), "{v} {f}: {inv:?}");
    }
}

#[test]
fn mlp_generalises_within_its_validation_error_and_the_table_beats_it() {
    // A shorter training than the default (150 LM iterations instead of 400) keeps the test quick; the
    // figures of docs/damper-maps.md come from the example at the default.
    let train = TrainConfig { iterations: 150, ..Default::default() };
    let grid = mr_model::grid();
    let mlp = DamperMap::new(&DamperMapConfig::fit(DamperMapKind::Mlp, &grid, &train).unwrap()).unwrap();
    let tab = table();
    let errs = |m: &DamperMap, seed: u64| {
        let (mut f_sq, mut i_sq, mut i_max, mut n) = (0.0, 0.0, 0.0f64, 0.0);
        for (v, i) in mr_model::held_out(seed, 5000) {
            f_sq += (m.force(v, i) - mr_model::force(v, i)).powi(2);
            if v.abs() >= 5e-3 {
                let e = m.current(v, mr_model::force(v, i)).current_a - i;
                i_sq += e * e;
                i_max = i_max.max(e.abs());
            }
            n += 1.0;
        }
        ((f_sq / n).sqrt(), (i_sq / n).sqrt(), i_max)
    };
    let (val_f, val_i, val_max) = errs(&mlp, 1);
    let (test_f, test_i, test_max) = errs(&mlp, 2);
    println!("MLP validation: force rms {val_f:.4} N, current rms {val_i:.4} A max {val_max:.4} A");
    println!("MLP test:       force rms {test_f:.4} N, current rms {test_i:.4} A max {test_max:.4} A");
    // The bound measured on one held-out set holds on another, with 50 % margin.
    assert!(test_f <= 1.5 * val_f && test_i <= 1.5 * val_i && test_max <= 1.5 * val_max);
    let (tab_f, tab_i, _) = errs(&tab, 2);
    println!("table test:     force rms {tab_f:.4} N, current rms {tab_i:.4} A");
    assert!(tab_f < test_f && tab_i < test_i, "the default (table) is the more accurate map");
    for (v, f) in [(0.2, 1e6), (0.2, -1e6), (f64::NAN, f64::NAN)] {
        let inv = mlp.current(v, f);
        assert!((0.0..=mr_model::I_MAX).contains(&inv.current_a));
        assert_ne!(inv.saturation, Saturation::None, "{v} {f}");
    }
}

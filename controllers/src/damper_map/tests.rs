use super::*;
use crate::rng::SplitMix64;

/// An asymmetric toy damper (compression 1.5 times extension), on a small signed grid.
fn toy(v: f64, i: f64) -> f64 {
    let k = if v < 0.0 { 1.5 } else { 1.0 };
    k * ((10.0 + 20.0 * i) * v + (1.0 + 10.0 * i * i) * (50.0 * v).tanh())
}

fn grid() -> ForceGrid {
    let velocities_mps = vec![-0.4, -0.1, -0.03, -0.01, 0.0, 0.01, 0.03, 0.1, 0.4];
    let currents_a = vec![0.0, 0.1, 0.2, 0.4];
    let forces_n = currents_a.iter().map(|&i| velocities_mps.iter().map(|&v| toy(v, i)).collect()).collect();
    ForceGrid { currents_a, velocities_mps, forces_n }
}

#[test]
fn table_inverse_is_exact_on_its_own_forward_map() {
    let m = DamperMap::new(&DamperMapConfig::Table { grid: grid() }).unwrap();
    assert_eq!(m.kind(), DamperMapKind::Table);
    assert_eq!(m.current_range(), (0.0, 0.4));
    let mut rng = SplitMix64::new(9);
    for _ in 0..20_000 {
        let v = rng.range(-0.45, 0.45);
        let i = rng.range(0.0, 0.4);
        let f = m.force(v, i);
        let inv = m.current(v, f);
        // Exact up to rounding in the force the current gives, and the current itself (unique inverse).
        assert!((m.force(v, inv.current_a) - f).abs() < 1e-12 * f.abs().max(1.0), "v {v} i {i}");
        if v != 0.0 {
            assert!((inv.current_a - i).abs() < 1e-9, "v {v}: {} vs {i}", inv.current_a);
        }
        assert_eq!(inv.saturation, Saturation::None);
    }
    // On the grid the forward map is the data.
    let g = grid();
    for (ci, &i) in g.currents_a.iter().enumerate() {
        for (vj, &v) in g.velocities_mps.iter().enumerate() {
            assert_eq!(m.force(v, i), g.forces_n[ci][vj]);
        }
    }
}

#[test]
fn table_saturates_with_a_flag_and_never_nans() {
    let m = DamperMap::new(&DamperMapConfig::Table { grid: grid() }).unwrap();
    for v in [-0.3, -0.02, 0.005, 0.2, 5.0, -5.0] {
        let (lo, hi) = (m.force(v, 0.0), m.force(v, 0.4));
        let s = v.signum();
        assert_eq!(m.current(v, hi + s * 1.0), Inverse { current_a: 0.4, saturation: Saturation::High });
        assert_eq!(m.current(v, 0.5 * lo), Inverse { current_a: 0.0, saturation: Saturation::Low });
        assert_eq!(m.current(v, -s * 3.0), Inverse { current_a: 0.0, saturation: Saturation::Low }, "pushing");
        assert_eq!(m.current(v, lo), Inverse { current_a: 0.0, saturation: Saturation::None }, "the end is reachable");
        assert_eq!(m.current(v, hi), Inverse { current_a: 0.4, saturation: Saturation::None });
    }
    assert_eq!(m.current(0.1, f64::NAN).saturation, Saturation::Low);
    assert_eq!(m.current(0.0, 1.0).saturation, Saturation::High, "no force at standstill");
    assert_eq!(m.current(0.0, 0.0), Inverse { current_a: 0.0, saturation: Saturation::None });
    let mut rng = SplitMix64::new(5);
    let odd = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, -f64::MAX, 0.0, -0.0, 1e-310];
    for _ in 0..5000 {
        let mut pick = || if rng.unit() < 0.3 { odd[(rng.next_u64() % 8) as usize] } else { rng.normal() * 10.0 };
        let (v, f, i) = (pick(), pick(), pick());
        let inv = m.current(v, f);
        assert!((0.0..=0.4).contains(&inv.current_a), "{v} {f}: {inv:?}");
        assert!(m.force(v, i).is_finite(), "{v} {i}");
    }
}

#[test]
fn mlp_map_clamps_and_saturates() {
    // A tiny training run: the behaviour at the edges does not depend on the fit's quality.
    let cfg = DamperMapConfig::fit(DamperMapKind::Mlp, &grid(), &TrainConfig { iterations: 30, ..Default::default() })
        .unwrap();
    assert_eq!(cfg.kind(), DamperMapKind::Mlp);
    let m = DamperMap::new(&cfg).unwrap();
    assert_eq!(m.current_range(), (0.0, 0.4));
    let mut rng = SplitMix64::new(6);
    let odd = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, -f64::MAX, 0.0];
    for _ in 0..5000 {
        let mut pick = || if rng.unit() < 0.3 { odd[(rng.next_u64() % 6) as usize] } else { rng.normal() * 10.0 };
        let (v, f, i) = (pick(), pick(), pick());
        let inv = m.current(v, f);
        assert!((0.0..=0.4).contains(&inv.current_a), "{v} {f}: {inv:?}");
        assert!(m.force(v, i).is_finite());
        // The flag agrees with the forward network's band.
        let (lo, hi) = (m.force(v, 0.0), m.force(v, 0.4));
        let (a, b) = (lo.min(hi), lo.max(hi));
        if f.is_finite() && f > b.max(a) && hi >= lo {
            assert_eq!(inv, Inverse { current_a: 0.4, saturation: Saturation::High });
        }
        if f.is_finite() && f < a && hi >= lo {
            assert_eq!(inv, Inverse { current_a: 0.0, saturation: Saturation::Low });
        }
    }
    assert_eq!(m.current(0.2, f64::NAN).saturation, Saturation::Low);
}

#[test]
fn grid_errors_are_named() {
    let bad = |edit: &dyn Fn(&mut ForceGrid)| {
        let mut g = grid();
        edit(&mut g);
        DamperMap::new(&DamperMapConfig::Table { grid: g }).unwrap_err().param
    };
    assert_eq!(bad(&|g| g.currents_a.swap(1, 2)), "damper_map.grid.currents_a[2]");
    assert_eq!(bad(&|g| g.currents_a[0] = -0.1), "damper_map.grid.currents_a[0]");
    assert_eq!(bad(&|g| g.velocities_mps[3] = g.velocities_mps[2]), "damper_map.grid.velocities_mps[3]");
    assert_eq!(bad(&|g| g.velocities_mps[0] = f64::NAN), "damper_map.grid.velocities_mps[0]");
    assert_eq!(bad(&|g| g.forces_n[2][7] = g.forces_n[1][7]), "damper_map.grid.forces_n[2][7]");
    assert_eq!(bad(&|g| g.forces_n[3][1] = g.forces_n[2][1] + 0.1), "damper_map.grid.forces_n[3][1]");
    assert_eq!(bad(&|g| g.forces_n[1][0] = f64::INFINITY), "damper_map.grid.forces_n[1][0]");
    assert_eq!(bad(&|g| g.forces_n[1].pop().map(drop).unwrap_or(())), "damper_map.grid.forces_n[1]");
    assert_eq!(bad(&|g| g.forces_n.truncate(2)), "damper_map.grid.forces_n");
    // Any finite values at zero velocity.
    let mut g = grid();
    g.forces_n[2][4] = -1.0;
    assert!(g.validate().is_ok());

    let text = toml::to_string(&DamperMapConfig::Table { grid: grid() }).unwrap();
    let back: DamperMapConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, DamperMapConfig::Table { grid: grid() });
    assert!(toml::from_str::<DamperMapConfig>(&text.replace("kind = \"table\"", "kind = \"tabel\"")).is_err());
    assert_eq!(DamperMapKind::default(), DamperMapKind::Table);
}

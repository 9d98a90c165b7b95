//! A passive simulated sweep equals the closed forms (reference.md section 2) within 0.5 % at every point.

mod common;
use common::*;
use controllers::averaging::passive_closed_form;
use rig_daemon::cycle::SignSource;

#[test]
fn passive_sweep_matches_closed_forms() {
    let r: Vec<f64> = (0..=18).map(|i| 0.3 + 0.25 * i as f64).collect();
    for zeta in [0.2, 0.8] {
        let cfg = r_sweep(ideal_bed(zeta, 0.0), SignSource::Truth, vec![PASSIVE], &r, 3.0, 2.0);
        let res = run(&cfg);
        let mut worst: f64 = 0.0;
        for p in &res.laws[0].points {
            let (eta, lambda) = passive_closed_form(zeta, p.r);
            let (de, dl) = ((p.eta - eta).abs() / eta, (p.lambda - lambda).abs() / lambda);
            worst = worst.max(de).max(dl);
            assert!(de < 0.005, "zeta {zeta} r {:.3}: eta {} vs closed form {eta} ({:.3} %)", p.r, p.eta, de * 100.0);
            assert!(
                dl < 0.005,
                "zeta {zeta} r {:.3}: lambda {} vs closed form {lambda} ({:.3} %)",
                p.r,
                p.lambda,
                dl * 100.0
            );
            assert!(!p.nonsync_flag, "passive response must be periodic at r {}", p.r);
        }
        println!("zeta {zeta}: worst deviation from the closed forms {:.3} % over {} points", worst * 100.0, r.len());
    }
}

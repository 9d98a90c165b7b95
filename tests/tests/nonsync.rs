//! A steady state is not always periodic. On the ideal damper with high-pass signs, R-S above r = 3 is
//! expected to carry a sustained non-synchronous oscillation (flagged); the MR test bed above resonance
//! (7 to 15 Hz) stays periodic (not flagged). Nothing is tuned to make this agree: see docs/science.md.

mod common;
use common::*;
use rig_daemon::cycle::SignSource;
use rig_daemon::sweep::Axis;

#[test]
fn ideal_damper_high_pass_signs_flagged_above_r_3() {
    let cfg = r_sweep(ideal_bed(0.8, 0.0), SignSource::Estimator, vec![RS], &[3.25, 3.75, 4.5], 8.0, 8.0);
    let res = run(&cfg);
    print_law(&res.laws[0]);
    for p in &res.laws[0].points {
        assert!(p.nonsync_flag, "r {}: non-synchronous part {:.3} Y, expected > 0.1", p.r, p.nonsync);
    }
}

#[test]
fn mr_bed_above_resonance_is_periodic() {
    let mut cfg = r_sweep(
        mr_bed(),
        SignSource::Estimator,
        vec![RS, controllers::LawKind::Nrs { beta: 0.0, gamma: 0.7 }],
        &[],
        4.0,
        4.0,
    );
    cfg.axis = Axis::Hz;
    cfg.points = vec![7.0, 9.0, 11.0, 13.0, 15.0];
    let res = run(&cfg);
    for l in &res.laws {
        print_law(l);
        for p in &l.points {
            assert!(!p.nonsync_flag, "{} at {} Hz: non-synchronous part {:.3} Y", l.law, p.freq_hz, p.nonsync);
        }
    }
}

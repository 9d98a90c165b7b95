//! The dynamic fixed point (thesis 4.1, reference.md section 3): R-S on true signs with beta = 0 drifts
//! to a mean offset growing with r above r of about 1.7; with the high-pass sign estimator the mean
//! offset averaged over at least 8 s stays under 0.25 Y over the same range.

mod common;
use common::*;
use rig_daemon::cycle::SignSource;

const R: [f64; 5] = [2.0, 2.5, 3.0, 3.5, 4.0];

#[test]
fn true_signs_drift_to_an_offset_growing_with_r() {
    let res = run(&r_sweep(ideal_bed(0.8, 0.0), SignSource::Truth, vec![RS], &R, 8.0, 8.0));
    print_law(&res.laws[0]);
    let pts = &res.laws[0].points;
    for p in pts {
        // reference.md: about 0.5 r Y; accept 0.3 r .. 0.8 r.
        let off = p.mean_offset.abs();
        assert!(off > 0.3 * p.r && off < 0.8 * p.r, "r {}: |offset| {off:.3} Y not about 0.5 r Y", p.r);
    }
    assert!(pts.last().unwrap().mean_offset.abs() > pts[0].mean_offset.abs() + 0.5, "offset must grow with r");
}

#[test]
fn high_pass_signs_remove_the_offset() {
    let res = run(&r_sweep(ideal_bed(0.8, 0.0), SignSource::Estimator, vec![RS], &R, 8.0, 8.0));
    print_law(&res.laws[0]);
    for p in &res.laws[0].points {
        assert!(
            p.mean_offset.abs() < 0.25,
            "r {}: mean offset {:.3} Y with the high-pass sign estimator",
            p.r,
            p.mean_offset
        );
    }
}

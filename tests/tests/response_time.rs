//! With true-state signs on the ideal damper (beta = 0), R-S's RMS eta over 1 < r < 5 rises with the
//! damper's 90 % response time (thesis fig. 70, reference.md section 4).

mod common;
use common::*;
use rig_daemon::cycle::SignSource;

#[test]
fn rms_eta_rises_with_response_time() {
    let r: Vec<f64> = (0..=16).map(|i| 1.0 + 0.25 * i as f64).collect();
    let mut last = 0.0;
    for t90_ms in [0.0, 5.0, 10.0, 20.0] {
        let res = run(&r_sweep(ideal_bed(0.8, t90_ms * 1e-3), SignSource::Truth, vec![RS], &r, 4.0, 3.0));
        let rms = res.laws[0].rms.eta;
        println!("response time {t90_ms:>4} ms: RMS eta over 1 < r < 5 = {rms:.4}");
        assert!(rms > last, "RMS eta {rms} at {t90_ms} ms does not exceed {last}");
        last = rms;
    }
}

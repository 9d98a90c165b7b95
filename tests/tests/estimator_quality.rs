//! Estimator quality, open loop (fixed current) on the MR test bed with realistic sensors (noise, bias,
//! quantisation of reference.md section 6), Y = 2 mm, at frequencies whose zero crossings do not sit on
//! the sample grid. Targets: sign disagreement with the truth (true state minus its mean) at most 5 % at
//! 5 Hz and 3 % at 10 and 15 Hz for x_r and x_r'; phase error of the filtered x_r at most 6 deg at 5 Hz
//! and 3 deg at 10 and 15 Hz.

mod common;
use common::*;
use controllers::LawKind;
use rig_daemon::analysis::harmonic_fit::HarmonicFit;
use rig_daemon::cycle::CycleConfig;
use rig_daemon::lockstep::Lockstep;
use sim_hal::Excitation;

struct Quality {
    sign_x: f64,
    sign_v: f64,
    phase_deg: f64,
    settle_s: f64,
}

fn measure(freq_hz: f64) -> Quality {
    let mut sim = mr_bed();
    sim.excitation = Excitation::Sine { amplitude_m: 2e-3, freq_hz };
    sim.seed = 7;
    let mut cycle = CycleConfig { law: LawKind::Passive { fraction: 0.5 }, ..CycleConfig::default() };
    // Fixed current throughout, also while the estimator settles.
    cycle.limits.fail_safe_a = 0.5 * cycle.limits.i_max_a;
    let mut run = Lockstep::new(&sim, &cycle).unwrap();
    let mut settle_s = f64::NAN;
    run.run(6000, |s| {
        if settle_s.is_nan() && s.out.states.valid {
            settle_s = s.truth.t_s;
        }
    });
    let mut rows = Vec::new();
    run.run(8000, |s| rows.push((s.truth.t_s, s.truth.x_rel, s.truth.v_rel, s.out.states)));
    let n = rows.len() as f64;
    let mean_x = rows.iter().map(|r| r.1).sum::<f64>() / n;
    let mean_v = rows.iter().map(|r| r.2).sum::<f64>() / n;
    let sgn = |v: f64| if v >= 0.0 { 1 } else { -1 };
    let sign_x = rows.iter().filter(|r| sgn(r.1 - mean_x) != r.3.sx as i32).count() as f64 / n;
    let sign_v = rows.iter().filter(|r| sgn(r.2 - mean_v) != r.3.sv as i32).count() as f64 / n;
    let mut fit = HarmonicFit::<2>::new(freq_hz);
    for r in &rows {
        fit.push(r.0, [r.1, r.3.x_rel]);
    }
    let [truth, est] = fit.solve().unwrap();
    let mut dphi = (est.phase[0] - truth.phase[0]).to_degrees();
    dphi = (dphi + 180.0).rem_euclid(360.0) - 180.0;
    Quality { sign_x, sign_v, phase_deg: dphi, settle_s }
}

#[test]
fn estimator_meets_sign_and_phase_targets() {
    let mut failures = Vec::new();
    println!("{:>7} {:>9} {:>9} {:>10} {:>9}", "f Hz", "sign x %", "sign v %", "phase deg", "settle s");
    for (f, sign_limit, phase_limit) in [(5.03, 0.05, 6.0), (10.07, 0.03, 3.0), (15.11, 0.03, 3.0)] {
        let q = measure(f);
        println!(
            "{f:>7.2} {:>9.2} {:>9.2} {:>+10.2} {:>9.3}",
            q.sign_x * 100.0,
            q.sign_v * 100.0,
            q.phase_deg,
            q.settle_s
        );
        if q.sign_x > sign_limit || q.sign_v > sign_limit {
            failures.push(format!(
                "{f} Hz: sign disagreement x {:.2} %, v {:.2} % (limit {} %)",
                q.sign_x * 100.0,
                q.sign_v * 100.0,
                sign_limit * 100.0
            ));
        }
        if q.phase_deg.abs() > phase_limit {
            failures.push(format!("{f} Hz: phase error {:.2} deg (limit {phase_limit})", q.phase_deg));
        }
        if q.settle_s.is_nan() || q.settle_s >= 1.0 {
            failures.push(format!("{f} Hz: estimator valid only after {} s", q.settle_s));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

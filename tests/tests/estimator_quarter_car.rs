//! The estimator on the 2-DOF quarter car (config/quarter-car.toml: the Table 17 car, exact sensors,
//! the damper's lower end from the axle accelerometer), open loop at half the ideal damper's C_max:
//! how often each sign the laws decide on disagrees with the truth, with the estimator's bed defaults
//! (tuned for the bed's 5-15 Hz) and with the car's settings the shipped config carries (for its 1 Hz
//! body mode). The shipped settings must meet the bed's own targets (docs/estimator.md: at most 5 % of
//! samples) from 0.5 to 5 Hz, where the defaults do not.

use controllers::{EstimatorConfig, LawKind};
use rig_daemon::config::DaemonConfig;
use rig_daemon::lockstep::Lockstep;
use sim_hal::Excitation;

/// Sign disagreement shares `[sx, sv, s_vmass, s_vbase]` on the car of `cfg` at `freq_hz` with estimator `est`.
fn disagreement(cfg: &DaemonConfig, freq_hz: f64, est: &EstimatorConfig) -> [f64; 4] {
    let mut sim = cfg.sim.clone();
    // 0.1 m is the thesis's road; at 5 Hz that is 10 g on the road plate, still inside exact sensors.
    sim.excitation = Excitation::Sine { amplitude_m: 0.05, freq_hz };
    let mut cycle = cfg.cycle.clone();
    cycle.estimator = est.clone();
    cycle.law = LawKind::Passive { fraction: 0.5 };
    cycle.limits.fail_safe_a = 0.5 * cycle.limits.i_max_a;
    let mut run = Lockstep::new(&sim, &cycle).unwrap();
    // 20 s to settle (the car's slowest filters, 0.05 Hz, and the body mode's transient), 10 s measured.
    run.run(40_000, |_| {});
    let mut rows = Vec::new();
    run.run(20_000, |s| {
        let t = s.truth;
        rows.push(([t.x_rel, t.v_rel, t.v_rel + t.v_base, t.v_base], s.out.states));
    });
    let n = rows.len() as f64;
    let mean_x = rows.iter().map(|r| r.0[0]).sum::<f64>() / n;
    let sgn = |v: f64| if v >= 0.0 { 1i8 } else { -1 };
    let share = |k: usize| {
        rows.iter()
            .filter(|(t, s)| {
                let truth = if k == 0 { t[0] - mean_x } else { t[k] };
                sgn(truth) != [s.sx, s.sv, s.s_vmass, s.s_vbase][k] || !s.valid
            })
            .count() as f64
            / n
    };
    [share(0), share(1), share(2), share(3)]
}

#[test]
fn the_shipped_car_settings_keep_the_signs_right_at_the_body_mode() {
    let cfg = DaemonConfig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/quarter-car.toml").as_ref()).unwrap();
    let shipped = cfg.cycle.estimator.clone();
    let defaults = EstimatorConfig::default();
    println!("{:>5}  {:>32}  {:>32}", "f Hz", "bed defaults: sx sv svm svb %", "shipped car settings %");
    let mut failures = Vec::new();
    for f in [0.5, 1.0, 2.0, 5.0] {
        let (d, s) = (disagreement(&cfg, f, &defaults), disagreement(&cfg, f, &shipped));
        let pct = |v: [f64; 4]| v.map(|x| format!("{:.2}", x * 100.0)).join(" ");
        println!("{f:>5}  {:>32}  {:>32}", pct(d), pct(s));
        // The test can tell: the bed defaults miss the target at the body mode.
        if f == 1.0 {
            assert!(d[2] > 0.05, "the defaults at 1 Hz: {}", pct(d));
        }
        if s.iter().any(|&x| x > 0.05) {
            failures.push(format!("{f} Hz: shipped settings disagree on {} % of samples", pct(s)));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

//! The same sweep twice gives byte-identical JSON, whatever the thread scheduling.

mod common;
use common::*;
use rig_daemon::cycle::SignSource;

#[test]
fn same_sweep_same_bytes() {
    let mut cfg = r_sweep(mr_bed(), SignSource::Estimator, vec![RS, PASSIVE], &[0.8, 1.2, 1.9], 1.0, 1.0);
    cfg.sim.seed = 42;
    let a = serde_json::to_string(&run(&cfg)).unwrap();
    let b = serde_json::to_string(&run(&cfg)).unwrap();
    assert_eq!(a, b);
    cfg.sim.seed = 43;
    let c = serde_json::to_string(&run(&cfg)).unwrap();
    assert_ne!(a, c, "a different seed must change the noisy result");
}

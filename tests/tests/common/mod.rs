//! Shared fixtures of the science tests: the thesis's idealised bed and the realistic MR test bed.
#![allow(dead_code)]

use controllers::LawKind;
use rig_daemon::cycle::{CycleConfig, SignSource};
use rig_daemon::sweep::{run_sweep, Axis, LawSweep, SweepConfig, SweepResult};
use sim_hal::{DamperConfig, SensorsConfig, SimConfig};

/// The test bed with the thesis's ideal switched viscous damper and exact sensors.
pub fn ideal_bed(zeta_max: f64, response_time_s: f64) -> SimConfig {
    let mut damper = DamperConfig::from_name("ideal").unwrap();
    damper.set_zeta_max(zeta_max).unwrap();
    damper.set_response_time(response_time_s).unwrap();
    SimConfig { damper, sensors: SensorsConfig::ideal(), ..SimConfig::default() }
}

/// The test bed with the default MR damper model and realistic sensors (reference.md section 6).
pub fn mr_bed() -> SimConfig {
    SimConfig::default()
}

/// A sweep of `laws` over r on `sim`.
pub fn r_sweep(
    sim: SimConfig,
    signs: SignSource,
    laws: Vec<LawKind>,
    r: &[f64],
    settle_s: f64,
    measure_s: f64,
) -> SweepConfig {
    SweepConfig {
        sim,
        cycle: CycleConfig { signs, ..CycleConfig::default() },
        laws,
        axis: Axis::R,
        points: r.to_vec(),
        amplitude_m: 2e-3,
        settle_s,
        measure_s,
        c_max_nspm: Vec::new(),
    }
}

/// Run a sweep, failing the test on error.
pub fn run(cfg: &SweepConfig) -> SweepResult {
    run_sweep(cfg, &|| {}).unwrap_or_else(|e| panic!("sweep failed: {e}"))
}

/// Print one law's points as a compact table.
pub fn print_law(l: &LawSweep) {
    println!("{}: r, eta, lambda, offset/Y, nonsync/Y", l.law);
    for p in &l.points {
        println!(
            "  {:6.3} {:8.4} {:8.4} {:+8.3} {:7.3}{}",
            p.r,
            p.eta,
            p.lambda,
            p.mean_offset,
            p.nonsync,
            if p.nonsync_flag { " !" } else { "" }
        );
    }
}

pub const RS: LawKind = LawKind::RakhejaSankar { beta: 0.0 };
pub const PASSIVE: LawKind = LawKind::Passive { fraction: 1.0 };

//! Plant-only speed: simulated seconds per wall second for a few rig setups.
//!
//! `cargo run -p sim-hal --release --example plant_speed [seconds] [name filter]`. The command alternates between
//! two currents every 25 ms (an on-off law at 10 Hz switches about that often), so the command path is
//! exercised too. Each figure is the best of five runs.

use std::hint::black_box;
use std::time::Instant;

use hal::{Command, Rig};
use sim_hal::{DamperConfig, Excitation, SensorsConfig, SimConfig, SimRig};

fn run(name: &str, cfg: &SimConfig, seconds: f64) {
    if let Some(filter) = std::env::args().nth(2) {
        if !name.contains(filter.as_str()) {
            return;
        }
    }
    let n = (seconds / (cfg.period_ns as f64 * 1e-9)).round() as u64;
    // Best of 5: the figure is meant to show what the code costs, not what else the machine runs.
    let mut wall = f64::INFINITY;
    for _ in 0..5 {
        let mut rig = SimRig::new(cfg).expect("config");
        let mut acc = 0.0;
        let t = Instant::now();
        for k in 0..n {
            let s = rig.read().expect("read");
            acc += s.x_rel.value;
            let current = if (k / 50) % 2 == 0 { 0.4 } else { 0.05 };
            rig.write(&Command { current, shaker: None }).expect("write");
        }
        wall = wall.min(t.elapsed().as_secs_f64());
        black_box(acc);
    }
    println!("{name:<44} {:>9.0} sim-s/s  {:>6.1} ns/period", seconds / wall, wall / n as f64 * 1e9);
}

fn main() {
    let seconds: f64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(100.0);
    let sine = Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.07 };
    let ideal = SimConfig {
        damper: DamperConfig::from_name("ideal").expect("ideal"),
        sensors: SensorsConfig::ideal(),
        excitation: sine.clone(),
        ..SimConfig::default()
    };
    run("ideal damper, ideal sensors", &ideal, seconds);
    let mut lag = ideal.clone();
    lag.damper.set_response_time(10e-3).expect("t90");
    run("ideal damper, 10 ms lag, ideal sensors", &lag, seconds);
    run(
        "ideal damper, realistic sensors",
        &SimConfig { sensors: SensorsConfig::realistic(), ..ideal.clone() },
        seconds,
    );
    let mr = SimConfig { excitation: sine.clone(), sensors: SensorsConfig::ideal(), ..SimConfig::default() };
    run("mr damper, ideal sensors", &mr, seconds);
    run("mr damper, realistic sensors", &SimConfig { sensors: SensorsConfig::realistic(), ..mr.clone() }, seconds);
    let bw = SimConfig { damper: DamperConfig::from_name("bouc-wen").expect("bw"), ..mr.clone() };
    run("bouc-wen damper, ideal sensors", &bw, seconds);
    let sweep =
        Excitation::LogSweep { amplitude_m: 2e-3, f_start_hz: 5.0, f_end_hz: 15.0, duration_s: 60.0, ramp_s: 0.0 };
    run("ideal damper, log sweep, ideal sensors", &SimConfig { excitation: sweep, ..ideal.clone() }, seconds);
}

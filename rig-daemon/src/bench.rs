//! `rig bench`: lockstep simulation speed, measured against baselines in the same run.
//!
//! Figures are simulated seconds per wall second. Baselines: a plain scalar RK4 of the same bed that calls
//! sin() in every stage (the naive way), and, when python3 with numpy is available, a vectorised numpy
//! implementation of the same sweep (bench/numpy_sweep.py). Shared machines are noisy: each figure is the
//! best of three runs, and ratios are what to compare, not absolute numbers.

use std::hint::black_box;
use std::process::Command as Process;
use std::time::Instant;

use anyhow::Context;
use controllers::LawKind;
use sim_hal::{Excitation, SensorsConfig, SimConfig};

use crate::cli::BenchArgs;
use crate::cycle::{CycleConfig, SignSource};
use crate::lockstep::Lockstep;
use crate::sweep::{Axis, SweepConfig};

fn ideal_bed(sensors: SensorsConfig) -> SimConfig {
    let mut sim = SimConfig { sensors, ..SimConfig::default() };
    sim.damper = sim_hal::DamperConfig::from_name("ideal").expect("ideal damper");
    sim.excitation = Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.07 };
    sim
}

fn mr_bed() -> SimConfig {
    SimConfig { excitation: Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.07 }, ..SimConfig::default() }
}

/// Simulated seconds per wall second of one lockstep run (best of three).
pub fn lockstep_speed(sim: &SimConfig, cycle: &CycleConfig, seconds: f64) -> anyhow::Result<f64> {
    let n = (seconds / (sim.period_ns as f64 * 1e-9)).round() as u64;
    let mut best = 0.0f64;
    for _ in 0..3 {
        let mut run = Lockstep::new(sim, cycle)?;
        let t = Instant::now();
        let mut acc = 0.0;
        run.run(n, |s| acc += s.record.current_a);
        black_box(acc);
        best = best.max(seconds / t.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// The naive baseline: scalar RK4 of the ideal-damper bed with sin() in every stage, R-S on true signs.
pub fn naive_rk4_speed(seconds: f64) -> f64 {
    let (m, k) = (6.78f64, 11_300.0f64);
    let wn = (k / m).sqrt();
    let (y, w) = (2e-3, 2.0 * std::f64::consts::PI * 10.07);
    let (period, sub) = (5e-4, 10);
    let h = period / sub as f64;
    let n = (seconds / period).round() as u64;
    let mut best = 0.0f64;
    for _ in 0..3 {
        let t0 = Instant::now();
        let (mut x, mut v, mut t) = (0.0f64, 0.0f64, 0.0f64);
        let mut peak = 0.0f64;
        for _ in 0..n {
            let zeta = if x * v <= 0.0 { 0.8 } else { 0.0 };
            let c = 2.0 * zeta * wn;
            let f = |t: f64, x: f64, v: f64| -c * v - wn * wn * x + y * w * w * (w * t).sin();
            for _ in 0..sub {
                let (k1x, k1v) = (v, f(t, x, v));
                let (k2x, k2v) = (v + 0.5 * h * k1v, f(t + 0.5 * h, x + 0.5 * h * k1x, v + 0.5 * h * k1v));
                let (k3x, k3v) = (v + 0.5 * h * k2v, f(t + 0.5 * h, x + 0.5 * h * k2x, v + 0.5 * h * k2v));
                let (k4x, k4v) = (v + h * k3v, f(t + h, x + h * k3x, v + h * k3v));
                x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
                v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
                t += h;
            }
            peak = peak.max(x.abs());
        }
        black_box(peak);
        best = best.max(seconds / t0.elapsed().as_secs_f64());
    }
    best
}

fn parallel_speed(sim: &SimConfig, cycle: &CycleConfig, seconds: f64, threads: usize) -> anyhow::Result<f64> {
    let n = (seconds / (sim.period_ns as f64 * 1e-9)).round() as u64;
    let t = Instant::now();
    std::thread::scope(|s| -> anyhow::Result<()> {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| -> anyhow::Result<f64> {
                    let mut run = Lockstep::new(sim, cycle)?;
                    let mut acc = 0.0;
                    run.run(n, |s| acc += s.record.current_a);
                    Ok(acc)
                })
            })
            .collect();
        for h in handles {
            black_box(h.join().map_err(|_| anyhow::anyhow!("bench thread panicked"))??);
        }
        Ok(())
    })?;
    Ok(seconds * threads as f64 / t.elapsed().as_secs_f64())
}

/// Run every benchmark and print the figures.
pub fn run(a: &BenchArgs) -> anyhow::Result<()> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let rs = LawKind::RakhejaSankar { beta: 0.0 };
    let est_cycle = CycleConfig { law: rs, ..CycleConfig::default() };
    let truth_cycle = CycleConfig { signs: SignSource::Truth, ..est_cycle.clone() };
    println!("lockstep speed, simulated s per wall s (2 kHz control, 10 RK4 sub-steps, R-S, estimator + law + record; best of 3, {} s each)", a.seconds);
    let naive = naive_rk4_speed(a.seconds);
    println!("  baseline: naive scalar RK4 with sin() per stage, plant + law only   {naive:>10.0}");
    let cases = [
        ("ideal damper, ideal sensors", ideal_bed(SensorsConfig::ideal())),
        ("ideal damper, realistic sensors", ideal_bed(SensorsConfig::realistic())),
        ("MR damper, realistic sensors", mr_bed()),
    ];
    for (name, sim) in &cases {
        let one = lockstep_speed(sim, &est_cycle, a.seconds)?;
        let all = parallel_speed(sim, &est_cycle, a.seconds, threads)?;
        println!("  {name:<34} 1 core {one:>10.0} ({:.1} x baseline)   {threads} cores {all:>10.0}", one / naive);
    }
    if a.sweep_points > 0 {
        sweep_vs_numpy(a, &truth_cycle)?;
    }
    if a.log_records > 0 {
        let dir = std::env::temp_dir();
        let best = (0..3).map(|_| crate::log::bench_throughput(&dir, a.log_records)).fold(0.0, f64::max);
        println!(
            "\nlogger: {} records through push -> MCAP file (zstd, flushed, closed), best of 3: {best:.0} records/s = {:.0} x the 2 kHz load",
            a.log_records,
            best / 2000.0
        );
    }
    Ok(())
}

fn sweep_vs_numpy(a: &BenchArgs, cycle: &CycleConfig) -> anyhow::Result<()> {
    let cfg = SweepConfig {
        sim: ideal_bed(SensorsConfig::ideal()),
        cycle: cycle.clone(),
        laws: vec![LawKind::RakhejaSankar { beta: 0.0 }],
        axis: Axis::R,
        points: (0..a.sweep_points).map(|i| 0.5 + 4.5 * i as f64 / (a.sweep_points.max(2) - 1) as f64).collect(),
        amplitude_m: 2e-3,
        settle_s: a.sweep_seconds * 0.5,
        measure_s: a.sweep_seconds * 0.5,
    };
    let t = Instant::now();
    let res = crate::sweep::run_sweep(&cfg, &|| {})?;
    let wall = t.elapsed().as_secs_f64();
    black_box(&res);
    let sim_s = a.sweep_points as f64 * a.sweep_seconds;
    let ours = sim_s / wall;
    println!(
        "\nsweep: {} points x {} simulated s, ideal damper, R-S on true signs, all cores: {wall:.2} s wall, {ours:.0} simulated s per wall s",
        a.sweep_points, a.sweep_seconds
    );
    let out = Process::new("python3")
        .arg(&a.numpy_script)
        .args(["--points", &a.sweep_points.to_string(), "--seconds", &a.sweep_seconds.to_string()])
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let numpy: f64 = text
                .lines()
                .find_map(|l| l.strip_prefix("sim_s_per_wall_s "))
                .context("numpy script printed no 'sim_s_per_wall_s' line")?
                .trim()
                .parse()?;
            println!(
                "  numpy vectorised baseline ({}): {numpy:.0} simulated s per wall s; rig is {:.1} x faster",
                a.numpy_script.display(),
                ours / numpy
            );
        }
        Ok(o) => println!(
            "  numpy baseline skipped: {} failed: {}",
            a.numpy_script.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        ),
        Err(e) => println!("  numpy baseline skipped: cannot run python3: {e}"),
    }
    Ok(())
}

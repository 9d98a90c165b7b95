//! Table vs MLP damper maps on held-out data from the MR model in `tests/support/mr_model.rs`: forward
//! force errors, inverse current errors, evaluation time per call. The figures in docs/damper-maps.md.
//!
//! `cargo run --release -p controllers --example damper_maps [-- --iterations N]`

#[path = "../tests/support/mr_model.rs"]
mod mr_model;

use std::hint::black_box;
use std::time::Instant;

use controllers::damper_map::{train, TrainConfig};
use controllers::{DamperMap, DamperMapConfig, DamperMapKind, Saturation};

struct Errors {
    rms: f64,
    max: f64,
    n: usize,
}

fn stats(e: impl Iterator<Item = f64>) -> Errors {
    let (mut sq, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
    for x in e {
        sq += x * x;
        max = max.max(x.abs());
        n += 1;
    }
    Errors { rms: (sq / n.max(1) as f64).sqrt(), max, n }
}

/// Nanoseconds per call of `f` over `points`, best of 5 passes.
fn time_per_call(points: &[(f64, f64)], mut f: impl FnMut(f64, f64) -> f64) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        let mut acc = 0.0;
        for _ in 0..10 {
            for &(a, b) in points {
                acc += f(black_box(a), black_box(b));
            }
        }
        black_box(acc);
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / (10 * points.len()) as f64);
    }
    best
}

fn main() {
    let grid = mr_model::grid();
    let mut train_cfg = TrainConfig::default();
    let args: Vec<String> = std::env::args().collect();
    if let Some(k) = args.iter().position(|a| a == "--iterations") {
        train_cfg.iterations = args.get(k + 1).and_then(|n| n.parse().ok()).expect("--iterations N");
    }
    let t0 = Instant::now();
    // The same two trainings DamperMapConfig::fit runs, here for their reports.
    let fwd: Vec<(f64, f64, f64)> = grid.triples().collect();
    let (forward, fwd_report) = train::train(&fwd, &train_cfg).unwrap();
    let inv: Vec<(f64, f64, f64)> = grid.triples().filter(|t| t.0 != 0.0).map(|(v, i, f)| (v, f, i)).collect();
    let (inverse, inv_report) = train::train(&inv, &train_cfg).unwrap();
    let train_s = t0.elapsed().as_secs_f64();
    let mlp_cfg = DamperMapConfig::Mlp { forward, inverse };
    let maps = [
        DamperMap::new(&DamperMapConfig::fit(DamperMapKind::Table, &grid, &train_cfg).unwrap()).unwrap(),
        DamperMap::new(&mlp_cfg).unwrap(),
    ];
    println!(
        "data: {} velocities x {} currents = {} triples; MLP training ({} LM iterations, decay {:e}): {:.1} s for both",
        grid.velocities_mps.len(),
        grid.currents_a.len(),
        fwd.len(),
        train_cfg.iterations,
        train_cfg.weight_decay,
        train_s
    );
    println!(
        "MLP training residuals: forward rms {:.4} N max {:.4} N ({} steps); inverse rms {:.5} A max {:.5} A ({} steps)",
        fwd_report.rms, fwd_report.max_abs, fwd_report.accepted, inv_report.rms, inv_report.max_abs, inv_report.accepted
    );
    let pts = mr_model::held_out(2024, 20_000);
    println!("held-out: {} points (seed 2024)", pts.len());
    for m in &maps {
        let name = format!("{:?}", m.kind());
        let f = stats(pts.iter().map(|&(v, i)| m.force(v, i) - mr_model::force(v, i)));
        println!("{name:>5} forward: rms {:.4} N, max {:.4} N", f.rms, f.max);
        for (band, vmin) in [("all |v|", 0.0), ("|v| >= 5 mm/s", 5e-3), ("|v| >= 20 mm/s", 2e-2)] {
            let mut sat = 0;
            let e = stats(pts.iter().filter(|p| p.0.abs() >= vmin).map(|&(v, i)| {
                let inv = m.current(v, mr_model::force(v, i));
                sat += (inv.saturation != Saturation::None) as usize;
                inv.current_a - i
            }));
            println!(
                "{name:>5} inverse, {band:<15}: rms {:.2} mA, max {:.2} mA over {} points ({} flagged saturated)",
                1e3 * e.rms,
                1e3 * e.max,
                e.n,
                sat
            );
        }
        let forces: Vec<(f64, f64)> = pts.iter().map(|&(v, i)| (v, mr_model::force(v, i))).collect();
        let tf = time_per_call(&pts, |v, i| m.force(v, i));
        let ti = time_per_call(&forces, |v, f| m.current(v, f).current_a);
        println!("{name:>5} time per call: forward {tf:.1} ns, inverse {ti:.1} ns");
    }
}

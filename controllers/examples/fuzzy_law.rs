//! The fuzzy law's cost per call and a slice of its surface, for docs/fuzzy.md.
//!
//! `cargo run --release -p controllers --example fuzzy_law`

use std::hint::black_box;
use std::time::Instant;

use controllers::{FuzzyConfig, FuzzyInputs, FuzzyLaw};

fn main() {
    let law = FuzzyLaw::new(&FuzzyConfig::default()).unwrap();
    let (lo, hi) = law.output_range();
    println!("default config: output range [{lo:.1}, {hi:.1}] N s/m");
    // Inputs on a sine-like spread over the sets' ranges.
    let inputs: Vec<FuzzyInputs> = (0..10_000)
        .map(|k| {
            let t = k as f64 * 0.013;
            FuzzyInputs {
                v_mass: 0.6 * t.sin(),
                v_unsprung: 0.7 * (1.7 * t).cos(),
                a_mass: 6.0 * (2.3 * t).sin(),
                v_rel: 0.6 * (0.9 * t).cos(),
            }
        })
        .collect();
    let mut best = f64::INFINITY;
    for _ in 0..5 {
        let t0 = Instant::now();
        let mut acc = 0.0;
        for _ in 0..20 {
            for x in &inputs {
                acc += law.damping(black_box(x));
            }
        }
        black_box(acc);
        best = best.min(t0.elapsed().as_secs_f64() * 1e9 / (20 * inputs.len()) as f64);
    }
    println!("time per call: {best:.0} ns (best of 5 passes over {} inputs)", inputs.len());
    println!("C(v_mass, v_rel) with v_unsprung = a_mass = 0, N s/m:");
    print!("{:>8}", "v_rel");
    let vs = [-0.6, -0.3, -0.1, 0.0, 0.1, 0.3, 0.6];
    for v in vs {
        print!("{v:>8.2}");
    }
    println!();
    for vm in vs {
        print!("{vm:>8.2}");
        for vr in vs {
            print!("{:>8.0}", law.damping(&FuzzyInputs { v_mass: vm, v_rel: vr, ..Default::default() }));
        }
        println!();
    }
}

//! What each subcommand does.

use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::{Cli, Command, PredictArgs, SweepArgs};

/// Run the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sweep(a) => sweep(&a),
        Command::Predict(a) => predict(&a),
        Command::Bench(a) => crate::bench::run(&a),
    }
}

fn sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let cfg = a.to_config()?;
    if let Some(n) = a.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n.max(1)).build_global().context("--threads")?;
    }
    let total = (cfg.laws.len() * cfg.points.len()) as u64;
    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(total) };
    bar.set_style(
        ProgressStyle::with_template("{spinner} sweep [{bar:40}] {pos}/{len} points, {elapsed} elapsed, eta {eta}")
            .expect("static template")
            .progress_chars("=> "),
    );
    let done = AtomicU64::new(0);
    let started = std::time::Instant::now();
    let res = crate::sweep::run_sweep(&cfg, &|| {
        done.fetch_add(1, Ordering::Relaxed);
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    if !a.quiet {
        print!("{}", crate::report::sweep_table(&res));
        let sim_s = total as f64 * (cfg.settle_s + cfg.measure_s);
        println!(
            "\n{total} points, {sim_s:.0} simulated s in {wall:.2} s wall ({:.0} simulated s per wall s)",
            sim_s / wall
        );
    }
    for path in a.json.iter().chain(a.plot.iter()) {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
    }
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&res)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        if !a.quiet {
            println!("JSON: {}", path.display());
        }
    }
    if let Some(path) = &a.plot {
        crate::plot::plot_sweep(&res, path).with_context(|| format!("plotting to {}", path.display()))?;
        if !a.quiet {
            println!("plot: {}", path.display());
        }
    }
    Ok(())
}

fn predict(a: &PredictArgs) -> anyhow::Result<()> {
    let preds = crate::predict::predictions(a)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&preds)?);
    } else {
        print!("{}", crate::predict::table(a, &preds));
    }
    Ok(())
}

//! What each subcommand does.

use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::{CheckConfigArgs, Cli, Command, PredictArgs, RunArgs, SweepArgs};

/// Run the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sweep(a) => sweep(&a),
        Command::Predict(a) => predict(&a),
        Command::Bench(a) => crate::bench::run(&a),
        Command::Run(a) => run_daemon(&a),
        Command::CheckConfig(a) => check_config(&a),
    }
}

/// `rig run`: exits with the run's code (docs/deploy.md) once the summary is printed.
fn run_daemon(a: &RunArgs) -> anyhow::Result<()> {
    if let Some(d) = a.duration {
        if !(d.is_finite() && d >= 0.0) {
            anyhow::bail!("--duration {d}: must be a finite number of seconds >= 0 (0 = until signalled)");
        }
    }
    let opts = crate::rt::daemon::RunOptions {
        config: a.config.clone(),
        duration_s: a.duration,
        summary_json: a.summary_json.clone(),
    };
    let outcome = crate::rt::daemon::run(&opts)?;
    if outcome.exit_code != 0 {
        std::process::exit(outcome.exit_code);
    }
    Ok(())
}

/// `rig check-config FILE`: parse, validate and build everything a run would, touching no hardware.
fn check_config(a: &CheckConfigArgs) -> anyhow::Result<()> {
    let cfg = crate::config::DaemonConfig::load(&a.file)?;
    cfg.validate().map_err(|e| anyhow::anyhow!("{}: {e}", a.file.display()))?;
    println!("ok: {}", cfg.describe());
    Ok(())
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

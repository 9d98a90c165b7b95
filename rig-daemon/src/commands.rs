//! What each subcommand does.

use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};

use crate::cli::{CheckConfigArgs, Cli, Command, CtlArgs, PredictArgs, ReplayArgs, RunArgs, SimArgs, SweepArgs};

/// Run the parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sweep(a) => sweep(&a),
        Command::Predict(a) => predict(&a),
        Command::Bench(a) => crate::bench::run(&a),
        Command::Run(a) => run_daemon(&a),
        Command::CheckConfig(a) => check_config(&a),
        Command::SimNode(a) => crate::can::node::run(&a),
        Command::CanCheck(a) => crate::can::check::run(&a),
        Command::Analyze(a) => crate::analysis::run_cli(&a),
        Command::Export(a) => crate::export::run(&a),
        Command::DaqCheck(a) => crate::daq_check::run(&a),
        Command::DamperMap(a) => crate::damper_map_cmd::run(&a),
        Command::Sim(a) => sim(&a),
        Command::Replay(a) => replay(&a),
        Command::Ctl(a) => ctl(&a),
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
        experiment: a.experiment.clone(),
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
    let (backend, _) = cfg.build().map_err(|e| anyhow::anyhow!("{}: {e}", a.file.display()))?;
    println!("ok: {}", cfg.describe());
    if let Some(path) = &a.experiment {
        let (plan, _) = crate::experiment::load(path, &cfg.cycle.current_map)?;
        let s =
            crate::experiment::Schedule::new(&plan, hal::Rig::period_ns(&backend), &cfg.cycle.limits, Some(&backend))?;
        println!(
            "ok: experiment {}: {} steps, {:.1} s ({} cycles)",
            plan.name,
            plan.steps.len(),
            plan.duration_s(),
            s.end_cycle()
        );
    }
    Ok(())
}

fn sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let cfg = a.to_config()?;
    if let Some(n) = a.threads {
        rayon::ThreadPoolBuilder::new().num_threads(n.max(1)).build_global().context("--threads")?;
    }
    let total = (cfg.c_max_nspm.len().max(1) * cfg.laws.len() * cfg.points.len()) as u64;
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

/// `rig sim --experiment PLAN`: lockstep run, then where the log is and how fast it went.
fn sim(a: &SimArgs) -> anyhow::Result<()> {
    let opts = crate::experiment::lockstep::SimOptions {
        config: a.config.clone(),
        experiment: a.experiment.clone(),
        log_dir: a.log_dir.clone(),
        quiet: a.quiet,
    };
    let out = crate::experiment::lockstep::run(&opts)?;
    println!(
        "experiment {}: {} steps, {} cycles, {:.1} simulated s in {:.2} s wall ({:.0} x real time)",
        out.plan.name,
        out.plan.steps.len(),
        out.cycles,
        out.sim_s,
        out.wall_s,
        out.sim_s / out.wall_s.max(1e-9)
    );
    for f in &out.log.files {
        println!("log: {}", f.display());
    }
    Ok(())
}

/// `rig replay LOG`: the report; exit 1 when the logged law does not reproduce the logged commands.
fn replay(a: &ReplayArgs) -> anyhow::Result<()> {
    let opts = a.to_options()?;
    let rep = crate::replay::replay(&opts)?;
    print!("{}", rep.text());
    if let Some(path) = &a.json {
        let text = serde_json::to_string_pretty(&rep)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    if rep.law.is_none() && !rep.all_identical() {
        std::process::exit(1);
    }
    Ok(())
}

/// `rig ctl`: one request, or a live status line for `watch`.
fn ctl(a: &CtlArgs) -> anyhow::Result<()> {
    use crate::control::client;
    let req = client::build(&a.command, &a.args)?;
    let show = |r: &serde_json::Value| if a.json { r.to_string() } else { client::human(r) };
    if a.command == "watch" {
        loop {
            let r = client::request(&a.socket, &req)?;
            print!("\r{}\x1b[K", show(&r));
            std::io::Write::flush(&mut std::io::stdout())?;
            if r["state"] == "done" {
                println!();
                return Ok(());
            }
            std::thread::sleep(std::time::Duration::from_millis(500));
        }
    }
    let r = client::request(&a.socket, &req)?;
    println!("{}", show(&r));
    if r["ok"] != true {
        std::process::exit(1);
    }
    Ok(())
}

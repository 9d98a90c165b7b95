//! `rig bench`: lockstep simulation speed, measured against baselines in the same run.
//!
//! Figures are simulated seconds per wall second. Baselines: a plain scalar RK4 of the same bed that calls
//! sin() in every stage (the naive way), and, when python3 with numpy is available, a vectorised numpy
//! implementation of the same sweep (bench/numpy_sweep.py). Shared machines are noisy: each figure is the
//! best of three runs, and ratios are what to compare, not absolute numbers.
//!
//! `--analysis-cycles N` adds the log-analysis benchmark: records per second of
//! `analysis::analyze_path` on a synthetic stepped-sine log of N cycles written by the real logger,
//! against our plain reader and the official Python `mcap` reader (bench/py_mcap_read.py) merely
//! iterating and decoding the same file in the same run.

use std::hint::black_box;
use std::path::{Path, PathBuf};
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
    if a.analysis_only {
        return log_analysis(a);
    }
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
    if a.analysis_cycles > 0 || a.analysis_log.is_some() {
        log_analysis(a)?;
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
        c_max_nspm: Vec::new(),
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

/// Write the synthetic stepped-sine test of `cycles` cycles ([`crate::log::synthetic::sine_plan`] and
/// [`crate::log::synthetic::sine_record`]) into `dir` with the real logger, as the daemon writes a run:
/// the config and plan metadata, the law on `/rig/params` when it changes, the step marks on
/// `/rig/experiment`, and per cycle `/rig/state` and `/rig/timing` (synthetic real-time timing). The
/// producer waits while the logger's channel is full, so nothing is dropped. Returns the file.
pub fn write_sine_log(dir: &Path, cycles: u64) -> anyhow::Result<PathBuf> {
    use crate::events::LogMsg;
    use crate::log::{synthetic, LogConfig, Logger, RunInfo};

    let plan = synthetic::sine_plan(cycles);
    let mut config = crate::config::DaemonConfig::default();
    config.sim.period_ns = synthetic::PERIOD_NS;
    let cfg = LogConfig { dir: dir.to_path_buf(), prefix: "bench-analysis".into(), ..LogConfig::default() };
    let info = RunInfo {
        config_toml: toml::to_string(&config).context("serialising the default config")?,
        period_ns: synthetic::PERIOD_NS,
        backend: "sim".into(),
        started_unix_ns: 1_700_000_000_000_000_000,
        experiment_json: serde_json::to_string(&plan).context("serialising the plan")?,
        experiment_toml: String::new(),
    };
    let (logger, sink) = Logger::start(&cfg, info).map_err(|e| anyhow::anyhow!("starting the logger: {e}"))?;
    let step_cycles = synthetic::sine_step_cycles();
    let mut law = None;
    for k in 0..cycles {
        if k % step_cycles == 0 {
            let (index, t_ns) = ((k / step_cycles) as u32, k * synthetic::PERIOD_NS);
            let step_law = plan.steps[index as usize].law;
            // As the daemon: the law goes on /rig/params when it changes.
            if law != Some(step_law) {
                law = Some(step_law);
                sink.push_waiting(LogMsg::Params { cycle: k, t_ns, law: step_law });
            }
            sink.push_waiting(LogMsg::Step { index, cycle: k, t_ns });
        }
        let r = synthetic::sine_record(&plan, k);
        sink.push_waiting(LogMsg::Cycle(r, synthetic::timing(k, 1_000_000_000)));
    }
    let t_ns = cycles * synthetic::PERIOD_NS;
    sink.push_waiting(LogMsg::PlanEnd { index: plan.steps.len() as u32, cycle: cycles, t_ns, completed: true });
    drop(sink);
    let stats = logger.finish();
    if stats.dropped != 0 || stats.write_errors != 0 || stats.files.len() != 1 {
        anyhow::bail!(
            "the benchmark log is not one complete file: {} files, {} dropped, {} write errors",
            stats.files.len(),
            stats.dropped,
            stats.write_errors
        );
    }
    Ok(stats.files[0].clone())
}

/// Peak and current resident set of this process, kB (`VmHWM`, `VmRSS` of /proc/self/status).
fn rss_kb() -> (u64, u64) {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmHWM:"), field("VmRSS:"))
}

/// Reset `VmHWM` to the current RSS (Linux >= 4.0), so that the next reading is the peak of what runs in
/// between and not of the log writing before it. False where that is not possible.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The analysis under test: one call, `/rig/state` records read, and a line on what it found.
fn analyze(path: &Path) -> anyhow::Result<(u64, String)> {
    let report = crate::analysis::analyze_path(path, &crate::analysis::AnalyzeOptions::default())?;
    let what = format!(
        "{} steps, {} curves, {} records analysed, {} warnings",
        report.steps.len(),
        report.curves.len(),
        report.records_analysed,
        report.warnings.len()
    );
    Ok((report.records, what))
}

/// `/rig/state` records our reader yields, iterating every item (`timing`: decoding `/rig/timing` too).
fn read_all(path: &Path, timing: bool) -> anyhow::Result<u64> {
    let mut reader = crate::log::LogReader::open(path)?;
    if !timing {
        reader = reader.without_timing();
    }
    let mut states = 0u64;
    for item in reader {
        if let crate::log::LogItem::State(r) = item? {
            black_box(&r);
            states += 1;
        }
    }
    Ok(states)
}

/// What the Python baseline printed.
struct PyRead {
    messages: u64,
    states: u64,
    seconds: f64,
}

fn py_read(script: &Path, log: &Path) -> Result<PyRead, String> {
    let out = Process::new("python3").arg(script).arg(log).output().map_err(|e| format!("cannot run python3: {e}"))?;
    if !out.status.success() {
        return Err(format!("{} failed: {}", script.display(), String::from_utf8_lossy(&out.stderr).trim()));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |name: &str| -> Result<f64, String> {
        text.lines()
            .find_map(|l| l.strip_prefix(name).and_then(|v| v.trim().parse().ok()))
            .ok_or_else(|| format!("{} printed no '{name}' line", script.display()))
    };
    Ok(PyRead {
        messages: field("messages ")? as u64,
        states: field("state_messages ")? as u64,
        seconds: field("seconds ")?,
    })
}

/// Time `f` (best of `runs`); its last result and the best wall time, s.
fn best_of<T>(runs: usize, mut f: impl FnMut() -> anyhow::Result<T>) -> anyhow::Result<(T, f64)> {
    let mut best = f64::INFINITY;
    let mut last = None;
    for _ in 0..runs.max(1) {
        let t = Instant::now();
        let v = f()?;
        best = best.min(t.elapsed().as_secs_f64());
        last = Some(v);
    }
    Ok((last.expect("at least one run"), best))
}

/// One hour of cycles at 2 kHz: the reference log.
const HOUR_CYCLES: f64 = 7_200_000.0;

/// `rig bench --analysis-cycles N` (or `--analysis-log FILE`): analysis, our reader and the Python
/// reader on the same file, in this order, once the file is written (so all read it from the page cache).
fn log_analysis(a: &BenchArgs) -> anyhow::Result<()> {
    let scratch = crate::log::synthetic::scratch_dir("bench-analysis");
    let result = log_analysis_in(a, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

fn log_analysis_in(a: &BenchArgs, scratch: &Path) -> anyhow::Result<()> {
    let path = match &a.analysis_log {
        Some(p) => {
            println!("\nlog analysis: {}", p.display());
            p.clone()
        }
        None => {
            let n = a.analysis_cycles;
            let t = Instant::now();
            let p = write_sine_log(scratch, n)?;
            let secs = t.elapsed().as_secs_f64();
            println!(
                "\nlog analysis: synthetic stepped-sine log of {n} cycles ({:.2} h at 2 kHz, state + timing), written by the logger in {secs:.1} s ({:.0} records/s)",
                n as f64 / HOUR_CYCLES,
                n as f64 / secs
            );
            p
        }
    };
    let bytes = std::fs::metadata(&path).with_context(|| format!("{}", path.display()))?.len();
    // Small logs are timed best of 3; the hour-long one once (it takes long enough to be stable).
    let runs = if a.analysis_cycles >= 1_000_000 || a.analysis_log.is_some() { 1 } else { 3 };

    let before = rss_kb();
    let reset = reset_peak_rss();
    let ((records, what), t_an) = best_of(runs, || analyze(&path))?;
    let after = rss_kb();
    let rate = |n: u64, s: f64| n as f64 / s;
    let r_an = rate(records, t_an);
    let peak = match reset {
        true => format!(
            "peak RSS {:.1} MB during the call (RSS before {:.1} MB)",
            after.0 as f64 / 1e3,
            before.1 as f64 / 1e3
        ),
        false => format!("peak RSS of the process {:.1} MB (VmHWM could not be reset)", after.0 as f64 / 1e3),
    };
    let per_cycle = bytes as f64 / records.max(1) as f64;
    println!("  file {} ({:.1} MB, {per_cycle:.0} bytes per cycle)", path.display(), bytes as f64 / 1e6);
    println!("  rig analyze_path                  {t_an:>8.2} s {r_an:>12.0} records/s   {peak}");
    println!("    ({what})");
    let (n_all, t_all) = best_of(runs, || read_all(&path, true))?;
    println!("  rig LogReader, every message      {t_all:>8.2} s {:>12.0} records/s", rate(n_all, t_all));
    let (n_st, t_st) = best_of(runs, || read_all(&path, false))?;
    println!(
        "  rig LogReader, timing skipped     {t_st:>8.2} s {:>12.0} records/s   (what analysis reads: {:.0} % of its time)",
        rate(n_st, t_st),
        100.0 * t_st / t_an
    );
    match py_read(&a.py_mcap_script, &path) {
        Ok(py) => {
            let r_py = rate(py.states, py.seconds);
            println!(
                "  python mcap iter_decoded_messages {:>8.2} s {r_py:>12.0} records/s   ({:.0} messages/s, every message decoded)",
                py.seconds,
                rate(py.messages, py.seconds)
            );
            let ratio = r_an / r_py;
            let verdict = if ratio >= 10.0 { "met" } else { "NOT met" };
            println!("  analysis / python reader: {ratio:.1} x (target >= 10 x: {verdict})");
        }
        Err(e) => println!("  python baseline skipped: {e}"),
    }
    let hour = HOUR_CYCLES / r_an;
    let how = if records as f64 == HOUR_CYCLES { "measured" } else { "extrapolated from this log" };
    let verdict = if hour < 30.0 { "met" } else { "NOT met" };
    println!("  one hour at 2 kHz (7.2 M cycles) analysed in {hour:.1} s ({how}; target < 30 s: {verdict})");
    Ok(())
}

//! Command-line interface of the `rig` binary.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand};
use controllers::LawKind;

use crate::cycle::SignSource;
use crate::sweep::{Axis, SweepConfig};

/// rig: a real-time control daemon for semi-active suspension test rigs.
#[derive(Debug, Parser)]
#[command(name = "rig", version, about, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a stepped-sine sweep on the simulated rig in lockstep and report transmissibility figures.
    Sweep(Box<SweepArgs>),
    /// Print method-of-averaging predictions (eta, lambda versus r) and their RMS figures.
    Predict(PredictArgs),
    /// Measure lockstep simulation speed (and compare with the numpy baseline when available).
    Bench(BenchArgs),
    /// Run the real-time daemon: the control loop on a SCHED_FIFO thread against the configured backend.
    ///
    /// Exit codes: 0 stopped by SIGTERM/SIGINT or after the duration; 1 run-time failure; 2 bad config or
    /// start-up error; 3 stopped by the overrun policy; 4 real-time setup refused with rt.on_refused = "fail";
    /// 5 stopped by the HAL error policy.
    Run(RunArgs),
    /// Feed a log's samples through the cycle again: with the logged law every command must come out
    /// bit for bit the same (exit 1 if not); with --law / --set, what another law would have commanded.
    Replay(ReplayArgs),
    /// Talk to a running daemon's control socket: status, watch, set-law, set-param, fail-safe,
    /// clear-fail-safe, shutdown (docs/control.md). Exit 1 when the daemon refuses the request.
    Ctl(CtlArgs),
    /// Run an experiment plan on the simulated rig in lockstep (no sleeping), logging it to MCAP as
    /// `rig run --experiment` would.
    Sim(SimArgs),
    /// Check a daemon config without running it: prints "ok: WHAT IT WOULD RUN" or the error (exit 2).
    CheckConfig(CheckConfigArgs),
    /// The simulated bed as a CAN sensor node: answers each SYNC with DBC-encoded sensor frames
    /// (docs/can.md), so `rig run` with the can backend runs closed loop over any CAN interface.
    SimNode(crate::can::node::SimNodeArgs),
    /// Commissioning a CAN rig: list the mapped signals seen, their rates, ages and values, and what is missing.
    CanCheck(crate::can::check::CanCheckArgs),
    /// Analyse an MCAP log: per-step transmissibility, harmonics, spectra, response times (JSON, SVG).
    Analyze(crate::analysis::AnalyzeArgs),
    /// Export a log as CSV tables (state by default; timing, events, params, experiment on request).
    Export(crate::export::ExportArgs),
    /// Commissioning of the comedi DAQ: device info, each configured channel's raw and calibrated value,
    /// the output ranges (reads only; docs/daq.md).
    DaqCheck(crate::daq_check::DaqCheckArgs),
    /// Learn a damper map (force from velocity and current, and its inverse) from the config's
    /// simulated damper, check it on held-out points and write it as JSON for
    /// `[cycle.current_map] kind = "damper-map"` (docs/damper-maps.md).
    DamperMap(crate::damper_map_cmd::DamperMapArgs),
}

/// `rig run` options.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Daemon config (TOML; see docs/config.md, "Daemon config").
    #[arg(long)]
    pub config: PathBuf,
    /// Stop after this many seconds (overrides rt.duration_s; 0 = until signalled).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Also write the run summary as JSON here.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// Run this experiment plan (TOML; docs/experiments.md). The run ends with the plan unless
    /// --duration stops it earlier.
    #[arg(long)]
    pub experiment: Option<PathBuf>,
}

/// `rig ctl` options.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct CtlArgs {
    /// The daemon's control socket.
    #[arg(long, default_value = "/run/rig/control.sock")]
    pub socket: PathBuf,
    /// Print the raw JSON reply.
    #[arg(long)]
    pub json: bool,
    /// status, watch, set-law LAW [k=v ...], set-param k=v, start-experiment PLAN.toml, stop-experiment,
    /// start-recording, stop-recording, fail-safe, clear-fail-safe, shutdown.
    pub command: String,
    /// The command's arguments.
    pub args: Vec<String>,
}

/// `rig replay` options.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct ReplayArgs {
    /// The log to replay.
    pub log: PathBuf,
    /// Replay with this law instead of the logged one(s): passive, rakheja-sankar (rs), nrs, skyhook,
    /// groundhook, lrd (default parameters; change them with --set).
    #[arg(long)]
    pub law: Option<String>,
    /// Set a law parameter, e.g. --set gamma=0.6 (repeatable; applies to --law or the logged law).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Write the replayed cycles to this MCAP file (same layout; open it beside the original in Foxglove).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the replay report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

impl ReplayArgs {
    /// The replay these options describe.
    pub fn to_options(&self) -> anyhow::Result<crate::replay::ReplayOptions> {
        let law = match &self.law {
            Some(n) => Some(LawKind::from_name(n.trim()).map_err(|e| anyhow::anyhow!("--law: {e}"))?),
            None => None,
        };
        let mut set = Vec::new();
        for kv in &self.set {
            let Some((k, v)) = kv.split_once('=') else {
                bail!("--set '{kv}': expected KEY=VALUE, e.g. --set beta=0.1");
            };
            let value: f64 = v.trim().parse().with_context(|| format!("--set '{kv}': '{v}' is not a number"))?;
            set.push((k.trim().to_string(), value));
        }
        Ok(crate::replay::ReplayOptions { log: self.log.clone(), law, set, out: self.out.clone() })
    }
}

/// `rig sim` options.
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The experiment plan to run (TOML; docs/experiments.md).
    #[arg(long)]
    pub experiment: PathBuf,
    /// Daemon config for the simulated rig, the cycle and the log (default: built-in defaults, the
    /// thesis test bed with the MR damper).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the log into this directory (overrides log.dir).
    #[arg(long)]
    pub log_dir: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `rig check-config` options.
#[derive(Debug, Args)]
pub struct CheckConfigArgs {
    /// Daemon config to check.
    pub file: PathBuf,
    /// Also check this experiment plan against the config (limits, control rate).
    #[arg(long)]
    pub experiment: Option<PathBuf>,
}

/// `rig sweep` options. Options override the config file, which overrides the defaults.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct SweepArgs {
    /// Sweep config (TOML; see docs/config.md). Without it the defaults apply. A daemon config
    /// (`rig run --config`, with a `[backend]`, `[rt]`, `[log]`... table) is accepted too: its `[sim]`
    /// and `[cycle]` are swept with its law (and its sine's amplitude as Y).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Comma-separated laws: passive, rakheja-sankar (rs), nrs, skyhook, groundhook, lrd, fuzzy.
    #[arg(long, value_delimiter = ',')]
    pub laws: Vec<String>,
    /// Comma-separated C_max values, N s/m: every law is swept at each (the ideal damper's zeta_max
    /// from it, the fuzzy law's output range [0, C_max]), and a fig. 104 table (RMS |x''| against RMS
    /// |x_r|) is printed. Needs the ideal damper.
    #[arg(long = "c-max", value_delimiter = ',')]
    pub c_max: Vec<f64>,
    /// LRD threshold delta, mm.
    #[arg(long)]
    pub delta_mm: Option<f64>,
    /// beta for every law that has it.
    #[arg(long)]
    pub beta: Option<f64>,
    /// Gamma for N-R-S.
    #[arg(long)]
    pub gamma: Option<f64>,
    /// Points in Hz as START:STOP:STEP or a comma-separated list.
    #[arg(long, conflicts_with = "r")]
    pub hz: Option<String>,
    /// Points in r = w / w_n as START:STOP:STEP or a comma-separated list.
    #[arg(long)]
    pub r: Option<String>,
    /// Base amplitude Y, mm.
    #[arg(long)]
    pub amplitude_mm: Option<f64>,
    /// Damper model: ideal, mr, bouc-wen.
    #[arg(long)]
    pub damper: Option<String>,
    /// zeta_max of the ideal damper.
    #[arg(long)]
    pub zeta_max: Option<f64>,
    /// 90 % response time of the ideal damper, ms.
    #[arg(long)]
    pub response_time_ms: Option<f64>,
    /// Maximum current I_max (limits and linear current map), A.
    #[arg(long)]
    pub i_max: Option<f64>,
    /// Sensor model: ideal or realistic.
    #[arg(long)]
    pub sensors: Option<String>,
    /// Sign source: estimator (high-pass sign estimator) or truth (the plant's true states).
    #[arg(long)]
    pub signs: Option<String>,
    /// Settling time per point, s.
    #[arg(long)]
    pub settle: Option<f64>,
    /// Measured window per point, s.
    #[arg(long)]
    pub measure: Option<f64>,
    /// Seed of the simulated sensors.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Write the results as JSON here (schema: docs/sweep-json.md).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write an SVG plot of eta and lambda versus r here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar and no table (JSON and plot are still written).
    #[arg(long)]
    pub quiet: bool,
}

/// `rig predict` options.
#[derive(Debug, Args)]
#[command(allow_negative_numbers = true)]
pub struct PredictArgs {
    /// zeta_max.
    #[arg(long, default_value_t = 0.8)]
    pub zeta: f64,
    /// beta.
    #[arg(long, default_value_t = 0.0)]
    pub beta: f64,
    /// Gamma (N-R-S).
    #[arg(long, default_value_t = 0.7)]
    pub gamma: f64,
    /// Lower end of the RMS range.
    #[arg(long, default_value_t = 0.0)]
    pub r_min: f64,
    /// Upper end of the RMS range (exclusive).
    #[arg(long, default_value_t = 12.0)]
    pub r_max: f64,
    /// Grid step of the RMS sum (eq. 3-22).
    #[arg(long, default_value_t = 0.01)]
    pub dr: f64,
    /// Step of the printed curve table (0 = no curve table).
    #[arg(long, default_value_t = 0.5)]
    pub table_step: f64,
    /// Print JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// `rig bench` options.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Simulated seconds per single-simulation measurement.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Points of the sweep comparison against numpy (0 skips it).
    #[arg(long, default_value_t = 200)]
    pub sweep_points: usize,
    /// Simulated seconds per sweep point in the numpy comparison.
    #[arg(long, default_value_t = 4.0)]
    pub sweep_seconds: f64,
    /// Records pushed through the MCAP logger for its throughput figure (0 skips it).
    #[arg(long, default_value_t = 1_000_000)]
    pub log_records: u64,
    /// Path of the numpy baseline script.
    #[arg(long, default_value = "bench/numpy_sweep.py")]
    pub numpy_script: PathBuf,
    /// Cycles of the synthetic stepped-sine log for the log-analysis benchmark (0 skips it; 7200000 is
    /// one hour at 2 kHz, the issue's figure).
    #[arg(long, default_value_t = 0)]
    pub analysis_cycles: u64,
    /// Benchmark the analysis on this log instead of writing a synthetic one.
    #[arg(long)]
    pub analysis_log: Option<PathBuf>,
    /// Run only the log-analysis benchmark.
    #[arg(long)]
    pub analysis_only: bool,
    /// Path of the Python MCAP reader baseline script.
    #[arg(long, default_value = "bench/py_mcap_read.py")]
    pub py_mcap_script: PathBuf,
}

/// Parse `START:STOP:STEP` (inclusive of STOP within half a step) or `a,b,c`.
pub fn parse_points(spec: &str, what: &str) -> anyhow::Result<Vec<f64>> {
    let num = |s: &str| -> anyhow::Result<f64> {
        let v: f64 = s.trim().parse().with_context(|| format!("--{what}: '{s}' is not a number"))?;
        if !v.is_finite() {
            bail!("--{what}: '{s}' is not a finite number");
        }
        Ok(v)
    };
    if spec.contains(':') {
        let parts: Vec<&str> = spec.split(':').collect();
        if parts.len() != 3 {
            bail!("--{what} '{spec}': expected START:STOP:STEP, e.g. 5:15:0.5");
        }
        let (a, b, step) = (num(parts[0])?, num(parts[1])?, num(parts[2])?);
        if step <= 0.0 || b < a {
            bail!("--{what} '{spec}': need STEP > 0 and STOP >= START");
        }
        let n = ((b - a) / step + 0.5).floor() as usize;
        if n > 100_000 {
            bail!("--{what} '{spec}': {n} points is too many (at most 100000)");
        }
        Ok((0..=n).map(|i| a + i as f64 * step).collect())
    } else {
        spec.split(',').filter(|s| !s.trim().is_empty()).map(num).collect()
    }
}

/// Top-level tables only a daemon config has (a sweep config has `sim`, `cycle` and its own keys).
const DAEMON_ONLY_TABLES: &[&str] = &["backend", "rt", "overrun", "hal", "control", "log", "test", "comedi", "can"];

/// True when `text` parses as TOML with a top-level table only a daemon config has.
fn is_daemon_config(text: &str) -> bool {
    text.parse::<toml::Table>().is_ok_and(|t| t.keys().any(|k| DAEMON_ONLY_TABLES.contains(&k.as_str())))
}

/// A sweep of the rig a daemon config describes: its `[sim]` and `[cycle]`, its law as the one law
/// swept and, for a sine excitation, its amplitude as Y; points and times stay at the defaults.
fn sweep_of_daemon_config(text: &str, path: &std::path::Path) -> anyhow::Result<SweepConfig> {
    let mut d = crate::config::DaemonConfig::parse(text, path).map_err(|e| anyhow::anyhow!("{e}"))?;
    d.read_referenced_files().map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    if d.backend.kind != crate::config::BackendKind::Sim {
        bail!(
            "{}: backend.kind = \"{}\": rig sweep simulates; give a config with backend.kind = \"sim\"",
            path.display(),
            d.backend.kind.name()
        );
    }
    let mut cfg = SweepConfig { laws: vec![d.cycle.law], ..SweepConfig::default() };
    if let sim_hal::Excitation::Sine { amplitude_m, .. } = d.sim.excitation {
        cfg.amplitude_m = amplitude_m;
    }
    cfg.sim = d.sim;
    cfg.cycle = d.cycle;
    Ok(cfg)
}

impl SweepArgs {
    /// The sweep config these options describe.
    pub fn to_config(&self) -> anyhow::Result<SweepConfig> {
        let mut cfg = match &self.config {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("reading sweep config {}", path.display()))?;
                if is_daemon_config(&text) {
                    sweep_of_daemon_config(&text, path)?
                } else {
                    let mut c = toml::from_str::<SweepConfig>(&text)
                        .map_err(|e| anyhow::anyhow!("sweep config {}: {e}", path.display()))?;
                    crate::config::read_current_map_file(&mut c.cycle.current_map, "cycle.current_map")
                        .map_err(|e| anyhow::anyhow!("sweep config {}: {e}", path.display()))?;
                    c
                }
            }
            None => SweepConfig::default(),
        };
        if let Some(d) = &self.damper {
            cfg.sim.damper = sim_hal::DamperConfig::from_name(d).map_err(|e| anyhow::anyhow!("--damper: {e}"))?;
        }
        if let Some(i) = self.i_max {
            cfg.cycle.limits.i_max_a = i;
            cfg.cycle.current_map = controllers::current_map::CurrentMapConfig::Linear { i_max_a: i };
            cfg.sim.damper.set_i_max(i);
        }
        if let Some(z) = self.zeta_max {
            cfg.sim.damper.set_zeta_max(z).map_err(|e| anyhow::anyhow!("--zeta-max: {e}"))?;
        }
        if let Some(t) = self.response_time_ms {
            cfg.sim.damper.set_response_time(t * 1e-3).map_err(|e| anyhow::anyhow!("--response-time-ms: {e}"))?;
        }
        if let Some(s) = &self.sensors {
            cfg.sim.sensors = match s.as_str() {
                "ideal" => sim_hal::SensorsConfig::ideal(),
                "realistic" => sim_hal::SensorsConfig::realistic(),
                other => bail!("--sensors '{other}': must be ideal or realistic"),
            };
        }
        if let Some(s) = &self.signs {
            cfg.cycle.signs = match s.as_str() {
                "estimator" => SignSource::Estimator,
                "truth" => SignSource::Truth,
                other => bail!("--signs '{other}': must be estimator or truth"),
            };
        }
        if !self.laws.is_empty() {
            cfg.laws = self
                .laws
                .iter()
                .map(|n| LawKind::from_name(n.trim()).map_err(|e| anyhow::anyhow!("--laws: {e}")))
                .collect::<anyhow::Result<_>>()?;
        }
        for law in &mut cfg.laws {
            if let Some(b) = self.beta {
                if law.param_names().contains(&"beta") {
                    *law = law.with_param("beta", b).map_err(|e| anyhow::anyhow!("--beta: {e}"))?;
                }
            }
            if let Some(g) = self.gamma {
                if law.param_names().contains(&"gamma") {
                    *law = law.with_param("gamma", g).map_err(|e| anyhow::anyhow!("--gamma: {e}"))?;
                }
            }
            if let Some(d) = self.delta_mm {
                if law.param_names().contains(&"delta_m") {
                    *law = law.with_param("delta_m", d * 1e-3).map_err(|e| anyhow::anyhow!("--delta-mm: {e}"))?;
                }
            }
        }
        if !self.c_max.is_empty() {
            cfg.c_max_nspm = self.c_max.clone();
        }
        if let Some(spec) = &self.hz {
            cfg.axis = Axis::Hz;
            cfg.points = parse_points(spec, "hz")?;
        }
        if let Some(spec) = &self.r {
            cfg.axis = Axis::R;
            cfg.points = parse_points(spec, "r")?;
        }
        if let Some(a) = self.amplitude_mm {
            cfg.amplitude_m = a * 1e-3;
        }
        if let Some(s) = self.settle {
            cfg.settle_s = s;
        }
        if let Some(m) = self.measure {
            cfg.measure_s = m;
        }
        if let Some(seed) = self.seed {
            cfg.sim.seed = seed;
        }
        cfg.validate().map_err(|e| anyhow::anyhow!("sweep: {e}"))?;
        Ok(cfg)
    }
}

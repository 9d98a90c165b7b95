//! Logs for tests and benchmarks of the analysis, written by the real logger: a plan run in lockstep on
//! the simulated rig ([`write_lockstep_plan`]), or any record stream ([`LogWriter`]).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use controllers::current_map::CurrentMap;
use controllers::Law;

use crate::config::DaemonConfig;
use crate::events::LogMsg;
use crate::experiment::{cycle_at, PlanSpec};
use crate::lockstep::Lockstep;
use crate::log::{LogConfig, LogSink, Logger, RunInfo};
use crate::record::{Record, Timing};

/// A log being written from a test: config and plan metadata, step markers and records.
pub struct LogWriter {
    logger: Logger,
    sink: LogSink,
}

impl LogWriter {
    /// Start a log in `dir` for a run of `config` (its TOML goes into the config metadata), with `plan`'s
    /// JSON in the experiment metadata when given.
    pub fn start(dir: &Path, config: &DaemonConfig, plan: Option<&PlanSpec>) -> anyhow::Result<LogWriter> {
        let config_toml = toml::to_string(config).context("serialising the config")?;
        let experiment_json = match plan {
            Some(p) => serde_json::to_string(p).context("serialising the plan")?,
            None => String::new(),
        };
        Self::start_raw(dir, config_toml, config.sim.period_ns, experiment_json)
    }

    /// As [`LogWriter::start`] with the metadata texts as they are (for logs with broken metadata).
    pub fn start_raw(
        dir: &Path,
        config_toml: String,
        period_ns: u64,
        experiment_json: String,
    ) -> anyhow::Result<LogWriter> {
        let cfg = LogConfig { dir: dir.to_path_buf(), prefix: "analysis".into(), ..LogConfig::default() };
        let info = RunInfo {
            config_toml,
            period_ns,
            backend: "sim-lockstep".into(),
            started_unix_ns: 1_700_000_000_000_000_000,
            experiment_json,
            experiment_toml: String::new(),
        };
        let (logger, sink) = Logger::start(&cfg, info).map_err(|e| anyhow!("starting the logger: {e}"))?;
        Ok(LogWriter { logger, sink })
    }

    /// Mark the start of step `index` at `cycle` (before that cycle's record).
    pub fn step(&self, index: usize, cycle: u64, t_ns: u64) {
        self.sink.push_waiting(LogMsg::Step { index: index as u32, cycle, t_ns });
    }

    /// Mark the end of the plan (`completed`) or its abort during step `index - 1`.
    pub fn plan_end(&self, index: usize, cycle: u64, t_ns: u64, completed: bool) {
        self.sink.push_waiting(LogMsg::PlanEnd { index: index as u32, cycle, t_ns, completed });
    }

    /// Log one cycle.
    pub fn record(&self, r: &Record) {
        self.sink.push_waiting(LogMsg::Cycle(*r, Timing { cycle: r.cycle, ..Timing::default() }));
    }

    /// Close the log; its (single) file.
    pub fn finish(self) -> anyhow::Result<PathBuf> {
        drop(self.sink);
        let stats = self.logger.finish();
        if stats.dropped > 0 || stats.lost_after_error > 0 {
            anyhow::bail!("the test log lost records ({} dropped, {} lost)", stats.dropped, stats.lost_after_error);
        }
        stats.files.first().cloned().ok_or_else(|| anyhow!("the logger wrote no file"))
    }
}

/// Run `plan` on the simulated rig of `config` in lockstep (each step's law, current map and excitation
/// switched in at its start cycle, before that cycle's sample) and log it into `dir`; the log's path.
pub fn write_lockstep_plan(dir: &Path, config: &DaemonConfig, plan: &PlanSpec) -> anyhow::Result<PathBuf> {
    let period_ns = config.sim.period_ns;
    let mut run = Lockstep::new(&config.sim, &config.cycle)?;
    let w = LogWriter::start(dir, config, Some(plan))?;
    for (i, step) in plan.steps.iter().enumerate() {
        let k = run.cycles();
        run.cycle_mut().set_law(Law::new(step.law)?);
        let mut map = CurrentMap::new(&step.current_map)?;
        run.cycle_mut().swap_current_map(&mut map);
        if let Some(e) = &step.excitation {
            run.rig_mut().set_excitation(e.clone())?;
        }
        w.step(i, k, k * period_ns);
        let end = cycle_at(step.end_s(), period_ns);
        run.run(end.saturating_sub(k), |s| w.record(s.record));
    }
    let k = run.cycles();
    w.plan_end(plan.steps.len(), k, k * period_ns, true);
    w.finish()
}

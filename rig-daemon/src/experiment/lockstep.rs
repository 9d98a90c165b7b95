//! `rig sim --experiment PLAN`: a plan on the simulated rig in lockstep (no sleeping), logged to MCAP
//! exactly as the real-time runner logs it. Per cycle the same calls in the same order as
//! `rt::run_loop`: read, apply due steps, truth, [`Cycle::step`], write, push; so a real-time run on
//! the sim rig without overruns gives the same records bit for bit (tests/experiment_runners.rs).

use std::path::PathBuf;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::{anyhow, bail, Context as _};
use hal::{Command, Rig};

use super::{PlanSpec, Schedule};
use crate::backend::Backend;
use crate::config::DaemonConfig;
use crate::cycle::Cycle;
use crate::events::{Event, EventKind, LogMsg};
use crate::log::{LogSink, LogStats, Logger, RunInfo};
use crate::record::{Record, Timing};
use crate::safety::FailCause;

/// What `rig sim` was asked to do.
#[derive(Debug, Clone, Default)]
pub struct SimOptions {
    /// Daemon config (its `[sim]`, `[cycle]` and `[log]`); `None`: the built-in defaults.
    pub config: Option<PathBuf>,
    /// The experiment plan.
    pub experiment: PathBuf,
    /// Overrides `log.dir`.
    pub log_dir: Option<PathBuf>,
    /// No progress bar.
    pub quiet: bool,
}

/// A finished lockstep run.
#[derive(Debug)]
pub struct SimOutcome {
    /// The plan that ran.
    pub plan: PlanSpec,
    /// Cycles run.
    pub cycles: u64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time, s.
    pub wall_s: f64,
    /// The logger's statistics (files written).
    pub log: LogStats,
}

/// Load config and plan and run the plan in lockstep, logging every cycle.
pub fn run(opts: &SimOptions) -> anyhow::Result<SimOutcome> {
    let (mut cfg, config_text) = match &opts.config {
        Some(p) => (DaemonConfig::load(p)?, std::fs::read_to_string(p).unwrap_or_default()),
        None => (DaemonConfig::default(), String::new()),
    };
    if cfg.backend.kind.name() != "sim" {
        bail!(
            "rig sim runs the simulated rig only; the config's backend is \"{}\" (use rig run)",
            cfg.backend.kind.name()
        );
    }
    if let Some(d) = &opts.log_dir {
        cfg.log.dir = d.clone();
    }
    cfg.validate().map_err(|e| anyhow!("config: {e}"))?;
    let (plan, plan_toml) = super::load(&opts.experiment, &cfg.cycle.current_map)?;
    let (mut backend, mut cycle) = cfg.build().map_err(|e| anyhow!("config: {e}"))?;
    let period_ns = backend.period_ns();
    let mut schedule = Schedule::new(&plan, period_ns, &cfg.cycle.limits, Some(&backend))?;
    let config_toml = toml::to_string(&cfg).unwrap_or(config_text);
    let info = RunInfo {
        config_toml,
        period_ns,
        backend: "sim-lockstep".into(),
        started_unix_ns: SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64),
        experiment_json: serde_json::to_string(&plan).context("serialising the plan")?,
        experiment_toml: plan_toml,
    };
    if !cfg.log.enabled {
        bail!("rig sim writes a log; the config has log.enabled = false");
    }
    let (logger, sink) = Logger::start(&cfg.log, info).map_err(|e| anyhow!("starting the logger: {e}"))?;
    let bar = if opts.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let b = indicatif::ProgressBar::new(schedule.end_cycle());
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:40}] {percent}%, eta {eta}")
                .expect("static template")
                .progress_chars("=> "),
        );
        b.set_message(plan.name.clone());
        b
    };
    let started = Instant::now();
    let cycles = run_cycles(&mut backend, &mut cycle, &mut schedule, &sink, cfg.cycle.limits.fail_safe_a, &|k| {
        bar.set_position(k)
    });
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    drop(sink);
    let log = logger.finish();
    if log.dropped > 0 || log.lost_after_error > 0 {
        bail!("the log is incomplete: {} records dropped, {} lost to write errors", log.dropped, log.lost_after_error);
    }
    Ok(SimOutcome { plan, cycles, sim_s: cycles as f64 * period_ns as f64 * 1e-9, wall_s, log })
}

/// The lockstep loop: every cycle of the plan, then the fail-safe current. Waits for the logger when
/// its channel is full (nothing is real-time here), so nothing is dropped.
pub fn run_cycles(
    backend: &mut Backend,
    cycle: &mut Cycle,
    schedule: &mut Schedule,
    sink: &LogSink,
    fail_safe_a: f64,
    progress: &dyn Fn(u64),
) -> u64 {
    let end = schedule.end_cycle();
    let law = *cycle.law().kind();
    let mut law_id = law.id();
    sink.push_waiting(LogMsg::Params { cycle: 0, t_ns: 0, law });
    let event = |cycle: u64, t_ns: u64, kind: EventKind| sink.push_waiting(LogMsg::Event(Event { cycle, t_ns, kind }));
    event(0, 0, EventKind::Started { realtime: false });
    let mut t_ns = 0;
    let mut write_failed = false;
    let mut hal_events = crate::hal_events::HalEvents::new(backend.period_ns());
    for k in 0..end {
        let sample = match backend.read() {
            Ok(s) => {
                t_ns = s.t_ns;
                Some(s)
            }
            Err(e) => {
                if let Some(ev) = hal_events.error(k, e) {
                    event(k, t_ns, ev);
                }
                None
            }
        };
        while let Some(ev) = backend.take_fault_event() {
            event(k, t_ns, ev);
        }
        if let Some(law) = schedule.apply_due(k, t_ns, cycle, backend, &mut |m| {
            sink.push_waiting(m);
        }) {
            law_id = law.id();
        }
        let truth = backend.truth_states(t_ns);
        // As the RT loop: after a failed write, fail-safe until a write succeeds.
        let external = write_failed.then_some(FailCause::HalError);
        let o = cycle.step(sample.as_ref(), truth.as_ref(), external);
        write_failed = false;
        if let Err(e) = backend.write(&Command { current: o.current_a, shaker: None }) {
            write_failed = true;
            if let Some(ev) = hal_events.error(k, e) {
                event(k, t_ns, ev);
            }
        }
        if let Some(ev) = hal_events.end_cycle() {
            event(k, t_ns, ev);
        }
        if let Some(ev) = o.event {
            event(k, t_ns, EventKind::Safety(ev));
        }
        let mut record = Record::new(k, sample.as_ref(), law_id, &o, external);
        record.write_failed = write_failed;
        sink.push_waiting(LogMsg::Cycle(record, Timing { cycle: k, ..Timing::default() }));
        if k % 20_000 == 0 {
            progress(k);
        }
    }
    let completed = schedule.applied() == schedule.len();
    sink.push_waiting(LogMsg::PlanEnd { index: schedule.applied() as u32, cycle: end, t_ns, completed });
    let _ = backend.write(&Command { current: fail_safe_a, shaker: None });
    event(end, t_ns, EventKind::Stopping { signal: 0 });
    end
}

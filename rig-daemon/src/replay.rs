//! `rig replay LOG.mcap`: feed a log's samples through the cycle again (design.md, runner 3).
//!
//! The cycle is rebuilt from the log's own "config" metadata, experiment steps are applied at the
//! cycles their `/rig/experiment` markers name, law changes at their `/rig/params` cycles, and each
//! logged cycle is re-run with what the runner gave it: the sample (or no sample when the HAL read
//! failed), the true states for `signs = "truth"` runs (logged as the states the law used) and the
//! fail-safe the runner forced (overrun policy). With the logged law every current command must come
//! out bit for bit the same; with another law (`--law`, `--set`) the new commands are what that law
//! would have done on the same samples. Streams the file: memory does not grow with the log.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context as _};
use controllers::{Law, LawKind};
use hal::{FrameInfo, Sample, Signal};
use serde::Serialize;

use crate::config::DaemonConfig;
use crate::cycle::{Cycle, SignSource};
use crate::events::{Event, EventKind, LogMsg};
use crate::experiment::{PlanSpec, Schedule};
use crate::log::{LogConfig, LogItem, LogReader, LogSink, Logger, RunInfo, StepPhase};
use crate::record::{Record, Timing};

/// What to replay and how.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// The log.
    pub log: PathBuf,
    /// Replace the law (default: the logged one, changes included).
    pub law: Option<LawKind>,
    /// Parameter overrides applied to the law (logged or `law`).
    pub set: Vec<(String, f64)>,
    /// Write the replayed cycles to this MCAP file.
    pub out: Option<PathBuf>,
}

/// The first cycle whose replayed command differs from the log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Mismatch {
    /// Cycle index.
    pub cycle: u64,
    /// Logged current, A.
    pub logged_a: f64,
    /// Replayed current, A.
    pub replayed_a: f64,
}

/// What a replay found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The log replayed.
    pub log: PathBuf,
    /// The law replayed when overridden (`None`: the logged laws).
    pub law: Option<String>,
    /// Cycles re-run.
    pub cycles: u64,
    /// Cycles whose current command is bit-identical to the log's.
    pub identical: u64,
    /// Cycles whose law output (branch, fraction, requested current, fail-safe cause) is identical too.
    pub identical_decisions: u64,
    /// The first differing cycle.
    pub first_mismatch: Option<Mismatch>,
    /// Largest |replayed - logged| current, A.
    pub max_abs_diff_a: f64,
    /// Mean |replayed - logged| current, A.
    pub mean_abs_diff_a: f64,
    /// Experiment steps applied.
    pub steps_applied: usize,
    /// Cycles the runner skipped (overruns), seen as gaps explained by `/rig/timing`.
    pub skipped_cycles: u64,
    /// Gaps that skipped deadlines do not explain (records lost to log drops or write errors): after
    /// the first, the estimator's memory differs and the comparison is no longer meaningful.
    pub unexplained_gaps: u64,
    /// Warnings (truncation, gaps).
    pub warnings: Vec<String>,
    /// The replayed log, if written.
    pub out: Option<PathBuf>,
}

impl ReplayReport {
    /// True when every command matched.
    pub fn all_identical(&self) -> bool {
        self.cycles > 0 && self.identical == self.cycles
    }

    /// The terminal summary.
    pub fn text(&self) -> String {
        let mut s = String::new();
        let law = self.law.as_deref().unwrap_or("as logged");
        s += &format!("replay of {} (law: {law})\n", self.log.display());
        s += &format!(
            "  cycles {}, identical commands {} ({:.4} %), identical decisions {}\n",
            self.cycles,
            self.identical,
            100.0 * self.identical as f64 / self.cycles.max(1) as f64,
            self.identical_decisions
        );
        s += &format!(
            "  steps applied {}, skipped deadlines {}, unexplained gaps {}\n",
            self.steps_applied, self.skipped_cycles, self.unexplained_gaps
        );
        match &self.first_mismatch {
            None => s += "  every current command is bit-identical to the log\n",
            Some(m) => {
                s += &format!(
                    "  first difference at cycle {}: logged {} A, replayed {} A; max |diff| {:.6} A, mean {:.6} A\n",
                    m.cycle, m.logged_a, m.replayed_a, self.max_abs_diff_a, self.mean_abs_diff_a
                )
            }
        }
        for w in &self.warnings {
            s += &format!("  warning: {w}\n");
        }
        if let Some(p) = &self.out {
            s += &format!("  replayed log: {}\n", p.display());
        }
        s
    }
}

/// The sample a record was made from (`None` when the read failed).
pub fn sample_of(r: &Record) -> Option<Sample> {
    if r.read_failed {
        return None;
    }
    let sig = |value: f64, status| Signal { value, status };
    Some(Sample {
        t_ns: r.t_ns,
        a_base: sig(r.a_base, r.status[0]),
        a_mass: sig(r.a_mass, r.status[1]),
        x_rel: sig(r.x_rel, r.status[2]),
        force: sig(r.force, r.status[3]),
        a_unsprung: sig(r.a_unsprung, r.a_unsprung_status),
        frame: (r.frame_counter.is_some() || r.sync_latency_ns.is_some())
            .then_some(FrameInfo { counter: r.frame_counter, sync_latency_ns: r.sync_latency_ns }),
    })
}

struct Setup {
    cycle: Cycle,
    schedule: Option<Schedule>,
    signs: SignSource,
    law_override: Option<Law>,
    writer: Option<(Logger, LogSink)>,
}

/// Replay `opts.log`.
pub fn replay(opts: &ReplayOptions) -> anyhow::Result<ReplayReport> {
    let reader = LogReader::open(&opts.log)?;
    let mut rep = ReplayReport {
        log: opts.log.clone(),
        law: None,
        cycles: 0,
        identical: 0,
        identical_decisions: 0,
        first_mismatch: None,
        max_abs_diff_a: 0.0,
        mean_abs_diff_a: 0.0,
        steps_applied: 0,
        skipped_cycles: 0,
        unexplained_gaps: 0,
        warnings: Vec::new(),
        out: None,
    };
    let mut config: Option<(String, u64)> = None;
    let mut plan: Option<(PlanSpec, String)> = None;
    let mut setup: Option<Setup> = None;
    let mut topics = Vec::new();
    let mut sum_diff = 0.0;
    let (mut prev_cycle, mut missed_before, mut last_missed): (Option<u64>, u64, u64) = (None, 0, 0);
    let mut law_id = 0u8;
    for item in reader {
        match item? {
            LogItem::Channel { topic, .. } => topics.push(topic),
            LogItem::Metadata { name, map } if name == "config" && config.is_none() => {
                let text = map.get("config_toml").cloned().unwrap_or_default();
                let period = map.get("period_ns").and_then(|v| v.parse().ok()).unwrap_or(0);
                config = Some((text, period));
            }
            LogItem::Metadata { name, map } if name == "experiment" && plan.is_none() => {
                let json = map.get("plan_json").map(String::as_str).unwrap_or("");
                let spec: PlanSpec = serde_json::from_str(json)
                    .with_context(|| format!("{}: the experiment metadata does not parse", opts.log.display()))?;
                plan = Some((spec, map.get("plan_toml").cloned().unwrap_or_default()));
            }
            LogItem::Step(step) => {
                if setup.is_none() {
                    // Built once, before the first message that needs it (not eagerly per message).
                    setup = Some(build(opts, config.as_ref(), plan.as_ref(), &mut rep)?);
                }
                let Some(s) = setup.as_mut() else { unreachable!("just built") };
                if step.phase == StepPhase::Start {
                    match s.schedule.as_mut() {
                        Some(sched) if step.index < sched.len() => {
                            let applied = sched.apply(step.index, &mut s.cycle, None);
                            rep.steps_applied += 1;
                            if let Some(l) = s.law_override {
                                s.cycle.set_law(l);
                            } else if let Some(law) = applied.law_changed {
                                law_id = law.id();
                            }
                            if let Some((_, sink)) = &s.writer {
                                sink.push_waiting(LogMsg::Step {
                                    index: step.index as u32,
                                    cycle: step.cycle,
                                    t_ns: step.t_ns,
                                });
                            }
                        }
                        _ => bail!(
                            "{}: /rig/experiment names step {} but the log's plan has no such step",
                            opts.log.display(),
                            step.index
                        ),
                    }
                } else if let Some((_, sink)) = &s.writer {
                    let completed = step.phase == StepPhase::End;
                    sink.push_waiting(LogMsg::PlanEnd {
                        index: step.index as u32,
                        cycle: step.cycle,
                        t_ns: step.t_ns,
                        completed,
                    });
                }
            }
            LogItem::Params(p) => {
                if setup.is_none() {
                    // Built once, before the first message that needs it (not eagerly per message).
                    setup = Some(build(opts, config.as_ref(), plan.as_ref(), &mut rep)?);
                }
                let Some(s) = setup.as_mut() else { unreachable!("just built") };
                if s.law_override.is_none() && s.cycle.law().kind() != &p.law {
                    s.cycle.set_law(Law::new(p.law).map_err(|e| anyhow!("{}: logged law: {e}", opts.log.display()))?);
                    law_id = p.law.id();
                }
            }
            LogItem::Timing(t) => last_missed = t.missed,
            LogItem::State(r) => {
                if setup.is_none() {
                    // Built once, before the first message that needs it (not eagerly per message).
                    setup = Some(build(opts, config.as_ref(), plan.as_ref(), &mut rep)?);
                }
                let Some(s) = setup.as_mut() else { unreachable!("just built") };
                if rep.cycles == 0 {
                    law_id = s.cycle.law().kind().id();
                }
                // A gap must be the deadlines the previous cycle skipped: the growth of the running
                // `missed` count in its /rig/timing message (logged right after its state).
                if let Some(pc) = prev_cycle {
                    let expected = pc + 1 + last_missed.saturating_sub(missed_before);
                    if r.cycle != expected {
                        rep.unexplained_gaps += 1;
                        if rep.unexplained_gaps == 1 {
                            rep.warnings.push(format!(
                                "records missing before cycle {} (expected {expected}): lost to log drops or write \
                                 errors; the replay's estimator memory differs from there on",
                                r.cycle
                            ));
                        }
                    }
                    rep.skipped_cycles += r.cycle.saturating_sub(pc + 1);
                }
                prev_cycle = Some(r.cycle);
                missed_before = last_missed;
                let sample = sample_of(&r);
                let truth = (s.signs == SignSource::Truth && !r.read_failed).then_some(r.states);
                let o = s.cycle.step(sample.as_ref(), truth.as_ref(), r.external_fault);
                rep.cycles += 1;
                let same = o.current_a.to_bits() == r.current_a.to_bits();
                if same {
                    rep.identical += 1;
                } else if rep.first_mismatch.is_none() {
                    rep.first_mismatch =
                        Some(Mismatch { cycle: r.cycle, logged_a: r.current_a, replayed_a: o.current_a });
                }
                if same
                    && o.fail_safe == r.fail_safe
                    && o.demand.branch == r.branch
                    && o.demand.fraction.to_bits() == r.fraction.to_bits()
                    && o.requested_a.to_bits() == r.requested_a.to_bits()
                {
                    rep.identical_decisions += 1;
                }
                let d = (o.current_a - r.current_a).abs();
                if d.is_finite() {
                    sum_diff += d;
                    rep.max_abs_diff_a = rep.max_abs_diff_a.max(d);
                }
                if let Some((_, sink)) = &s.writer {
                    if let Some(ev) = o.event {
                        sink.push_waiting(LogMsg::Event(Event {
                            cycle: r.cycle,
                            t_ns: r.t_ns,
                            kind: EventKind::Safety(ev),
                        }));
                    }
                    let id = s.law_override.map_or(law_id, |l| l.kind().id());
                    let new = Record::new(r.cycle, sample.as_ref(), id, &o, r.external_fault);
                    sink.push_waiting(LogMsg::Cycle(new, Timing { cycle: r.cycle, ..Timing::default() }));
                }
            }
            LogItem::Truncated(why) => rep.warnings.push(format!("the log is truncated ({why}); replayed up to there")),
            _ => {}
        }
    }
    if rep.cycles == 0 {
        if !topics.iter().any(|t| t == "/rig/state") {
            bail!(
                "{}: no /rig/state messages: not a rig log (its topics: {})",
                opts.log.display(),
                if topics.is_empty() { "none".to_string() } else { topics.join(", ") }
            );
        }
        bail!("{}: the log has no cycles to replay", opts.log.display());
    }
    rep.mean_abs_diff_a = sum_diff / rep.cycles as f64;
    if let (Some(Setup { writer: Some((logger, sink)), .. }), Some(out)) = (setup, &opts.out) {
        drop(sink);
        let stats = logger.finish();
        if stats.dropped > 0 || stats.write_errors > 0 {
            bail!("writing {}: {} records dropped, {} write errors", out.display(), stats.dropped, stats.write_errors);
        }
        match stats.files.as_slice() {
            [one] => {
                std::fs::rename(one, out).with_context(|| format!("moving {} to {}", one.display(), out.display()))?;
                rep.out = Some(out.clone());
            }
            many => rep.out = many.first().cloned(),
        }
    }
    Ok(rep)
}

/// Build the cycle (and plan schedule, output log) from the log's metadata, once, before the first
/// message that needs it.
fn build(
    opts: &ReplayOptions,
    config: Option<&(String, u64)>,
    plan: Option<&(PlanSpec, String)>,
    rep: &mut ReplayReport,
) -> anyhow::Result<Setup> {
    let path = &opts.log;
    let Some((text, period_ns)) = config else {
        bail!(
            "{}: no \"config\" metadata record before the first cycle: not a rig log, or cut inside its header",
            path.display()
        );
    };
    let cfg = DaemonConfig::parse(text, Path::new("the log's config"))
        .map_err(|e| anyhow!("{}: the logged config does not parse: {e}", path.display()))?;
    let (_backend, mut cycle) = cfg.build().map_err(|e| anyhow!("{}: the logged config: {e}", path.display()))?;
    let period_ns = if *period_ns > 0 { *period_ns } else { cfg.period_ns() };
    let schedule = match plan {
        Some((spec, _)) => Some(Schedule::new(spec, period_ns, &cfg.cycle.limits, None)?),
        None => None,
    };
    let mut law_override = None;
    if opts.law.is_some() || !opts.set.is_empty() {
        let mut law = opts.law.unwrap_or(*cycle.law().kind());
        for (k, v) in &opts.set {
            law = law.with_param(k, *v).map_err(|e| anyhow!("--set {k}={v}: {e}"))?;
        }
        let l = Law::new(law).map_err(|e| anyhow!("--law: {e}"))?;
        cycle.set_law(l);
        law_override = Some(l);
        rep.law = Some(crate::experiment::law_label(&law));
    }
    let writer = match &opts.out {
        None => None,
        Some(out) => {
            let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new(".")).to_path_buf();
            // Written under a temporary name next to `out`, renamed once closed.
            let stem = out.file_stem().and_then(|s| s.to_str()).unwrap_or("replay").to_string();
            let log_cfg = LogConfig { dir, prefix: format!(".{stem}.partial"), ..LogConfig::default() };
            let info = RunInfo {
                config_toml: text.clone(),
                period_ns,
                backend: format!("replay of {}", path.display()),
                started_unix_ns: 0,
                experiment_json: plan.map(|(p, _)| serde_json::to_string(p)).transpose()?.unwrap_or_default(),
                experiment_toml: plan.map(|(_, t)| t.clone()).unwrap_or_default(),
            };
            let (logger, sink) = Logger::start(&log_cfg, info).map_err(|e| anyhow!("--out {}: {e}", out.display()))?;
            sink.push_waiting(LogMsg::Params { cycle: 0, t_ns: 0, law: *cycle.law().kind() });
            Some((logger, sink))
        }
    };
    Ok(Setup { cycle, schedule, signs: cfg.cycle.signs, law_override, writer })
}

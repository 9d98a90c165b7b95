//! The streaming pass: log items in file order in, one [`StepReport`] per step out.
//!
//! Steps are delimited by `/rig/experiment` markers (a Start marker comes just before the record of
//! the cycle it starts at). Each step's analyser is built at its first record, when its start time is
//! known. A small ring of recent force samples is kept across step boundaries for the current steps'
//! F0 window. Nothing else outlives a step.

use std::collections::VecDeque;
use std::path::Path;

use sim_hal::Excitation;

use super::context::LogContext;
use super::curves::{curves, response_summary};
use super::report::{AnalysisReport, StepKind, StepReport, SCHEMA};
use super::response::{straight_stroke, ForceSample, ResponseAnalyzer, ResponseSetup, RING_S};
use super::sine::{SineAnalyzer, SineSetup};
use super::stats::{fresh, StatsAcc};
use super::{AnalyzeError, AnalyzeOptions};
use crate::experiment::{cycle_at, StepAnalysis, StepSpec};
use crate::log::{LogError, LogItem, LoggedStep, StepPhase};
use crate::record::Record;

/// Force traces kept for plots, at most.
const MAX_TRACES: usize = 400;
/// Settling of a plan-less log's sine, s.
const PLAIN_RUN_SETTLE_S: f64 = 2.0;

/// How a step's records ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum End {
    /// The next step started, or the plan ended.
    Planned,
    /// The run stopped during the step.
    Aborted,
    /// The file ends (cleanly or truncated).
    Eof,
}

enum Analysis {
    Sine(Box<SineAnalyzer>),
    Response(Box<ResponseAnalyzer>),
    /// The step's spec cannot be analysed (a hand-edited or damaged plan): why.
    Invalid(String),
    None,
}

struct Active {
    spec: StepSpec,
    kind: StepKind,
    /// Cycle at which the step is planned to end (the next step's first cycle).
    end_cycle: Option<u64>,
    first: Option<(u64, u64)>,
    stats: StatsAcc,
    analysis: Analysis,
}

struct Driver<'a> {
    path: &'a Path,
    opts: &'a AnalyzeOptions,
    ctx: LogContext,
    warnings: Vec<String>,
    topics: Vec<String>,
    records: u64,
    analysed: u64,
    outside: u64,
    truncated: bool,
    ring: VecDeque<ForceSample>,
    /// The excitation in force and the sample time it was switched in at.
    running: Option<(Excitation, u64)>,
    plan0_cycle: Option<u64>,
    markers: u64,
    active: Option<Active>,
    steps: Vec<StepReport>,
    traces: usize,
    plan_over: bool,
    max_index_seen: Option<usize>,
}

/// Analyse a stream of log items (what [`crate::log::LogReader`] yields).
pub(crate) fn analyze_items(
    path: &Path,
    items: impl Iterator<Item = Result<LogItem, LogError>>,
    opts: &AnalyzeOptions,
) -> Result<AnalysisReport, AnalyzeError> {
    let mut d = Driver {
        path,
        opts,
        ctx: LogContext::default(),
        warnings: Vec::new(),
        topics: Vec::new(),
        records: 0,
        analysed: 0,
        outside: 0,
        truncated: false,
        ring: VecDeque::new(),
        running: None,
        plan0_cycle: None,
        markers: 0,
        active: None,
        steps: Vec::new(),
        traces: 0,
        plan_over: false,
        max_index_seen: None,
    };
    for item in items {
        match item {
            Err(e) if d.records == 0 => return Err(e.into()),
            Err(e) => {
                // A message that does not decode in an intact chunk: keep what came before it.
                d.truncated = true;
                d.warnings.push(format!("the log cannot be read past a point ({e}); analysed up to there"));
                break;
            }
            Ok(LogItem::State(r)) => d.record(&r),
            Ok(LogItem::Step(s)) => d.marker(&s),
            Ok(LogItem::Metadata { name, map }) => d.ctx.metadata(path, &name, &map, &mut d.warnings),
            Ok(LogItem::Channel { topic, .. }) => {
                if !d.topics.contains(&topic) {
                    d.topics.push(topic);
                }
            }
            Ok(LogItem::Truncated(why)) => {
                d.truncated = true;
                d.warnings.push(format!("the log is truncated ({why}): analysed up to its last complete chunk"));
            }
            Ok(_) => {}
        }
    }
    d.finish()
}

impl Driver<'_> {
    fn period_ns(&self) -> u64 {
        if self.ctx.period_ns > 0 {
            self.ctx.period_ns
        } else {
            500_000
        }
    }

    fn marker(&mut self, m: &LoggedStep) {
        self.markers += 1;
        match m.phase {
            StepPhase::Start => {
                self.close(End::Planned);
                self.start(m);
            }
            StepPhase::End => {
                self.close(End::Planned);
                self.plan_over = true;
            }
            StepPhase::Aborted => {
                self.close(End::Aborted);
                self.plan_over = true;
                self.warnings.push(format!(
                    "the run stopped during step {} (the plan has {} steps)",
                    m.index.saturating_sub(1),
                    m.steps
                ));
            }
        }
    }

    fn start(&mut self, m: &LoggedStep) {
        self.max_index_seen = Some(self.max_index_seen.map_or(m.index, |i| i.max(m.index)));
        let spec = match self.ctx.plan.as_ref().and_then(|p| p.steps.get(m.index)) {
            Some(s) => s.clone(),
            None => {
                if self.ctx.plan.is_some() {
                    self.warnings.push(format!("step marker {} is not in the logged plan", m.index));
                }
                StepSpec {
                    index: m.index,
                    block: String::new(),
                    label: m.label.clone(),
                    law: controllers::LawKind::Passive { fraction: 1.0 },
                    current_map: controllers::current_map::CurrentMapConfig::Linear { i_max_a: f64::NAN },
                    excitation: None,
                    start_s: f64::NAN,
                    duration_s: f64::NAN,
                    settle_s: 0.0,
                    analysis: StepAnalysis::None,
                }
            }
        };
        if let Some(e) = &spec.excitation {
            self.running = Some((e.clone(), m.t_ns));
        }
        let period = self.period_ns();
        let plan0 =
            *self.plan0_cycle.get_or_insert_with(|| m.cycle.saturating_sub(cycle_at(spec.start_s.max(0.0), period)));
        let end_cycle = spec.end_s().is_finite().then(|| plan0.saturating_add(cycle_at(spec.end_s(), period)));
        if self.opts.step.is_some_and(|n| n != m.index) {
            return;
        }
        self.open(spec, end_cycle);
    }

    fn open(&mut self, spec: StepSpec, end_cycle: Option<u64>) {
        let kind = match spec.analysis {
            StepAnalysis::Sine { .. } => StepKind::Sine,
            StepAnalysis::CurrentStep { .. } => StepKind::CurrentStep,
            StepAnalysis::None => StepKind::None,
        };
        self.active =
            Some(Active { spec, kind, end_cycle, first: None, stats: StatsAcc::default(), analysis: Analysis::None });
    }

    /// A plan-less log is one step: a sine if the config's excitation is one.
    fn open_whole_log(&mut self, r: &Record) {
        let (analysis, law, map, exc) = match &self.ctx.config {
            Some(c) => {
                let a = match c.sim.excitation {
                    Excitation::Sine { amplitude_m, freq_hz } => {
                        StepAnalysis::Sine { freq_hz, amplitude_m, spectrum: false }
                    }
                    _ => StepAnalysis::None,
                };
                (a, c.cycle.law, c.cycle.current_map.clone(), Some(c.sim.excitation.clone()))
            }
            None => {
                self.warnings.push("the log has no config metadata: basic statistics only".into());
                (
                    StepAnalysis::None,
                    controllers::LawKind::Passive { fraction: 1.0 },
                    controllers::current_map::CurrentMapConfig::Linear { i_max_a: f64::NAN },
                    None,
                )
            }
        };
        self.running = exc.map(|e| (e, r.t_ns));
        let spec = StepSpec {
            index: 0,
            block: String::new(),
            label: "whole log".into(),
            law,
            current_map: map,
            excitation: None,
            start_s: 0.0,
            duration_s: f64::INFINITY,
            settle_s: PLAIN_RUN_SETTLE_S,
            analysis,
        };
        self.max_index_seen = Some(0);
        if self.opts.step.is_none_or(|n| n == 0) {
            self.open(spec, None);
        }
    }

    fn record(&mut self, r: &Record) {
        self.records += 1;
        if self.records == 1 && !self.ctx.saw_plan && self.markers == 0 {
            self.open_whole_log(r);
        }
        let sample: ForceSample = (r.t_ns, r.force, fresh(r.status[3], r.force));
        if self.active.is_some() {
            self.analysed += 1;
            if self.active.as_ref().is_some_and(|a| a.first.is_none()) {
                self.begin_analysis(r);
            }
            if let Some(a) = self.active.as_mut() {
                a.stats.push(r);
                match &mut a.analysis {
                    Analysis::Sine(s) => s.push(r),
                    Analysis::Response(x) => {
                        if !x.done() {
                            x.push(sample);
                        }
                    }
                    Analysis::Invalid(_) | Analysis::None => {}
                }
            }
        } else if self.ctx.saw_plan && (self.markers == 0 || self.plan_over) {
            self.outside += 1;
        }
        // Bounded whatever the metadata claims the period is.
        let cap = ((RING_S / self.ctx.period_s()).ceil() as usize).clamp(1, 100_000) + 1;
        while self.ring.len() >= cap.max(1) {
            self.ring.pop_front();
        }
        self.ring.push_back(sample);
    }

    /// At the step's first record: build its analyser.
    fn begin_analysis(&mut self, r: &Record) {
        let period_s = self.ctx.period_s();
        let period_ns = self.period_ns();
        let fnat = self.ctx.natural_freq_hz();
        let ideal = self.ctx.ideal_damper();
        let keep = self.opts.keep_traces && self.traces < MAX_TRACES;
        let Some(a) = self.active.as_mut() else { return };
        a.first = Some((r.cycle, r.t_ns));
        a.analysis = match a.spec.analysis {
            StepAnalysis::Sine { freq_hz, amplitude_m, .. }
                if !(freq_hz > 0.0 && freq_hz * period_s <= 0.25 && amplitude_m > 0.0 && amplitude_m.is_finite()) =>
            {
                Analysis::Invalid(format!(
                    "the plan's sine ({freq_hz} Hz, {amplitude_m} m) cannot be analysed at a {period_s} s period: \
                     it needs a positive amplitude and 0 < f <= a quarter of the control rate"
                ))
            }
            StepAnalysis::Sine { freq_hz, amplitude_m, spectrum } => {
                let quadrant_zetas = ideal.and_then(|(zeta_max, d_imax)| {
                    let map_imax = a.spec.i_max_a();
                    if !(map_imax.is_finite() && d_imax > 0.0) {
                        return None;
                    }
                    let scale = zeta_max * (map_imax / d_imax).min(1.0);
                    a.spec.law.quadrant_fractions().map(|q| q.map(|f| f * scale))
                });
                Analysis::Sine(Box::new(SineAnalyzer::new(SineSetup {
                    freq_hz,
                    amplitude_m,
                    settle_s: a.spec.settle_s,
                    spectrum,
                    natural_freq_hz: fnat,
                    period_s,
                    start_t_ns: r.t_ns,
                    end_cycle: a.end_cycle,
                    quadrant_zetas,
                })))
            }
            StepAnalysis::CurrentStep { from_a, to_a } => {
                let end_ns =
                    a.end_cycle.map(|e| r.t_ns.saturating_add(e.saturating_sub(r.cycle).saturating_mul(period_ns)));
                let stroke_ns = self.running.as_ref().and_then(|(e, t_exc)| {
                    let tau = r.t_ns.checked_sub(*t_exc)? as f64 * 1e-9;
                    let (s0, s1) = straight_stroke(e, tau)?;
                    let ns = |s: f64| t_exc.saturating_add((s * 1e9).round() as u64);
                    Some((ns(s0), ns(s1)))
                });
                self.traces += keep as usize;
                let setup =
                    ResponseSetup { from_a, to_a, t0_ns: r.t_ns, period_s, end_ns, stroke_ns, keep_trace: keep };
                Analysis::Response(Box::new(ResponseAnalyzer::new(setup, self.ring.iter().copied())))
            }
            StepAnalysis::None => Analysis::None,
        };
    }

    /// The active step's records are over.
    fn close(&mut self, how: End) {
        let Some(a) = self.active.take() else { return };
        let period_s = self.ctx.period_s();
        let idx = a.spec.index;
        let complete = match how {
            End::Planned => true,
            End::Aborted => false,
            End::Eof => a.end_cycle.is_none() && !self.truncated,
        };
        let mut error = None;
        let (mut sine, mut current_step) = (None, None);
        let mut step_warnings = Vec::new();
        if a.first.is_none() {
            error = Some("no records in the step (the runner skipped it, or the log ends at its start)".to_string());
        } else {
            match &a.analysis {
                Analysis::Sine(s) => match s.finish() {
                    Ok((res, w)) => {
                        sine = Some(res);
                        step_warnings = w;
                    }
                    Err(e) => error = Some(e),
                },
                Analysis::Response(x) => match x.finish() {
                    Ok((res, w)) => {
                        current_step = Some(res);
                        step_warnings = w;
                    }
                    Err(e) => error = Some(e),
                },
                Analysis::Invalid(why) => error = Some(why.clone()),
                Analysis::None => {}
            }
        }
        let stats = a.stats.finish(period_s);
        if !complete && a.end_cycle.is_some() {
            let planned = a.spec.duration_s;
            self.warnings.push(format!(
                "step {idx} ({}): cut short after {:.3} s of its {planned:.3} s",
                a.spec.label, stats.duration_s
            ));
        }
        if stats.missing_cycles > 0 {
            step_warnings.push(format!(
                "{} cycles missing from the log (deadlines skipped by overruns, or dropped records)",
                stats.missing_cycles
            ));
        }
        if let Some(e) = &error {
            if a.kind != StepKind::None {
                step_warnings.push(e.clone());
            }
        }
        for w in step_warnings {
            self.warnings.push(format!("step {idx} ({}): {w}", a.spec.label));
        }
        let i_max = a.spec.i_max_a();
        self.steps.push(StepReport {
            index: idx,
            label: a.spec.label.clone(),
            block: a.spec.block.clone(),
            law: Some(a.spec.law),
            i_max_a: i_max.is_finite().then_some(i_max),
            kind: a.kind,
            start_cycle: a.first.map_or(0, |f| f.0),
            start_s: a.first.map_or(0.0, |f| f.1 as f64 * 1e-9),
            complete,
            stats,
            sine,
            current_step,
            error,
        });
    }

    fn finish(mut self) -> Result<AnalysisReport, AnalyzeError> {
        if self.records == 0 {
            return Err(AnalyzeError::NoState { path: self.path.to_path_buf(), topics: self.topics });
        }
        self.close(End::Eof);
        let plan_steps = match &self.ctx.plan {
            Some(p) => p.steps.len(),
            None if self.ctx.saw_plan => self.max_index_seen.map_or(0, |i| i + 1),
            None => 1,
        };
        if let Some(n) = self.opts.step {
            if n >= plan_steps.max(self.max_index_seen.map_or(0, |i| i + 1)) {
                return Err(AnalyzeError::NoSuchStep { path: self.path.to_path_buf(), step: n, steps: plan_steps });
            }
            if self.steps.is_empty() {
                self.warnings.push(format!("step {n} is not in this log (it ends before the step starts)"));
            }
        }
        if self.ctx.saw_plan && self.markers == 0 {
            self.warnings.push(
                "the log has an experiment plan but no step markers (a later file of a rotated log?): nothing \
                 analysed per step"
                    .into(),
            );
        } else if self.outside > 0 && self.opts.step.is_none() {
            self.warnings
                .push(format!("{} records outside the plan's steps (before its start or after its end)", self.outside));
        }
        if !self.ctx.saw_config {
            self.warnings.push("the log has no config metadata".into());
        }
        let curves = curves(&self.steps);
        let response_times = response_summary(&self.steps);
        Ok(AnalysisReport {
            schema: SCHEMA,
            path: self.path.display().to_string(),
            plan: self.ctx.plan.as_ref().map(|p| p.name.clone()),
            plan_steps,
            backend: self.ctx.backend.clone(),
            period_ns: self.ctx.period_ns,
            natural_freq_hz: self.ctx.natural_freq_hz(),
            damper: self.ctx.damper_name(),
            records: self.records,
            records_analysed: self.analysed,
            truncated: self.truncated,
            warnings: self.warnings,
            steps: self.steps,
            curves,
            response_times,
        })
    }
}

//! The real-time runner (design.md, "The cycle" and "Timing and overruns").
//!
//! One dedicated thread, set up by [`os::setup`] (SCHED_FIFO, CPU, mlockall, pre-faulted stack,
//! /dev/cpu_dma_latency), runs [`run_loop`]: deadlines D_k = t0 + k T on CLOCK_MONOTONIC, slept to with
//! clock_nanosleep(TIMER_ABSTIME); per cycle the same calls in the same order as the lockstep runner
//! (read, [`Cycle::step`], write), then the cycle's record and timing go to the logger through
//! [`LogSink::push`]. A cycle that ends after the next deadline is an overrun: the deadlines it missed
//! are skipped (k jumps, the phase stays on the grid), a simulated rig is advanced over them
//! ([`Backend::skip`]) and the policy of [`overrun`] decides about fail-safe and stopping.
//!
//! The loop allocates nothing, takes no lock and does no I/O: everything it keeps (histograms, counts,
//! the first overruns) is allocated before the first cycle; the main thread reads its progress from
//! atomics in [`Shared`] (tests/run_alloc.rs checks the allocation claim with a counting allocator).
//! [`daemon`] is the process around it: config, signals, logger, sd_notify, summary.

pub mod clock;
pub mod daemon;
pub mod mailbox;
pub mod os;
pub mod overrun;

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::Arc;

use hal::{Command, Rig};

use crate::backend::Backend;
use crate::config::OverrunConfig;
use crate::cycle::Cycle;
use crate::events::{Event, EventKind, LogMsg};
use crate::experiment::Schedule;
use crate::histogram::Histogram;
use crate::log::LogSink;
use crate::record::{Record, Timing};
use crate::safety::{FailCause, SafetyEvent};
use controllers::Law;
use mailbox::{Mailbox, RtRequest};
use overrun::{missed_deadlines, OverrunPolicy};

/// Loop states published in [`Shared::state`].
pub mod state {
    /// Setting up (before the first cycle).
    pub const SETUP: u8 = 0;
    /// Running normally.
    pub const RUNNING: u8 = 1;
    /// Running, holding the overrun fail-safe.
    pub const OVERRUN_FAIL_SAFE: u8 = 2;
    /// Stopped by the overrun policy (the watchdog is no longer fed).
    pub const STOPPED_BY_POLICY: u8 = 3;
    /// Finished (signal or duration).
    pub const DONE: u8 = 4;
}

/// What the RT thread and the main thread share: atomics only.
#[derive(Debug, Default)]
pub struct Shared {
    /// Set to a signal number (or any non-zero value) to stop the loop at its next cycle.
    pub stop: Arc<AtomicUsize>,
    /// Deadline index of the next cycle (advances by 1 + missed per cycle).
    pub progress: AtomicU64,
    /// Cycles executed.
    pub executed: AtomicU64,
    /// Overruns so far.
    pub overruns: AtomicU64,
    /// One of [`state`].
    pub state: AtomicU8,
    /// Set by the control socket's `fail-safe`, cleared by `clear-fail-safe`: the loop holds the
    /// fail-safe current (`FailCause::Operator`) while set.
    pub operator_fail_safe: AtomicBool,
    /// Law id in force (published each cycle).
    pub law_id: AtomicU8,
    /// The last command written, A, as f64 bits.
    pub current_bits: AtomicU64,
    /// The fail-safe cause of the last cycle (`FailCause as u8`, 0 = none).
    pub fail_safe_cause: AtomicU8,
    /// One of [`experiment`]: whether a plan runs and who started it.
    pub experiment: AtomicU8,
    /// Steps of the running plan applied so far (the current step is this minus one).
    pub experiment_step: AtomicU32,
    /// Steps in the running plan.
    pub experiment_steps: AtomicU32,
}

/// Experiment states published in [`Shared::experiment`].
pub mod experiment {
    /// No plan runs.
    pub const NONE: u8 = 0;
    /// The run's own plan (`rig run --experiment`); the run ends with it.
    pub const RUN_PLAN: u8 = 1;
    /// A plan started from the control socket; the rig goes back to its state before it at the end.
    pub const SOCKET: u8 = 2;
}

/// Called on the RT thread after every cycle with the number of cycles executed (instrumentation
/// and tests; a plain function pointer so calling it cannot allocate).
pub type CycleHook = fn(u64);

/// How the loop runs.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Stop once this many deadlines have elapsed (None: until `Shared::stop`).
    pub max_deadlines: Option<u64>,
    /// The overrun policy.
    pub overrun: OverrunConfig,
    /// Stop after this many consecutive cycles with a HAL error (0 = never).
    pub hal_stop_after: u64,
    /// The fail-safe current written last, A.
    pub fail_safe_a: f64,
    /// Whether the thread runs with SCHED_FIFO (for the Started event).
    pub realtime: bool,
}

/// Why the loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// SIGTERM, SIGINT (the number), or a stop requested through [`Shared::stop`].
    Signal(i32),
    /// `rt.duration_s` elapsed.
    Duration,
    /// The overrun policy's `stop_after_total`.
    OverrunPolicy,
    /// The HAL error policy (`hal.stop_after_consecutive_errors`).
    HalErrors,
}

impl StopReason {
    /// "signal 15", "duration", "overrun policy".
    pub fn describe(&self) -> String {
        match self {
            StopReason::Signal(s) => format!("signal {s}"),
            StopReason::Duration => "duration".into(),
            StopReason::OverrunPolicy => "overrun policy".into(),
            StopReason::HalErrors => "hal error policy".into(),
        }
    }
}

/// One overrun, as kept for the summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OverrunRecord {
    /// Deadline index of the late cycle.
    pub cycle: u64,
    /// Deadlines it missed (skipped).
    pub missed: u64,
    /// Its wake latency, ns.
    pub latency_ns: i64,
    /// Its execution time, ns.
    pub exec_ns: u64,
    /// True if inside the start-up window.
    pub in_window: bool,
}

/// How many overruns the report keeps individually.
pub const OVERRUN_LOG: usize = 64;

/// Events produced, by kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct EventCounts {
    /// All events.
    pub total: u64,
    /// `Started`.
    pub started: u64,
    /// Safety transitions.
    pub safety: u64,
    /// HAL errors.
    pub hal: u64,
    /// Overruns.
    pub overrun: u64,
    /// Overrun fail-safe entries.
    pub overrun_fail_safe: u64,
    /// Overrun stops.
    pub overrun_stop: u64,
    /// Log-drop reports.
    pub log_drops: u64,
    /// Law changes.
    pub law_changed: u64,
    /// `Stopping`.
    pub stopping: u64,
    /// Injected fault starts and ends (sim fault schedule).
    pub faults: u64,
    /// HAL error policy stops.
    pub hal_stop: u64,
    /// Control-socket requests (counted by the RT side only when it pushes them; the control thread
    /// pushes its own).
    pub operator: u64,
}

impl EventCounts {
    fn count(&mut self, kind: &EventKind) {
        self.total += 1;
        let slot = match kind {
            EventKind::Started { .. } => &mut self.started,
            EventKind::Safety(_) => &mut self.safety,
            EventKind::Hal(_) | EventKind::HalRecovered { .. } | EventKind::HalReopened { .. } => &mut self.hal,
            EventKind::Overrun { .. } => &mut self.overrun,
            EventKind::OverrunFailSafe { .. } => &mut self.overrun_fail_safe,
            EventKind::OverrunStop { .. } => &mut self.overrun_stop,
            EventKind::LogDrops { .. } => &mut self.log_drops,
            EventKind::LawChanged(_) => &mut self.law_changed,
            EventKind::Stopping { .. } => &mut self.stopping,
            EventKind::Fault { .. } => &mut self.faults,
            EventKind::HalErrorStop { .. } => &mut self.hal_stop,
            EventKind::Operator { .. } => &mut self.operator,
        };
        *slot += 1;
    }
}

/// Slots for per-cause and per-law tallies (FailCause values and law ids are below 8).
pub const SLOTS: usize = 8;

/// Everything the loop measured. Allocated once, before the first cycle.
#[derive(Debug, Clone)]
pub struct LoopReport {
    /// Why it stopped.
    pub stopped_by: StopReason,
    /// Cycles executed.
    pub cycles: u64,
    /// Deadlines elapsed (executed + missed): the next cycle's index.
    pub deadlines: u64,
    /// Control period, ns.
    pub period_ns: u64,
    /// Overruns, all of them.
    pub overruns: u64,
    /// Deadlines missed (skipped), all overruns.
    pub missed: u64,
    /// Overruns inside the start-up window (counted above, ignored by the policy).
    pub overruns_in_window: u64,
    /// Longest run of consecutive overruns outside the window.
    pub max_consecutive_overruns: u64,
    /// Times the overrun policy entered fail-safe.
    pub overrun_fail_safe_entries: u64,
    /// The first [`OVERRUN_LOG`] overruns.
    pub overrun_log: [OverrunRecord; OVERRUN_LOG],
    /// Entries of `overrun_log` in use.
    pub overrun_log_len: usize,
    /// Wake latency woke - deadline, ns.
    pub latency: Histogram,
    /// Execution time end - woke (read, step, write), ns.
    pub exec: Histogram,
    /// Time on the deadline grid per law id, ns (executed and skipped periods).
    pub law_time_ns: [u64; SLOTS],
    /// Law names per id (as seen).
    pub law_names: [&'static str; SLOTS],
    /// Time in fail-safe per cause (index = `FailCause as u8`), ns.
    pub fail_safe_time_ns: [u64; SLOTS],
    /// Entries into fail-safe per cause (index = `FailCause as u8`).
    pub fail_safe_entries: [u64; SLOTS],
    /// Exits from fail-safe.
    pub fail_safe_leaves: u64,
    /// Clamping episodes.
    pub clamps: u64,
    /// Events produced.
    pub events: EventCounts,
    /// HAL errors (reads and writes).
    pub hal_errors: u64,
    /// The command written last (the explicit final fail-safe write), A.
    pub last_command_a: f64,
    /// True if the final write succeeded.
    pub final_write_ok: bool,
    /// Monotonic time of the first deadline, ns.
    pub t0_ns: u64,
    /// Monotonic time the loop ended, ns.
    pub end_ns: u64,
    /// Simulated time at the end, ns (sim backends).
    pub sim_time_ns: Option<u64>,
    /// CPU time of the RT thread, ns.
    pub thread_cpu_ns: u64,
    /// Messages the sink had dropped when the loop ended.
    pub sink_dropped: u64,
    /// Experiment steps applied, steps in the plan, and whether it ran to its end, when one ran.
    pub steps: Option<(usize, usize, bool)>,
    /// The CAN backend's counts at the end (wrong-DLC and unknown-id frames, error frames...).
    pub can: Option<hal::can::CanCounters>,
}

impl LoopReport {
    fn new(period_ns: u64) -> LoopReport {
        LoopReport {
            stopped_by: StopReason::Duration,
            cycles: 0,
            deadlines: 0,
            period_ns,
            overruns: 0,
            missed: 0,
            overruns_in_window: 0,
            max_consecutive_overruns: 0,
            overrun_fail_safe_entries: 0,
            overrun_log: [OverrunRecord::default(); OVERRUN_LOG],
            overrun_log_len: 0,
            latency: Histogram::new(),
            exec: Histogram::new(),
            law_time_ns: [0; SLOTS],
            law_names: [""; SLOTS],
            fail_safe_time_ns: [0; SLOTS],
            fail_safe_entries: [0; SLOTS],
            fail_safe_leaves: 0,
            clamps: 0,
            events: EventCounts::default(),
            hal_errors: 0,
            last_command_a: f64::NAN,
            final_write_ok: false,
            t0_ns: 0,
            end_ns: 0,
            sim_time_ns: None,
            thread_cpu_ns: 0,
            sink_dropped: 0,
            steps: None,
            can: None,
        }
    }

    /// The overruns kept individually.
    pub fn overruns_logged(&self) -> &[OverrunRecord] {
        &self.overrun_log[..self.overrun_log_len]
    }
}

/// The loop's pusher: counts events as it sends them.
struct Out<'a> {
    sink: &'a LogSink,
    events: EventCounts,
}

impl Out<'_> {
    #[inline]
    fn event(&mut self, cycle: u64, t_ns: u64, kind: EventKind) {
        self.events.count(&kind);
        self.sink.push(LogMsg::Event(Event { cycle, t_ns, kind }));
    }
}

/// Hand a plan back to the control thread to be freed there; if the channel is full, keep it for the
/// next cycle (one slot; a second would be freed here, which the channel's depth rules out).
#[inline]
fn retire(mb: &Mailbox, slot: &mut Option<Box<Schedule>>, plan: Box<Schedule>) {
    if let Err(e) = mb.retired.try_send(plan) {
        if slot.is_none() {
            *slot = Some(e.into_inner());
        }
    }
}

/// End a plan started from the socket at cycle `k`: back to the state before it, logged.
#[allow(clippy::too_many_arguments)]
#[inline]
fn end_plan(
    plan: &mut Schedule,
    k: u64,
    t_ns: u64,
    completed: bool,
    cycle: &mut Cycle,
    backend: &mut Backend,
    sink: &LogSink,
    out: &mut Out<'_>,
    law_id: &mut u8,
) {
    sink.push(LogMsg::PlanEnd { index: plan.applied() as u32, cycle: k, t_ns, completed });
    if let Some(law) = plan.go_home(cycle, backend) {
        *law_id = law.id();
        sink.push(LogMsg::Params { cycle: k, t_ns, law });
        out.event(k, t_ns, EventKind::LawChanged(law));
    }
}

/// Run the cycle against the backend on the calling thread until stopped; then write the fail-safe
/// current (the last write) and push a `Stopping` event. Allocates nothing once running.
// Each argument is a distinct input the RT thread owns or shares; a struct would only hide that.
#[allow(clippy::too_many_arguments)]
pub fn run_loop(
    backend: &mut Backend,
    cycle: &mut Cycle,
    cfg: &LoopConfig,
    sink: &LogSink,
    shared: &Shared,
    hook: Option<CycleHook>,
    mut schedule: Option<&mut Schedule>,
    mailbox: Option<&Mailbox>,
) -> LoopReport {
    let period = backend.period_ns();
    let mut rep = LoopReport::new(period);
    let mut out = Out { sink, events: EventCounts::default() };
    let mut policy = OverrunPolicy::new(&cfg.overrun);
    let law = *cycle.law().kind();
    let mut law_id = law.id();
    rep.law_names[law_id as usize % SLOTS] = law.name();
    // Report log drops about once a second.
    let drops_every = (1_000_000_000 / period).max(1);
    let mut drops_reported = 0u64;
    let mut next_drop_check = drops_every;

    let t0 = clock::now_ns() + period;
    rep.t0_ns = t0;
    sink.push(LogMsg::Params { cycle: 0, t_ns: 0, law });
    out.event(0, 0, EventKind::Started { realtime: cfg.realtime });
    let mut k: u64 = 0;
    let mut t_ns: u64 = 0;
    let mut hal_failing: u64 = 0;
    let mut write_failed = false;
    // A plan started from the control socket, and one waiting to go back to be freed.
    let mut hal_events = crate::hal_events::HalEvents::new(period);
    let mut live: Option<Box<Schedule>> = None;
    let mut retiring: Option<Box<Schedule>> = None;
    if let Some(s) = schedule.as_deref() {
        shared.experiment_steps.store(s.len() as u32, Ordering::Relaxed);
        shared.experiment.store(experiment::RUN_PLAN, Ordering::Relaxed);
    }
    let stopped_by = loop {
        let sig = shared.stop.load(Ordering::Relaxed);
        if sig != 0 {
            break StopReason::Signal(sig as i32);
        }
        if cfg.max_deadlines.is_some_and(|n| k >= n) {
            break StopReason::Duration;
        }
        let deadline = t0 + k * period;
        clock::sleep_until(deadline);
        let woke = clock::now_ns();

        // The lockstep runner's order: read, step, write.
        let errors_before = rep.hal_errors;
        let sample = match backend.read() {
            Ok(s) => {
                t_ns = s.t_ns;
                Some(s)
            }
            Err(e) => {
                rep.hal_errors += 1;
                if let Some(ev) = hal_events.error(k, e) {
                    out.event(k, t_ns, ev);
                }
                None
            }
        };
        while let Some(ev) = backend.take_fault_event() {
            out.event(k, t_ns, ev);
        }
        // Operator requests (validated and built by the control thread), whole, at this cycle boundary.
        if let Some(mb) = mailbox {
            while let Ok(req) = mb.requests.try_recv() {
                match req {
                    RtRequest::SetLaw(kind) => {
                        if let Ok(law) = Law::new(kind) {
                            cycle.set_law(law);
                            law_id = kind.id();
                            rep.law_names[law_id as usize % SLOTS] = kind.name();
                            sink.push(LogMsg::Params { cycle: k, t_ns, law: kind });
                            out.event(k, t_ns, EventKind::LawChanged(kind));
                        }
                    }
                    RtRequest::StartExperiment(mut plan) => {
                        // The control thread refuses a second plan; one that raced in is handed back.
                        if live.is_some() || schedule.is_some() {
                            retire(mb, &mut retiring, plan);
                        } else {
                            plan.start_at(k);
                            shared.experiment_step.store(0, Ordering::Relaxed);
                            shared.experiment_steps.store(plan.len() as u32, Ordering::Relaxed);
                            shared.experiment.store(experiment::SOCKET, Ordering::Relaxed);
                            live = Some(plan);
                        }
                    }
                    RtRequest::StopExperiment => {
                        if let Some(mut plan) = live.take() {
                            end_plan(&mut plan, k, t_ns, false, cycle, backend, sink, &mut out, &mut law_id);
                            rep.law_names[law_id as usize % SLOTS] = cycle.law().kind().name();
                            shared.experiment.store(experiment::NONE, Ordering::Relaxed);
                            retire(mb, &mut retiring, plan);
                        }
                    }
                }
            }
            // A plan that could not go back last cycle (the channel was full) tries again.
            if let Some(plan) = retiring.take() {
                retire(mb, &mut retiring, plan);
            }
        }
        // Experiment steps due at this cycle: switched after the read (the sample closes the old
        // step) and before the law decides (the cycle is the new step's first).
        for s in [schedule.as_deref_mut(), live.as_deref_mut()].into_iter().flatten() {
            let mut emit = |m: LogMsg| match m {
                LogMsg::Event(e) => out.event(e.cycle, e.t_ns, e.kind),
                m => {
                    sink.push(m);
                }
            };
            if let Some(law) = s.apply_due(k, t_ns, cycle, backend, &mut emit) {
                law_id = law.id();
                rep.law_names[law_id as usize % SLOTS] = law.name();
            }
            shared.experiment_step.store(s.applied() as u32, Ordering::Relaxed);
        }
        if live.as_ref().is_some_and(|p| p.finished(k)) {
            if let Some(mut plan) = live.take() {
                end_plan(&mut plan, k, t_ns, true, cycle, backend, sink, &mut out, &mut law_id);
                rep.law_names[law_id as usize % SLOTS] = cycle.law().kind().name();
                shared.experiment.store(experiment::NONE, Ordering::Relaxed);
                if let Some(mb) = mailbox {
                    retire(mb, &mut retiring, plan);
                }
            }
        }
        let truth = backend.truth_states(t_ns);
        // A failed write may have left the amplifier on any command: fail-safe until a write succeeds.
        let operator = shared.operator_fail_safe.load(Ordering::Relaxed).then_some(FailCause::Operator);
        let external = policy
            .fail_safe()
            .then_some(FailCause::Overrun)
            .or(write_failed.then_some(FailCause::HalError))
            .or(operator);
        let o = cycle.step(sample.as_ref(), truth.as_ref(), external);
        write_failed = false;
        if let Err(e) = backend.write(&Command { current: o.current_a, shaker: None }) {
            rep.hal_errors += 1;
            write_failed = true;
            if let Some(ev) = hal_events.error(k, e) {
                out.event(k, t_ns, ev);
            }
        }
        if let Some(ev) = hal_events.end_cycle() {
            out.event(k, t_ns, ev);
        }
        hal_failing = if rep.hal_errors > errors_before { hal_failing + 1 } else { 0 };
        let end = clock::now_ns();
        shared.law_id.store(law_id, Ordering::Relaxed);
        shared.current_bits.store(o.current_a.to_bits(), Ordering::Relaxed);
        shared.fail_safe_cause.store(o.fail_safe.map_or(0, |c| c as u8), Ordering::Relaxed);

        if let Some(ev) = o.event {
            match ev {
                SafetyEvent::Enter(c) => rep.fail_safe_entries[c as usize % SLOTS] += 1,
                SafetyEvent::Leave => rep.fail_safe_leaves += 1,
                SafetyEvent::Clamped => rep.clamps += 1,
            }
            out.event(k, t_ns, EventKind::Safety(ev));
        }

        // Overrun: ended after the next deadline. Skip what was missed, keeping the grid.
        let mut missed = missed_deadlines(deadline + period, end, period);
        if missed > 0 {
            backend.skip(missed);
            // Advancing a simulated plant takes time too: skip whatever that time passed as well.
            loop {
                let extra = missed_deadlines(t0 + (k + 1 + missed) * period, clock::now_ns(), period);
                if extra == 0 {
                    break;
                }
                backend.skip(extra);
                missed += extra;
            }
            rep.overruns += 1;
            rep.missed += missed;
        }
        let timing = Timing {
            cycle: k,
            deadline_ns: deadline,
            woke_ns: woke,
            end_ns: end,
            overruns: rep.overruns,
            missed: rep.missed,
        };
        let mut record = Record::new(k, sample.as_ref(), law_id, &o, external);
        record.write_failed = write_failed;
        sink.push(LogMsg::Cycle(record, timing));
        rep.latency.record(timing.latency_ns());
        rep.exec.record(timing.exec_ns() as i64);
        rep.cycles += 1;
        if rep.cycles == 1 {
            shared.state.store(state::RUNNING, Ordering::Relaxed);
        }
        let span = (1 + missed) * period;
        rep.law_time_ns[law_id as usize % SLOTS] += span;
        if let Some(c) = o.fail_safe {
            rep.fail_safe_time_ns[c as usize % SLOTS] += span;
        }

        let verdict = policy.on_cycle(deadline - t0, missed > 0);
        if missed > 0 {
            if rep.overrun_log_len < OVERRUN_LOG {
                rep.overrun_log[rep.overrun_log_len] = OverrunRecord {
                    cycle: k,
                    missed,
                    latency_ns: timing.latency_ns(),
                    exec_ns: timing.exec_ns(),
                    in_window: verdict.in_window,
                };
                rep.overrun_log_len += 1;
            }
            out.event(k, t_ns, EventKind::Overrun { missed, exec_ns: timing.exec_ns() });
            shared.overruns.store(rep.overruns, Ordering::Relaxed);
        }
        if verdict.enter_fail_safe {
            out.event(k, t_ns, EventKind::OverrunFailSafe { consecutive: policy.consecutive() });
            shared.state.store(state::OVERRUN_FAIL_SAFE, Ordering::Relaxed);
        }
        if verdict.leave_fail_safe {
            shared.state.store(state::RUNNING, Ordering::Relaxed);
        }
        k += 1 + missed;
        shared.progress.store(k, Ordering::Relaxed);
        shared.executed.store(rep.cycles, Ordering::Relaxed);
        if k >= next_drop_check {
            next_drop_check = k + drops_every;
            let dropped = sink.dropped();
            if dropped > drops_reported {
                out.event(k, t_ns, EventKind::LogDrops { dropped: dropped - drops_reported });
                drops_reported = dropped;
            }
        }
        if let Some(h) = hook {
            h(rep.cycles);
        }
        if verdict.stop {
            out.event(k, t_ns, EventKind::OverrunStop { total: policy.counted() });
            shared.state.store(state::STOPPED_BY_POLICY, Ordering::Relaxed);
            break StopReason::OverrunPolicy;
        }
        if cfg.hal_stop_after > 0 && hal_failing >= cfg.hal_stop_after {
            out.event(k, t_ns, EventKind::HalErrorStop { consecutive: hal_failing });
            break StopReason::HalErrors;
        }
    };

    if let Some(s) = schedule.as_deref() {
        let completed = s.applied() == s.len() && k >= s.end_cycle();
        rep.steps = Some((s.applied(), s.len(), completed));
        sink.push(LogMsg::PlanEnd { index: s.applied() as u32, cycle: k, t_ns, completed });
    }
    if let Some(s) = live.as_deref() {
        sink.push(LogMsg::PlanEnd { index: s.applied() as u32, cycle: k, t_ns, completed: false });
    }
    shared.experiment.store(experiment::NONE, Ordering::Relaxed);
    rep.sim_time_ns = backend.sim_time_ns();
    // The fail-safe current is the last thing the HAL sees.
    rep.final_write_ok = backend.write(&Command { current: cfg.fail_safe_a, shaker: None }).is_ok();
    rep.last_command_a = backend.last_command_a();
    rep.can = backend.can_counters();
    let signal = match stopped_by {
        StopReason::Signal(s) => s,
        _ => 0,
    };
    out.event(k, t_ns, EventKind::Stopping { signal });
    if stopped_by != StopReason::OverrunPolicy {
        shared.state.store(state::DONE, Ordering::Relaxed);
    }
    rep.stopped_by = stopped_by;
    rep.deadlines = k;
    rep.end_ns = clock::now_ns();
    rep.overruns_in_window = policy.in_window();
    rep.max_consecutive_overruns = policy.max_consecutive();
    rep.overrun_fail_safe_entries = policy.fail_safe_entries();
    rep.events = out.events;
    rep.thread_cpu_ns = os::thread_cpu_ns();
    rep.sink_dropped = sink.dropped();
    rep
}

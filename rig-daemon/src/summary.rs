//! The summary `rig run` prints when it stops (one screen), and writes as JSON with `--summary-json`.
//! The JSON's fields are listed in docs/config.md ("The run summary").

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use crate::histogram::Histogram;
use crate::rt::os::{DmaLatency, Report};
use crate::rt::{EventCounts, LoopReport, SLOTS};
use crate::safety::FailCause;

/// Percentiles of a histogram, in microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Values counted.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest.
    pub max: f64,
    /// Smallest.
    pub min: f64,
    /// Mean.
    pub mean: f64,
}

impl Percentiles {
    /// From a histogram of nanoseconds.
    pub fn of(h: &Histogram) -> Percentiles {
        let us = |v: i64| v as f64 / 1e3;
        Percentiles {
            count: h.count(),
            p50: us(h.quantile(0.5)),
            p99: us(h.quantile(0.99)),
            p999: us(h.quantile(0.999)),
            max: us(h.max()),
            min: us(h.min()),
            mean: h.mean() / 1e3,
        }
    }

    fn line(&self) -> String {
        format!(
            "p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.1} us  (min {:.1}, mean {:.1})",
            self.p50, self.p99, self.p999, self.max, self.min, self.mean
        )
    }
}

/// What the OS granted the RT thread.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealtimeSummary {
    /// SCHED_FIFO granted.
    pub sched_fifo: bool,
    /// Priority asked for.
    pub priority: i32,
    /// CPU asked for.
    pub cpu: Option<usize>,
    /// Pinned to it.
    pub cpu_pinned: bool,
    /// mlockall granted.
    pub memory_locked: bool,
    /// /dev/cpu_dma_latency: "held", "absent", "not requested" or "refused: ...".
    pub cpu_dma_latency: String,
    /// What was refused, one entry per refusal.
    pub refused: Vec<String>,
}

impl RealtimeSummary {
    /// From the setup report.
    pub fn of(r: &Report) -> RealtimeSummary {
        RealtimeSummary {
            sched_fifo: r.realtime(),
            priority: r.request.priority,
            cpu: r.request.cpu,
            cpu_pinned: r.pinned(),
            memory_locked: r.memory_locked(),
            cpu_dma_latency: match &r.dma {
                DmaLatency::Held => "held".into(),
                DmaLatency::Absent => "absent".into(),
                DmaLatency::NotRequested => "not requested".into(),
                DmaLatency::Refused(e) => format!("refused: {e}"),
            },
            refused: r.refusals(),
        }
    }
}

/// One overrun.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OverrunSummary {
    /// Deadline index of the late cycle.
    pub cycle: u64,
    /// Deadlines it missed.
    pub missed: u64,
    /// Its wake latency, us.
    pub latency_us: f64,
    /// Its execution time, us.
    pub exec_us: f64,
    /// Inside the start-up window (ignored by the policy).
    pub in_startup_window: bool,
}

/// What the logger did.
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct LogSummary {
    /// Logging enabled.
    pub enabled: bool,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// The last MCAP file (the one to open first).
    pub mcap: Option<PathBuf>,
    /// Messages written.
    pub messages_written: u64,
    /// Bytes written.
    pub bytes_written: u64,
    /// Messages dropped (channel full or logger gone), RT side and logger side together.
    pub dropped: u64,
    /// Write errors.
    pub write_errors: u64,
    /// Messages lost after a write error.
    pub lost_after_error: u64,
    /// File rotations.
    pub rotations: u64,
    /// Messages not written because recording was off (control socket).
    pub unrecorded: u64,
}

/// Memory and CPU of the process.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct Resources {
    /// VmRSS once the loop ran its first cycle, KiB.
    pub rss_start_kib: u64,
    /// VmRSS at the end, KiB.
    pub rss_end_kib: u64,
    /// VmHWM (peak RSS), KiB.
    pub rss_peak_kib: u64,
    /// CPU time of the whole process, s.
    pub process_cpu_s: f64,
    /// CPU time of the RT thread, s.
    pub rt_thread_cpu_s: f64,
    /// Process CPU time over real time, % of one core.
    pub cpu_percent: f64,
}

/// Everything `rig run` reports at the end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The config file.
    pub config: PathBuf,
    /// Backend kind.
    pub backend: String,
    /// Control period, ns.
    pub period_ns: u64,
    /// The law (name).
    pub law: String,
    /// Why the run stopped: "signal 15", "signal 2", "duration", "overrun policy".
    pub stopped_by: String,
    /// The process's exit code.
    pub exit_code: i32,
    /// What the OS granted.
    pub realtime: RealtimeSummary,
    /// Cycles executed.
    pub cycles: u64,
    /// Deadlines elapsed (cycles + missed).
    pub deadlines: u64,
    /// Simulated time (sim backends), s.
    pub simulated_s: Option<f64>,
    /// Real time from the first deadline to the end, s.
    pub real_s: f64,
    /// Overruns (all).
    pub overruns: u64,
    /// Overruns in the start-up window.
    pub overruns_in_startup_window: u64,
    /// Deadlines missed (skipped) by all overruns.
    pub missed_deadlines: u64,
    /// Longest run of consecutive overruns outside the window.
    pub max_consecutive_overruns: u64,
    /// Times the overrun policy entered fail-safe.
    pub overrun_fail_safe_entries: u64,
    /// The first overruns, individually.
    pub overrun_list: Vec<OverrunSummary>,
    /// Wake latency, us.
    pub latency_us: Percentiles,
    /// Execution time (read, step, write), us.
    pub exec_us: Percentiles,
    /// Time per law, s.
    pub law_time_s: BTreeMap<String, f64>,
    /// Experiment steps applied, steps in the plan, and whether it ran to its end (`None` without a plan).
    pub experiment_steps: Option<(usize, usize, bool)>,
    /// Time in fail-safe per cause, s.
    pub fail_safe_time_s: BTreeMap<String, f64>,
    /// Entries into fail-safe per cause.
    pub fail_safe_transitions: BTreeMap<String, u64>,
    /// Exits from fail-safe.
    pub fail_safe_leaves: u64,
    /// Clamping episodes.
    pub clamps: u64,
    /// Events produced, by kind.
    pub events: BTreeMap<String, u64>,
    /// HAL errors.
    pub hal_errors: u64,
    /// The last command written to the HAL, A (the fail-safe current on every clean stop).
    pub last_command_a: f64,
    /// The configured fail-safe current, A.
    pub fail_safe_a: f64,
    /// The final write succeeded.
    pub final_write_ok: bool,
    /// The logger.
    pub log: LogSummary,
    /// Memory and CPU.
    pub resources: Resources,
    /// The CAN backend's frame and error counts (`None` on other backends).
    pub can: Option<hal::can::CanCounters>,
}

const CAUSES: [FailCause; 7] = [
    FailCause::BadSample,
    FailCause::EstimatorSettling,
    FailCause::HalError,
    FailCause::Overrun,
    FailCause::Operator,
    FailCause::BadDemand,
    FailCause::Implausible,
];

fn events_map(e: &EventCounts) -> BTreeMap<String, u64> {
    [
        ("total", e.total),
        ("started", e.started),
        ("safety", e.safety),
        ("hal", e.hal),
        ("overrun", e.overrun),
        ("overrun_fail_safe", e.overrun_fail_safe),
        ("overrun_stop", e.overrun_stop),
        ("log_drops", e.log_drops),
        ("law_changed", e.law_changed),
        ("stopping", e.stopping),
        ("injected_faults", e.faults),
        ("hal_error_stop", e.hal_stop),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// The parts a summary is made of besides the loop's report.
#[derive(Debug, Clone)]
pub struct Context {
    /// The config file.
    pub config: PathBuf,
    /// Backend kind.
    pub backend: String,
    /// The configured fail-safe current, A.
    pub fail_safe_a: f64,
    /// The exit code the process will return.
    pub exit_code: i32,
    /// The OS setup report.
    pub setup: Report,
    /// The logger.
    pub log: LogSummary,
    /// Memory and CPU.
    pub resources: Resources,
}

impl Summary {
    /// Assemble the summary.
    pub fn new(r: &LoopReport, cx: Context) -> Summary {
        let period_s = r.period_ns as f64 * 1e-9;
        let s = |ns: u64| ns as f64 * 1e-9;
        let mut law_time_s = BTreeMap::new();
        let mut law = String::new();
        for i in 0..SLOTS {
            if !r.law_names[i].is_empty() {
                law_time_s.insert(r.law_names[i].to_string(), s(r.law_time_ns[i]));
                if law.is_empty() {
                    law = r.law_names[i].to_string();
                }
            }
        }
        let mut fail_safe_time_s = BTreeMap::new();
        let mut fail_safe_transitions = BTreeMap::new();
        for c in CAUSES {
            let i = c as usize % SLOTS;
            if r.fail_safe_time_ns[i] > 0 || r.fail_safe_entries[i] > 0 {
                fail_safe_time_s.insert(c.name().to_string(), s(r.fail_safe_time_ns[i]));
                fail_safe_transitions.insert(c.name().to_string(), r.fail_safe_entries[i]);
            }
        }
        Summary {
            config: cx.config,
            backend: cx.backend,
            period_ns: r.period_ns,
            law,
            stopped_by: r.stopped_by.describe(),
            exit_code: cx.exit_code,
            realtime: RealtimeSummary::of(&cx.setup),
            cycles: r.cycles,
            deadlines: r.deadlines,
            simulated_s: r.sim_time_ns.map(|_| r.deadlines as f64 * period_s),
            real_s: s(r.end_ns.saturating_sub(r.t0_ns)),
            overruns: r.overruns,
            overruns_in_startup_window: r.overruns_in_window,
            missed_deadlines: r.missed,
            max_consecutive_overruns: r.max_consecutive_overruns,
            overrun_fail_safe_entries: r.overrun_fail_safe_entries,
            overrun_list: r
                .overruns_logged()
                .iter()
                .map(|o| OverrunSummary {
                    cycle: o.cycle,
                    missed: o.missed,
                    latency_us: o.latency_ns as f64 / 1e3,
                    exec_us: o.exec_ns as f64 / 1e3,
                    in_startup_window: o.in_window,
                })
                .collect(),
            latency_us: Percentiles::of(&r.latency),
            exec_us: Percentiles::of(&r.exec),
            law_time_s,
            experiment_steps: r.steps,
            fail_safe_time_s,
            fail_safe_transitions,
            fail_safe_leaves: r.fail_safe_leaves,
            clamps: r.clamps,
            events: events_map(&r.events),
            hal_errors: r.hal_errors,
            last_command_a: r.last_command_a,
            fail_safe_a: cx.fail_safe_a,
            final_write_ok: r.final_write_ok,
            log: cx.log,
            resources: Resources {
                rss_peak_kib: cx.resources.rss_peak_kib.max(cx.resources.rss_start_kib).max(cx.resources.rss_end_kib),
                ..cx.resources
            },
            can: r.can,
        }
    }

    /// The one-screen text.
    pub fn text(&self) -> String {
        let mut t = String::new();
        let rt = &self.realtime;
        let _ = writeln!(t, "rig run: stopped by {} (exit {})", self.stopped_by, self.exit_code);
        let _ = writeln!(
            t,
            "  backend {}, {} Hz, law {}; {}{}{}",
            self.backend,
            1e9 / self.period_ns as f64,
            self.law,
            if rt.sched_fifo { format!("SCHED_FIFO {}", rt.priority) } else { "best-effort scheduling".into() },
            match (rt.cpu, rt.cpu_pinned) {
                (Some(c), true) => format!(", CPU {c}"),
                (Some(c), false) => format!(", CPU {c} refused"),
                _ => String::new(),
            },
            if rt.memory_locked { ", memory locked" } else { ", memory not locked" },
        );
        if let Some((done, total, completed)) = self.experiment_steps {
            let how = if completed { "complete" } else { "stopped before its end" };
            let _ = writeln!(t, "  experiment  {done} of {total} steps applied ({how})");
        }
        let sim = self.simulated_s.map_or(String::new(), |s| format!(", {s:.3} s simulated"));
        let _ = writeln!(
            t,
            "  cycles      {} of {} deadlines{sim}, {:.3} s real",
            self.cycles, self.deadlines, self.real_s
        );
        let _ = writeln!(
            t,
            "  overruns    {} ({} in the start-up window), {} deadlines missed, longest run {}, overrun fail-safe {}x",
            self.overruns,
            self.overruns_in_startup_window,
            self.missed_deadlines,
            self.max_consecutive_overruns,
            self.overrun_fail_safe_entries
        );
        let _ = writeln!(t, "  latency     {}", self.latency_us.line());
        let _ = writeln!(t, "  exec        {}", self.exec_us.line());
        let laws: Vec<String> = self.law_time_s.iter().map(|(k, v)| format!("{k} {v:.3} s")).collect();
        let _ = writeln!(t, "  law time    {}", laws.join(", "));
        let fs: Vec<String> = self
            .fail_safe_time_s
            .iter()
            .map(|(k, v)| format!("{k} {v:.3} s ({}x)", self.fail_safe_transitions.get(k).copied().unwrap_or(0)))
            .collect();
        let _ = writeln!(
            t,
            "  fail-safe   {}; left {}x; clamped {}x",
            if fs.is_empty() { "never".into() } else { fs.join(", ") },
            self.fail_safe_leaves,
            self.clamps
        );
        let ev: Vec<String> = self
            .events
            .iter()
            .filter(|(k, v)| k.as_str() != "total" && **v > 0)
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        let _ = writeln!(
            t,
            "  events      {} ({}); HAL errors {}",
            self.events.get("total").copied().unwrap_or(0),
            ev.join(", "),
            self.hal_errors
        );
        let _ = writeln!(
            t,
            "  last command {:.4} A (fail-safe {:.4} A){}",
            self.last_command_a,
            self.fail_safe_a,
            if self.final_write_ok { "" } else { ", final write FAILED" }
        );
        if let Some(c) = &self.can {
            let _ = writeln!(
                t,
                "  can         {} frames; ignored: {} wrong DLC, {} of unknown ids ({} ids); {} counter gaps; \
                 {} error frames ({} bus-off), {} refused transmits; interface gone {} times, reopened {} ({} \
                 attempts found nothing)",
                c.frames,
                c.bad_dlc,
                c.unknown_frames,
                c.unknown_ids,
                c.counter_gaps,
                c.error_frames,
                c.bus_off,
                c.tx_refused,
                c.vanished,
                c.reopened,
                c.reopen_failures
            );
        }
        let l = &self.log;
        if l.enabled {
            let _ = writeln!(
                t,
                "  log         {} messages, {:.1} MB, {} dropped, {} write errors, {} files",
                l.messages_written,
                l.bytes_written as f64 / 1e6,
                l.dropped,
                l.write_errors,
                l.files.len()
            );
            if l.unrecorded > 0 {
                let _ = writeln!(t, "              {} messages not recorded (recording was off)", l.unrecorded);
            }
            if let Some(m) = &l.mcap {
                let _ = writeln!(t, "  MCAP        {}", m.display());
            }
        } else {
            let _ = writeln!(t, "  log         disabled ({} messages not logged)", l.dropped);
        }
        let r = &self.resources;
        let _ = writeln!(
            t,
            "  resources   RSS {} -> {} KiB (peak {}), CPU {:.2} s ({:.1} % of a core; RT thread {:.2} s)",
            r.rss_start_kib, r.rss_end_kib, r.rss_peak_kib, r.process_cpu_s, r.cpu_percent, r.rt_thread_cpu_s
        );
        t
    }
}

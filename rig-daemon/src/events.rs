//! Events: everything that changes the loop's state, produced on the RT thread as fixed-size values and
//! turned into text (foxglove.Log on `/rig/events`) by the logger thread.

use controllers::LawKind;
use hal::HalError;

use crate::record::{Record, Timing};
use crate::safety::{FailCause, SafetyEvent};

/// Severity, as foxglove.Log levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Level {
    /// Debug detail.
    Debug = 1,
    /// Normal operation.
    Info = 2,
    /// Something degraded but handled.
    Warning = 3,
    /// Something failed.
    Error = 4,
    /// The run cannot go on.
    Fatal = 5,
}

/// What happened. `Copy` and fixed-size: made on the RT thread without allocating.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// The loop started (first cycle).
    Started {
        /// True when running with real-time scheduling, false when best-effort.
        realtime: bool,
    },
    /// A safety transition (fail-safe entered or left, clamping).
    Safety(SafetyEvent),
    /// The HAL returned an error (the first of an episode, a different one, or a repeat a second
    /// later: see `hal_events`).
    Hal(HalError),
    /// The backend's device vanished and was opened again by name (a CAN interface deleted and
    /// created again).
    HalReopened {
        /// Device or interface name.
        device: &'static str,
        /// Attempts it took (one every `hal::can::rig::REOPEN_INTERVAL_NS`).
        attempts: u32,
        /// How long it was gone, ms.
        gone_ms: u64,
    },
    /// A run of cycles with HAL errors ended (this cycle read and wrote without one).
    HalRecovered {
        /// Cycles with an error in the episode.
        failed_cycles: u64,
        /// Errors in it (a cycle can fail its read and its write).
        errors: u64,
        /// Of those, not logged as events (identical repeats within a second).
        suppressed: u64,
    },
    /// A cycle ended after the next deadline; `missed` deadlines were skipped.
    Overrun {
        /// Deadlines skipped.
        missed: u64,
        /// Execution time of the late cycle, ns.
        exec_ns: u64,
    },
    /// The overrun policy moved the loop to fail-safe (N consecutive overruns).
    OverrunFailSafe {
        /// Consecutive overruns that tripped it.
        consecutive: u64,
    },
    /// The overrun policy stops the run (M overruns in total).
    OverrunStop {
        /// Total overruns.
        total: u64,
    },
    /// Records could not be queued for the logger (channel full) since the last such event.
    LogDrops {
        /// Records dropped since the previous report.
        dropped: u64,
    },
    /// The law or its parameters changed at this cycle boundary.
    LawChanged(LawKind),
    /// A fault of the sim rig's fault schedule started or ended (docs/faults.md).
    Fault {
        /// Index in the schedule.
        index: u32,
        /// Kind, e.g. `nan`.
        kind: &'static str,
        /// Signal, e.g. `x-rel` (`all` for HAL faults).
        signal: &'static str,
        /// True at the start.
        start: bool,
    },
    /// A request on the control socket, accepted or refused.
    Operator {
        /// The client's uid (SO_PEERCRED; u32::MAX if unknown).
        uid: u32,
        /// What was asked, e.g. `set-law`.
        op: &'static str,
        /// Whether it was accepted.
        accepted: bool,
    },
    /// The HAL failed this many cycles in a row: the HAL error policy stops the run.
    HalErrorStop {
        /// Consecutive failed cycles.
        consecutive: u64,
    },
    /// A stop was requested (signal number, or 0 for the configured duration / an internal stop).
    Stopping {
        /// The signal, 0 if none.
        signal: i32,
    },
}

impl EventKind {
    /// The severity the logger gives it.
    pub fn level(&self) -> Level {
        match self {
            EventKind::Started { realtime: true } | EventKind::LawChanged(_) | EventKind::Stopping { .. } => {
                Level::Info
            }
            EventKind::Started { realtime: false } | EventKind::HalRecovered { .. } | EventKind::HalReopened { .. } => {
                Level::Warning
            }
            EventKind::Safety(SafetyEvent::Leave) => Level::Info,
            EventKind::Safety(SafetyEvent::Enter(FailCause::EstimatorSettling)) => Level::Info,
            EventKind::Safety(_) | EventKind::Overrun { .. } | EventKind::LogDrops { .. } => Level::Warning,
            EventKind::Hal(_) | EventKind::OverrunFailSafe { .. } => Level::Error,
            EventKind::OverrunStop { .. } | EventKind::HalErrorStop { .. } => Level::Fatal,
            EventKind::Fault { start: true, .. } => Level::Warning,
            EventKind::Fault { start: false, .. } => Level::Info,
            EventKind::Operator { accepted: true, .. } => Level::Info,
            EventKind::Operator { accepted: false, .. } => Level::Warning,
        }
    }
}

/// An event at a cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Cycle index.
    pub cycle: u64,
    /// Time, ns (the cycle's sample time).
    pub t_ns: u64,
    /// What happened.
    pub kind: EventKind,
}

/// What the RT thread sends to the logger: fixed-size, `Copy`, no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LogMsg {
    /// One cycle: the record (-> `/rig/state`) and its timing (-> `/rig/timing`).
    Cycle(Record, Timing),
    /// An event (-> `/rig/events`).
    Event(Event),
    /// An experiment step starts at this cycle (-> `/rig/experiment` and a line on `/rig/events`).
    Step {
        /// Step index.
        index: u32,
        /// Cycle.
        cycle: u64,
        /// Sample time, ns.
        t_ns: u64,
    },
    /// The experiment ended (`completed`: ran to its end) or was cut short while step `index` ran.
    PlanEnd {
        /// Steps applied (= the plan's length when completed).
        index: u32,
        /// Cycle.
        cycle: u64,
        /// Sample time, ns.
        t_ns: u64,
        /// True if the plan ran to its end.
        completed: bool,
    },
    /// The law in force changed (-> `/rig/params`); also sent once at start.
    Params {
        /// Cycle at which it takes effect.
        cycle: u64,
        /// Time, ns.
        t_ns: u64,
        /// The law and its parameters.
        law: LawKind,
    },
}

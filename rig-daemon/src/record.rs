//! The fixed-size per-cycle record every runner produces (the RT thread pushes it into a bounded
//! channel; lockstep runs hand it to analysis). `Copy`, no heap: it can cross threads without allocating.

use controllers::{Branch, States};
use hal::{Sample, Signal, SignalStatus};

use crate::cycle::CycleOutput;
use crate::safety::FailCause;

/// One control cycle, as logged.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Record {
    /// Cycle index k (deadline t0 + k T).
    pub cycle: u64,
    /// Sample time, ns.
    pub t_ns: u64,
    /// Measured base acceleration, m/s^2.
    pub a_base: f64,
    /// Measured mass acceleration, m/s^2.
    pub a_mass: f64,
    /// Measured relative displacement, m.
    pub x_rel: f64,
    /// Measured damper force, N (NaN when absent).
    pub force: f64,
    /// Status of a_base, a_mass, x_rel, force.
    pub status: [SignalStatus; 4],
    /// Measured unsprung mass acceleration (2-DOF rigs), m/s^2 (NaN when absent, as `force`).
    pub a_unsprung: f64,
    /// Status of a_unsprung (`Missing` on the 1-DOF backends and in logs written before it existed).
    pub a_unsprung_status: SignalStatus,
    /// Estimated states the law used.
    pub states: States,
    /// Law id (see `LawKind::id`).
    pub law_id: u8,
    /// Branch that fired.
    pub branch: Branch,
    /// Damping fraction demanded.
    pub fraction: f64,
    /// Current requested before safety, A.
    pub requested_a: f64,
    /// Current written, A.
    pub current_a: f64,
    /// Fail-safe cause, if in fail-safe.
    pub fail_safe: Option<FailCause>,
    /// True when the HAL read failed (the cycle ran without a sample).
    pub read_failed: bool,
    /// Fail-safe forced by the runner (overrun policy, operator), if any.
    pub external_fault: Option<FailCause>,
    /// True when writing this cycle's command failed: the amplifier may not hold `current_a`
    /// (the next cycle is forced to fail-safe, see `external_fault`).
    pub write_failed: bool,
    /// The sensor frame's counter, raw as received (`None`: the backend has no counter, or no frame
    /// arrived this cycle). With the node's log it matches each sample to the frame it came from.
    pub frame_counter: Option<i64>,
    /// The sensor frame's kernel receive time minus the send time of the SYNC before it, ns (`None`:
    /// no SYNC is sent, or no answer came this cycle).
    pub sync_latency_ns: Option<u64>,
}

impl Record {
    /// Assemble the record of cycle `k`.
    #[inline]
    pub fn new(
        k: u64,
        sample: Option<&Sample>,
        law_id: u8,
        out: &CycleOutput,
        external_fault: Option<FailCause>,
    ) -> Record {
        // A failed read has no sample: zero values, every signal Missing (not the default Fresh).
        let missing = Signal::missing();
        let none = Sample {
            t_ns: 0,
            a_base: missing,
            a_mass: missing,
            x_rel: missing,
            force: missing,
            a_unsprung: missing,
            frame: None,
        };
        let s = sample.copied().unwrap_or(none);
        Record {
            cycle: k,
            t_ns: s.t_ns,
            a_base: s.a_base.value,
            a_mass: s.a_mass.value,
            x_rel: s.x_rel.value,
            force: if s.force.status == SignalStatus::Missing { f64::NAN } else { s.force.value },
            status: [s.a_base.status, s.a_mass.status, s.x_rel.status, s.force.status],
            a_unsprung: if s.a_unsprung.status == SignalStatus::Missing { f64::NAN } else { s.a_unsprung.value },
            a_unsprung_status: s.a_unsprung.status,
            states: out.states,
            law_id,
            branch: out.demand.branch,
            fraction: out.demand.fraction,
            requested_a: out.requested_a,
            current_a: out.current_a,
            fail_safe: out.fail_safe,
            read_failed: sample.is_none(),
            external_fault,
            write_failed: false,
            frame_counter: s.frame.and_then(|f| f.counter),
            sync_latency_ns: s.frame.and_then(|f| f.sync_latency_ns),
        }
    }
}

/// Timing of one real-time cycle (all times ns on CLOCK_MONOTONIC). Lockstep runs leave it zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Timing {
    /// Cycle index k.
    pub cycle: u64,
    /// The cycle's deadline t0 + k T.
    pub deadline_ns: u64,
    /// When the thread woke for it.
    pub woke_ns: u64,
    /// When its work (read, step, write, push) ended.
    pub end_ns: u64,
    /// Overruns so far (cycles that ended after the next deadline).
    pub overruns: u64,
    /// Deadlines skipped so far.
    pub missed: u64,
}

impl Timing {
    /// Wake latency woke - deadline, ns (negative if the clock woke early).
    pub fn latency_ns(&self) -> i64 {
        self.woke_ns as i64 - self.deadline_ns as i64
    }
    /// Execution time end - woke, ns.
    pub fn exec_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.woke_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hal::FrameInfo;

    /// The sensor frame's counter and SYNC latency reach the record, and come back for replay.
    #[test]
    fn the_frame_info_is_recorded_and_replayed() {
        let out = CycleOutput::default();
        let frame = Some(FrameInfo { counter: Some(200), sync_latency_ns: Some(1_234_567) });
        let s = Sample { t_ns: 5, frame, ..Sample::default() };
        let r = Record::new(7, Some(&s), 2, &out, None);
        assert_eq!((r.frame_counter, r.sync_latency_ns), (Some(200), Some(1_234_567)));
        assert_eq!(crate::replay::sample_of(&r).unwrap().frame, frame);
        // No frame this cycle, no counter on the message, a failed read: absent.
        let r = Record::new(8, Some(&Sample::default()), 2, &out, None);
        assert_eq!((r.frame_counter, r.sync_latency_ns), (None, None));
        assert_eq!(crate::replay::sample_of(&r).unwrap().frame, None);
        let no_counter = Sample { frame: Some(FrameInfo { counter: None, sync_latency_ns: Some(9) }), ..s };
        let r = Record::new(9, Some(&no_counter), 2, &out, None);
        assert_eq!((r.frame_counter, r.sync_latency_ns), (None, Some(9)));
        let r = Record::new(10, None, 2, &out, None);
        assert_eq!((r.frame_counter, r.sync_latency_ns, r.read_failed), (None, None, true));
    }
}

//! The overrun policy: a pure state machine fed once per executed cycle (design.md, "Timing and
//! overruns").
//!
//! Definitions (the runner's, docs/config.md `[overrun]`):
//! - a cycle with deadline D_k = t0 + k T that ends at E > D_{k+1} is an **overrun**;
//! - it **misses** m = ceil((E - D_{k+1}) / T) deadlines (D_{k+1} .. D_{k+m}, all passed at E), which are
//!   skipped: the next cycle is k + 1 + m, on the same grid;
//! - overruns whose deadline lies in the first `startup_window_s` are counted but ignored here;
//! - **consecutive** overruns are executed cycles in a row that each overran (skipped deadlines are not
//!   cycles); a cycle that ends in time resets the run to 0;
//! - after `failsafe_after_consecutive` (N) consecutive overruns the loop holds the fail-safe current
//!   until `recover_after_s` pass without an overrun (0: the first cycle in time releases it);
//! - after `stop_after_total` (M) overruns outside the window the run stops.
//!
//! N = 0 or M = 0 disables that rule.

use crate::config::OverrunConfig;

/// What one cycle changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Verdict {
    /// The overrun fail-safe starts now (N consecutive reached).
    pub enter_fail_safe: bool,
    /// The overrun fail-safe ends now (recovery time passed).
    pub leave_fail_safe: bool,
    /// The run must stop now (M total reached).
    pub stop: bool,
    /// The overrun was inside the start-up window (counted, ignored).
    pub in_window: bool,
}

/// The policy's state.
#[derive(Debug, Clone)]
pub struct OverrunPolicy {
    window_ns: u64,
    n: u64,
    m: u64,
    recover_ns: u64,
    consecutive: u64,
    max_consecutive: u64,
    counted: u64,
    in_window: u64,
    fail_safe: bool,
    fail_safe_entries: u64,
    last_overrun_ns: u64,
    stopped: bool,
}

impl OverrunPolicy {
    /// A policy from `[overrun]` (validated).
    pub fn new(cfg: &OverrunConfig) -> OverrunPolicy {
        OverrunPolicy {
            window_ns: (cfg.startup_window_s * 1e9) as u64,
            n: cfg.failsafe_after_consecutive,
            m: cfg.stop_after_total,
            recover_ns: (cfg.recover_after_s * 1e9) as u64,
            consecutive: 0,
            max_consecutive: 0,
            counted: 0,
            in_window: 0,
            fail_safe: false,
            fail_safe_entries: 0,
            last_overrun_ns: 0,
            stopped: false,
        }
    }

    /// Feed one executed cycle: `t_ns` is its deadline relative to the first one, `overran` whether it
    /// ended after the next deadline.
    #[inline]
    pub fn on_cycle(&mut self, t_ns: u64, overran: bool) -> Verdict {
        let mut v = Verdict::default();
        if self.stopped {
            return v;
        }
        if !overran {
            self.consecutive = 0;
            if self.fail_safe && t_ns.saturating_sub(self.last_overrun_ns) >= self.recover_ns {
                self.fail_safe = false;
                v.leave_fail_safe = true;
            }
            return v;
        }
        if t_ns < self.window_ns {
            self.in_window += 1;
            v.in_window = true;
            return v;
        }
        self.counted += 1;
        self.consecutive += 1;
        self.max_consecutive = self.max_consecutive.max(self.consecutive);
        self.last_overrun_ns = t_ns;
        if self.n > 0 && self.consecutive >= self.n && !self.fail_safe {
            self.fail_safe = true;
            self.fail_safe_entries += 1;
            v.enter_fail_safe = true;
        }
        if self.m > 0 && self.counted >= self.m {
            self.stopped = true;
            v.stop = true;
        }
        v
    }

    /// True while the overrun fail-safe holds.
    #[inline]
    pub fn fail_safe(&self) -> bool {
        self.fail_safe
    }

    /// Consecutive overruns now.
    pub fn consecutive(&self) -> u64 {
        self.consecutive
    }

    /// Longest run of consecutive overruns (outside the window).
    pub fn max_consecutive(&self) -> u64 {
        self.max_consecutive
    }

    /// Overruns the policy counted (outside the window).
    pub fn counted(&self) -> u64 {
        self.counted
    }

    /// Overruns inside the start-up window.
    pub fn in_window(&self) -> u64 {
        self.in_window
    }

    /// Times the overrun fail-safe was entered.
    pub fn fail_safe_entries(&self) -> u64 {
        self.fail_safe_entries
    }
}

/// Deadlines missed by a cycle whose next deadline is `next_ns` and which ended at `end_ns`
/// (0 when it ended in time), with period `period_ns`.
#[inline]
pub fn missed_deadlines(next_ns: u64, end_ns: u64, period_ns: u64) -> u64 {
    if end_ns > next_ns {
        (end_ns - next_ns).div_ceil(period_ns)
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn policy(window_s: f64, n: u64, m: u64, recover_s: f64) -> OverrunPolicy {
        OverrunPolicy::new(&OverrunConfig {
            startup_window_s: window_s,
            failsafe_after_consecutive: n,
            stop_after_total: m,
            recover_after_s: recover_s,
        })
    }

    #[test]
    fn missed_is_the_number_of_passed_deadlines() {
        assert_eq!(missed_deadlines(1000, 1000, 500), 0, "ending exactly on the next deadline is in time");
        assert_eq!(missed_deadlines(1000, 999, 500), 0);
        assert_eq!(missed_deadlines(1000, 1001, 500), 1);
        assert_eq!(missed_deadlines(1000, 1500, 500), 1, "D_k+2 = end is not passed");
        assert_eq!(missed_deadlines(1000, 1501, 500), 2);
    }

    #[test]
    fn window_counts_but_ignores() {
        let mut p = policy(1.0, 2, 3, 0.0);
        for t in 0..5 {
            let v = p.on_cycle(t * 100 * MS, true);
            assert_eq!(v, Verdict { in_window: true, ..Default::default() });
        }
        assert_eq!((p.in_window(), p.counted(), p.consecutive()), (5, 0, 0));
        assert!(!p.fail_safe());
        // The first overrun after the window starts the consecutive count from zero.
        assert!(!p.on_cycle(1000 * MS, true).enter_fail_safe);
        assert!(p.on_cycle(1001 * MS, true).enter_fail_safe);
    }

    #[test]
    fn n_consecutive_enter_and_recovery_leaves() {
        let mut p = policy(0.0, 3, 0, 0.5);
        assert!(!p.on_cycle(10 * MS, true).enter_fail_safe);
        assert!(!p.on_cycle(11 * MS, true).enter_fail_safe);
        p.on_cycle(12 * MS, false); // broken run
        assert_eq!(p.consecutive(), 0);
        p.on_cycle(13 * MS, true);
        p.on_cycle(14 * MS, true);
        let v = p.on_cycle(15 * MS, true);
        assert!(v.enter_fail_safe && !v.stop);
        assert!(p.fail_safe());
        // A fourth in a row does not enter again.
        assert!(!p.on_cycle(16 * MS, true).enter_fail_safe);
        assert_eq!(p.fail_safe_entries(), 1);
        // Recovery: 0.5 s after the last overrun (16 ms), not before.
        assert!(!p.on_cycle(515 * MS, false).leave_fail_safe);
        assert!(p.on_cycle(516 * MS, false).leave_fail_safe);
        assert!(!p.fail_safe());
        assert_eq!(p.max_consecutive(), 4);
    }

    #[test]
    fn recover_zero_leaves_at_the_first_cycle_in_time() {
        let mut p = policy(0.0, 1, 0, 0.0);
        assert!(p.on_cycle(0, true).enter_fail_safe);
        assert!(p.on_cycle(MS, false).leave_fail_safe);
    }

    #[test]
    fn m_total_stops_once() {
        let mut p = policy(0.0, 0, 3, 1.0);
        assert!(!p.on_cycle(MS, true).stop);
        p.on_cycle(2 * MS, false);
        assert!(!p.on_cycle(3 * MS, true).stop);
        let v = p.on_cycle(900 * MS, true);
        assert!(v.stop && !v.enter_fail_safe, "N = 0 never enters fail-safe");
        assert_eq!(p.on_cycle(901 * MS, true), Verdict::default(), "nothing after the stop");
        assert_eq!(p.counted(), 3);
    }

    #[test]
    fn zero_disables_both_rules() {
        let mut p = policy(0.0, 0, 0, 0.0);
        for t in 0..1000 {
            assert_eq!(p.on_cycle(t * MS, true), Verdict::default());
        }
        assert_eq!(p.counted(), 1000);
    }
}

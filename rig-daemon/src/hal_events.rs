//! HAL error events, rate-limited: a backend that fails every cycle (a CAN bus unplugged for ten
//! minutes at 2 kHz) would otherwise write an event per cycle. Each cycle's record already says
//! whether its read or write failed (`read_failed`, `write_failed`), so the event stream keeps the
//! first error of an episode, any new error, one repeat per second of each while it lasts, and one
//! line at its end with the counts. Two errors are remembered (a read and a write error can
//! alternate every cycle). Counted in cycles, not clock time, so lockstep, real time and
//! replay log the same events.

use hal::HalError;

use crate::events::EventKind;

/// The limiter's state (fixed size, no allocation).
#[derive(Debug, Clone, Copy)]
pub struct HalEvents {
    repeat_every: u64,
    /// The two errors logged last, with the cycle each was logged in (most recent first).
    last: [Option<(HalError, u64)>; 2],
    failed_cycles: u64,
    errors: u64,
    suppressed: u64,
    failed_now: bool,
}

impl HalEvents {
    /// A limiter for a loop with control period `period_ns` (one repeat per second of cycles).
    pub fn new(period_ns: u64) -> HalEvents {
        HalEvents {
            repeat_every: (1_000_000_000 / period_ns.max(1)).max(1),
            last: [None; 2],
            failed_cycles: 0,
            errors: 0,
            suppressed: 0,
            failed_now: false,
        }
    }

    /// Error `e` in cycle `k`: the event to log, if this one is.
    #[inline]
    pub fn error(&mut self, k: u64, e: HalError) -> Option<EventKind> {
        self.errors += 1;
        self.failed_now = true;
        let seen = self.last.iter().flatten().find(|(x, _)| *x == e).map(|&(_, c)| c);
        match seen {
            Some(c) if k < c + self.repeat_every => {
                self.suppressed += 1;
                None
            }
            Some(_) => {
                for (x, c) in self.last.iter_mut().flatten() {
                    if *x == e {
                        *c = k;
                    }
                }
                Some(EventKind::Hal(e))
            }
            None => {
                self.last = [Some((e, k)), self.last[0]];
                Some(EventKind::Hal(e))
            }
        }
    }

    /// End of cycle `k`: when an episode of failing cycles ends with it, the closing event.
    #[inline]
    pub fn end_cycle(&mut self) -> Option<EventKind> {
        if std::mem::take(&mut self.failed_now) {
            self.failed_cycles += 1;
            return None;
        }
        if self.failed_cycles == 0 {
            return None;
        }
        let ev = EventKind::HalRecovered {
            failed_cycles: self.failed_cycles,
            errors: self.errors,
            suppressed: self.suppressed,
        };
        *self = HalEvents::new_like(self);
        Some(ev)
    }

    fn new_like(old: &HalEvents) -> HalEvents {
        HalEvents { repeat_every: old.repeat_every, ..HalEvents::new(1) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const READ: HalError = HalError::Injected("read error");
    const WRITE: HalError = HalError::Injected("write error");

    #[test]
    fn an_episode_logs_its_start_changes_one_repeat_per_second_and_its_end() {
        let mut h = HalEvents::new(500_000); // 2 kHz: a repeat every 2000 cycles
        let mut logged = Vec::new();
        for k in 0..5000u64 {
            if k < 4500 {
                let e = if (3000..3002).contains(&k) { WRITE } else { READ };
                if let Some(ev) = h.error(k, e) {
                    logged.push((k, ev));
                }
            }
            if let Some(ev) = h.end_cycle() {
                logged.push((k, ev));
            }
        }
        let cycles: Vec<u64> = logged.iter().map(|(k, _)| *k).collect();
        // Start, one second later, the new WRITE, READ again a second after its repeat, the end.
        assert_eq!(cycles, vec![0, 2000, 3000, 4000, 4500], "{logged:?}");
        assert_eq!(
            logged.last().unwrap().1,
            EventKind::HalRecovered { failed_cycles: 4500, errors: 4500, suppressed: 4496 }
        );
        // A read and a write error alternating every cycle: each logged once a second.
        let mut h2 = HalEvents::new(500_000);
        let n = (0..4000u64).filter(|&k| h2.error(k, if k % 2 == 0 { READ } else { WRITE }).is_some()).count();
        assert_eq!(n, 4, "two errors, two seconds");
        // A new episode starts fresh.
        assert_eq!(h.error(6000, READ), Some(EventKind::Hal(READ)));
        assert_eq!(h.end_cycle(), None);
        assert_eq!(h.end_cycle(), Some(EventKind::HalRecovered { failed_cycles: 1, errors: 1, suppressed: 0 }));
    }
}

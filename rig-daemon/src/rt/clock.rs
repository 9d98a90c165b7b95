//! CLOCK_MONOTONIC in nanoseconds and absolute sleeps on it. No allocation, no locks.

/// Now on CLOCK_MONOTONIC, ns (the vDSO: no system call).
#[inline]
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec { tv_sec: (ns / 1_000_000_000) as libc::time_t, tv_nsec: (ns % 1_000_000_000) as libc::c_long }
}

/// Sleep until `deadline_ns` on CLOCK_MONOTONIC (clock_nanosleep with TIMER_ABSTIME), resuming after
/// signals. Returns at once if the deadline has passed.
#[inline]
pub fn sleep_until(deadline_ns: u64) {
    let ts = timespec(deadline_ns);
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
        let r = unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
        if r != libc::EINTR {
            return;
        }
    }
}

/// Sleep for `ns` (the deadline is computed once, so signals do not stretch it).
pub fn sleep_ns(ns: u64) {
    sleep_until(now_ns().saturating_add(ns));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absolute_sleep_reaches_its_deadline() {
        let t = now_ns();
        sleep_until(t + 2_000_000);
        assert!(now_ns() >= t + 2_000_000);
        let t = now_ns();
        sleep_until(t - 1); // in the past: returns at once
        assert!(now_ns() - t < 100_000_000);
    }
}

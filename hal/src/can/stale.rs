//! Per-message receive state and the staleness rule, kept apart from the socket so it is tested on any host.

use crate::SignalStatus;

/// What the backend knows about one received message.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MessageState {
    /// Payload of the newest frame.
    pub data: [u8; 8],
    /// Kernel receive time of the newest frame, ns (CLOCK_REALTIME, as SO_TIMESTAMPNS gives it).
    pub rx_ns: Option<u64>,
    /// Counter of the newest frame.
    pub counter: Option<i64>,
    /// Counter seen at the previous read (what "new" is measured against).
    pub counter_at_read: Option<i64>,
    /// Frames received.
    pub frames: u64,
    /// Frames dropped because their DLC was not the DBC's.
    pub bad_dlc: u64,
    /// Times a frame came with the same counter as the frame before it.
    pub repeated_counter: u64,
    /// Counter jumps (frames lost between two received frames).
    pub counter_gaps: u64,
    /// First receive time, ns (CLOCK_REALTIME).
    pub first_rx_ns: Option<u64>,
    /// The newest frame's receive time minus the last SYNC sent before it, ns (None without SYNC).
    pub sync_latency_ns: Option<u64>,
    /// `frames` at the previous read: more now means a frame arrived since.
    pub frames_at_read: u64,
}

impl MessageState {
    /// Take in a frame received at `rx_ns` with counter `counter` (when the message has one), whose
    /// counter signal is `counter_bits` wide.
    pub fn accept(&mut self, data: [u8; 8], rx_ns: u64, counter: Option<i64>, counter_bits: u32) {
        if let (Some(prev), Some(c)) = (self.counter, counter) {
            let modulo = if counter_bits >= 63 { i64::MAX } else { 1i64 << counter_bits };
            let step = (c - prev).rem_euclid(modulo);
            if step == 0 {
                self.repeated_counter += 1;
            } else if step != 1 {
                self.counter_gaps += 1;
            }
        }
        self.data = data;
        self.rx_ns = Some(rx_ns);
        self.counter = counter;
        self.frames += 1;
        self.first_rx_ns.get_or_insert(rx_ns);
    }

    /// True when the newest frame brings something the previous read did not have: always without a
    /// counter, else when the counter moved.
    pub fn counter_moved(&self) -> bool {
        match self.counter {
            None => true,
            Some(c) => self.counter_at_read != Some(c),
        }
    }

    /// True when a frame arrived since the previous read (whatever its counter).
    pub fn arrived_since_read(&self) -> bool {
        self.frames != self.frames_at_read
    }

    /// Remember the counter and the frame count as read (call once per read, after taking the statuses).
    pub fn mark_read(&mut self) {
        self.counter_at_read = self.counter;
        self.frames_at_read = self.frames;
    }
}

/// The status of a signal whose message was last received at `rx_ns` (None: never), at `now_ns`
/// (same clock), with staleness limit `limit_ns`: Missing if never received, Stale if the newest
/// frame is older than the limit or brought nothing new (its counter did not move), else Fresh.
pub fn signal_status(now_ns: u64, rx_ns: Option<u64>, limit_ns: u64, counter_moved: bool) -> SignalStatus {
    match rx_ns {
        None => SignalStatus::Missing,
        Some(t) if now_ns.saturating_sub(t) > limit_ns => SignalStatus::Stale,
        Some(_) if !counter_moved => SignalStatus::Stale,
        Some(_) => SignalStatus::Fresh,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn staleness_rule() {
        assert_eq!(signal_status(100, None, 10, true), SignalStatus::Missing);
        assert_eq!(signal_status(100, Some(90), 10, true), SignalStatus::Fresh);
        assert_eq!(signal_status(100, Some(89), 10, true), SignalStatus::Stale);
        assert_eq!(signal_status(100, Some(95), 10, false), SignalStatus::Stale);
        // A receive time after `now` (clock offset jitter) is not stale.
        assert_eq!(signal_status(100, Some(120), 10, true), SignalStatus::Fresh);
    }

    #[test]
    fn counter_decides_what_is_new() {
        let mut m = MessageState::default();
        assert!(m.counter_moved());
        m.accept([0; 8], 10, Some(254), 8);
        assert!(m.counter_moved());
        m.mark_read();
        assert!(!m.counter_moved(), "the same frame read twice is not new");
        m.accept([0; 8], 20, Some(255), 8);
        m.accept([0; 8], 30, Some(0), 8);
        assert!(m.counter_moved());
        assert_eq!((m.counter_gaps, m.repeated_counter), (0, 0), "255 -> 0 wraps");
        m.mark_read();
        m.accept([0; 8], 40, Some(0), 8);
        assert!(!m.counter_moved(), "a stuck node repeats its counter");
        assert_eq!(m.repeated_counter, 1);
        m.accept([0; 8], 50, Some(5), 8);
        assert_eq!(m.counter_gaps, 1);
        assert_eq!((m.frames, m.first_rx_ns, m.rx_ns), (5, Some(10), Some(50)));
    }
}

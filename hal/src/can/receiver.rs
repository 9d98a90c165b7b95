//! Frames in, a [`Sample`] out: the decode half of the backend without the socket, so the whole path
//! (id lookup, DLC check, counter, scaling, staleness, range) is tested on hosts without AF_CAN.

use super::layout::CanLayout;
use super::stale::{signal_status, MessageState};
use crate::{FrameInfo, Sample, Signal, SignalStatus};

/// Latency statistics, ns (fixed size: updated on the RT thread).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LatencyStats {
    /// Samples.
    pub count: u64,
    /// Smallest, ns.
    pub min_ns: u64,
    /// Largest, ns.
    pub max_ns: u64,
    /// Sum, ns (for the mean).
    pub sum_ns: u64,
}

impl LatencyStats {
    /// Add one sample.
    pub fn record(&mut self, ns: u64) {
        self.min_ns = if self.count == 0 { ns } else { self.min_ns.min(ns) };
        self.max_ns = self.max_ns.max(ns);
        self.sum_ns = self.sum_ns.saturating_add(ns);
        self.count += 1;
    }

    /// Mean, ns (0 without samples).
    pub fn mean_ns(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum_ns as f64 / self.count as f64
        }
    }
}

/// Up to this many distinct identifiers that no mapped message uses are remembered (for can-check).
pub const UNKNOWN_IDS: usize = 32;

/// The receive state of every mapped message.
#[derive(Debug, Clone)]
pub struct Receiver {
    layout: CanLayout,
    states: Vec<MessageState>,
    /// The last two SYNCs, newest first: (send time, ns CLOCK_REALTIME; answered yet). A read drains
    /// frames that may have come before the newest SYNC, so each frame's latency is taken from the last
    /// SYNC sent before its receive time; that SYNC's first answer goes into the latency statistics.
    syncs: [Option<(u64, bool)>; 2],
    latency: LatencyStats,
    /// (id with bit 31 set for extended ids, frames) of frames no mapped message has.
    unknown: [(u32, u64); UNKNOWN_IDS],
    unknown_len: usize,
    /// Frames of unmapped ids, all of them (also those past the [`UNKNOWN_IDS`] remembered).
    unknown_frames: u64,
}

impl Receiver {
    /// A receiver for `layout`, with nothing received.
    pub fn new(layout: CanLayout) -> Receiver {
        let states = vec![MessageState::default(); layout.rx.len()];
        Receiver {
            layout,
            states,
            syncs: [None; 2],
            latency: LatencyStats::default(),
            unknown: [(0, 0); UNKNOWN_IDS],
            unknown_len: 0,
            unknown_frames: 0,
        }
    }

    /// The layout.
    pub fn layout(&self) -> &CanLayout {
        &self.layout
    }

    /// Per mapped message (same order as `layout().rx`), what was received.
    pub fn states(&self) -> &[MessageState] {
        &self.states
    }

    /// SYNC to its first mapped response, ns (a late answer, drained after the next SYNC went out,
    /// counts for the SYNC it answered).
    pub fn latency(&self) -> &LatencyStats {
        &self.latency
    }

    /// Identifiers seen that no mapped message has: (id, extended, frames).
    pub fn unknown_ids(&self) -> impl Iterator<Item = (u32, bool, u64)> + '_ {
        self.unknown[..self.unknown_len].iter().map(|&(id, n)| (id & 0x1FFF_FFFF, id >> 31 == 1, n))
    }

    /// Frames of identifiers no mapped message has, all of them.
    pub fn unknown_frames(&self) -> u64 {
        self.unknown_frames
    }

    /// A SYNC went out at `t_ns` (CLOCK_REALTIME).
    pub fn sync_sent(&mut self, t_ns: u64) {
        self.syncs = [Some((t_ns, false)), self.syncs[0]];
    }

    /// Take in one data frame received at `rx_ns` (CLOCK_REALTIME). Frames of unmapped ids are counted;
    /// frames whose DLC is not the DBC's are counted and dropped (a different length is a different
    /// layout: decoding it could put any bytes into a signal).
    pub fn on_frame(&mut self, id: u32, extended: bool, data: &[u8], rx_ns: u64) {
        let Some(i) = self.layout.rx.iter().position(|m| m.id == id && m.extended == extended) else {
            self.count_unknown(id, extended);
            return;
        };
        let m = &self.layout.rx[i];
        let st = &mut self.states[i];
        if data.len() != m.dlc as usize {
            st.bad_dlc += 1;
            return;
        }
        let mut buf = [0u8; 8];
        let n = data.len().min(8);
        buf[..n].copy_from_slice(&data[..n]);
        let counter = m.counter.as_ref().map(|c| c.codec.raw(&buf));
        let bits = m.counter.as_ref().map_or(0, |c| c.codec.size());
        st.accept(buf, rx_ns, counter, bits);
        // The last SYNC sent at or before the frame: the frame's latency, and the SYNC's first answer.
        let sync = self.syncs.iter_mut().flatten().find(|(t, _)| *t <= rx_ns);
        st.sync_latency_ns = sync.map(|(t, answered)| {
            let latency = rx_ns - *t;
            if !std::mem::replace(answered, true) {
                self.latency.record(latency);
            }
            latency
        });
    }

    fn count_unknown(&mut self, id: u32, extended: bool) {
        self.unknown_frames += 1;
        let key = id | (u32::from(extended) << 31);
        if let Some(e) = self.unknown[..self.unknown_len].iter_mut().find(|e| e.0 == key) {
            e.1 += 1;
        } else if self.unknown_len < UNKNOWN_IDS {
            self.unknown[self.unknown_len] = (key, 1);
            self.unknown_len += 1;
        }
    }

    /// The sample as of `now_ns` (CLOCK_REALTIME); `mono_minus_real_ns` converts receive times to the
    /// monotonic clock of [`Sample::t_ns`], which is the receive time of the newest frame carrying
    /// x_rel (`now` on the monotonic clock if none came); its [`Sample::frame`] is that frame's counter
    /// and SYNC latency when it arrived since the previous call. Marks every message as read.
    pub fn sample(&mut self, now_ns: u64, mono_minus_real_ns: i64) -> Sample {
        let mut sig = [Signal::missing(); 4];
        let mut t_real = None;
        let mut frame = None;
        for (i, slot) in self.layout.slots.iter().enumerate() {
            let Some((mi, ti, limit)) = *slot else { continue };
            let st = &self.states[mi];
            let c = &self.layout.rx[mi].targets[ti].1;
            let status = signal_status(now_ns, st.rx_ns, limit, st.counter_moved());
            if st.rx_ns.is_none() {
                continue;
            }
            let raw = c.codec.raw(&st.data);
            let value = c.raw_to_si(raw);
            let out = c.limits.is_some_and(|(lo, hi)| !(lo..=hi).contains(&value)) || c.codec.at_rail(raw);
            let status = if status == SignalStatus::Fresh && out { SignalStatus::OutOfRange } else { status };
            sig[i] = Signal { value, status };
            if i == 2 {
                t_real = st.rx_ns;
                frame = st
                    .arrived_since_read()
                    .then_some(FrameInfo { counter: st.counter, sync_latency_ns: st.sync_latency_ns });
            }
        }
        for st in &mut self.states {
            st.mark_read();
        }
        let t = t_real.unwrap_or(now_ns) as i64 + mono_minus_real_ns;
        Sample {
            t_ns: t.max(0) as u64,
            a_base: sig[0],
            a_mass: sig[1],
            x_rel: sig[2],
            force: sig[3],
            a_unsprung: Signal::missing(),
            frame,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::config::CanConfig;
    use crate::can::layout::{parse_dbc, CanLayout};

    fn receiver() -> Receiver {
        let dbc = parse_dbc(crate::can::layout::tests_dbc(), "t.dbc").unwrap();
        Receiver::new(CanLayout::new(&CanConfig::default(), &dbc).unwrap())
    }

    /// The reference node's frame: BaseAccel, MassAccel (Intel, signed, 0.005 m/s^2), RelDisp (Motorola,
    /// signed, 1e-7 m), Counter.
    fn frame(r: &Receiver, a_base: f64, a_mass: f64, x_rel: f64, counter: i64) -> [u8; 8] {
        let m = &r.layout().rx[0];
        let mut d = [0u8; 8];
        for (i, s) in &m.targets {
            s.encode_si([a_base, a_mass, x_rel][*i], &mut d);
        }
        m.counter.as_ref().unwrap().codec.put_raw(counter, &mut d);
        d
    }

    #[test]
    fn decodes_the_reference_frame_to_its_resolution() {
        let mut r = receiver();
        let d = frame(&r, 2.71234, -9.80665, -0.0123456789, 7);
        r.sync_sent(1_000);
        r.on_frame(385, false, &d, 1_250);
        let s = r.sample(1_300, 5_000);
        assert!((s.a_base.value - 2.71234).abs() <= 0.0025 + 1e-12, "{s:?}");
        assert!((s.a_mass.value - -9.80665).abs() <= 0.0025 + 1e-12, "{s:?}");
        assert!((s.x_rel.value - -0.0123456789).abs() <= 0.5e-7 + 1e-15, "{s:?}");
        assert!(s.core_usable());
        assert_eq!(s.force.status, SignalStatus::Missing);
        assert_eq!(s.t_ns, 6_250, "x_rel's receive time on the monotonic clock");
        assert_eq!(r.latency().count, 1);
        assert_eq!(r.latency().max_ns, 250);
    }

    #[test]
    fn each_sample_carries_its_frames_counter_and_sync_latency() {
        let mut r = receiver();
        // Before any frame, and a frame before any SYNC: a counter, no latency.
        assert_eq!(r.sample(0, 0).frame, None);
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 41), 500);
        assert_eq!(r.sample(600, 0).frame, Some(FrameInfo { counter: Some(41), sync_latency_ns: None }));
        // The answer to a SYNC: its counter as received and rx - SYNC.
        r.sync_sent(1_000_000);
        r.on_frame(385, false, &frame(&r, 1.0, 2.0, 3e-3, 42), 1_004_321);
        let s = r.sample(1_010_000, 0);
        assert_eq!(s.frame, Some(FrameInfo { counter: Some(42), sync_latency_ns: Some(4_321) }));
        assert!(s.core_usable());
        // No frame since the last read: no frame info (the signals are stale by the counter).
        r.sync_sent(2_000_000);
        let s = r.sample(2_001_000, 0);
        assert_eq!((s.frame, s.x_rel.status), (None, SignalStatus::Stale));
        // A late answer to that SYNC, drained after the next SYNC went out: measured from the SYNC
        // before it, not from the newest one.
        r.sync_sent(3_000_000);
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 43), 2_900_000);
        assert_eq!(r.sample(3_100_000, 0).frame, Some(FrameInfo { counter: Some(43), sync_latency_ns: Some(900_000) }));
        // Two answers in one read: the newest frame's.
        r.sync_sent(4_000_000);
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 44), 4_000_700);
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 45), 4_000_900);
        assert_eq!(r.sample(4_001_000, 0).frame, Some(FrameInfo { counter: Some(45), sync_latency_ns: Some(900) }));
        // A stuck node repeating its counter: the frame arrived, with the counter it carried.
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 45), 4_500_000);
        let s = r.sample(4_501_000, 0);
        assert_eq!((s.frame.and_then(|f| f.counter), s.x_rel.status), (Some(45), SignalStatus::Stale));
        // A wrong-DLC frame is no frame.
        r.on_frame(385, false, &[0u8; 7], 4_600_000);
        assert_eq!(r.sample(4_601_000, 0).frame, None);

        // The statistics took each SYNC's first answer once, the late one for the SYNC it answered
        // (4 321, 900 000 and 700 ns); the SYNC at 3 ms never got one.
        let l = r.latency();
        assert_eq!((l.count, l.min_ns, l.max_ns), (3, 700, 900_000), "{l:?}");

        // A message without a counter: the frame is there, its counter is not.
        let dbc = parse_dbc(crate::can::layout::tests_dbc(), "t.dbc").unwrap();
        let cfg = CanConfig { counters: Default::default(), ..CanConfig::default() };
        let mut r = Receiver::new(CanLayout::new(&cfg, &dbc).unwrap());
        r.sync_sent(10);
        r.on_frame(385, false, &[0u8; 8], 25);
        assert_eq!(r.sample(30, 0).frame, Some(FrameInfo { counter: None, sync_latency_ns: Some(15) }));
    }

    #[test]
    fn staleness_counter_dlc_range_and_unknown_ids() {
        let mut r = receiver();
        assert_eq!(r.sample(0, 0).x_rel.status, SignalStatus::Missing);
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 1), 1_000_000);
        assert!(r.sample(1_100_000, 0).core_usable());
        // Read again with no new frame: the counter did not move.
        assert_eq!(r.sample(1_200_000, 0).a_base.status, SignalStatus::Stale);
        // A new frame, read too late: older than 1.5 periods (750 us).
        r.on_frame(385, false, &frame(&r, 0.0, 0.0, 0.0, 2), 2_000_000);
        assert_eq!(r.sample(2_750_001, 0).a_mass.status, SignalStatus::Stale);
        // A frame of another DLC is dropped and counted: the value read stays the last good one.
        r.on_frame(385, false, &[0x55u8; 7], 3_000_000);
        assert_eq!(r.states()[0].bad_dlc, 1);
        assert_eq!(r.states()[0].rx_ns, Some(2_000_000));
        // Rail values are out of range.
        r.on_frame(385, false, &frame(&r, 1e6, 0.0, 0.0, 3), 4_000_000);
        let s = r.sample(4_000_001, 0);
        assert_eq!(s.a_base.status, SignalStatus::OutOfRange);
        assert_eq!(s.a_mass.status, SignalStatus::Fresh);
        r.on_frame(0x123, false, &[1, 2], 5);
        r.on_frame(0x123, false, &[1, 2], 6);
        r.on_frame(0x123, true, &[1, 2], 7);
        let u: Vec<_> = r.unknown_ids().collect();
        assert_eq!(u, vec![(0x123, false, 2), (0x123, true, 1)]);
        // The extended id 0x181 is not the standard one.
        r.on_frame(385, true, &[0u8; 8], 8);
        assert_eq!(r.unknown_frames(), 4);
    }
}

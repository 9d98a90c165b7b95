//! The RT thread's end of the log channel.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crossbeam_channel::Sender;

use crate::events::LogMsg;

/// Where the RT thread pushes its [`LogMsg`]s. Cheap to clone (a channel handle and a counter).
///
/// `push` is a lock-free `try_send` into a bounded array channel: it never blocks, never allocates and
/// never makes a system call (the logger thread polls the channel rather than sleeping on it, so there is
/// no waiter to wake). A full channel, or a logger that has finished, counts a drop.
#[derive(Clone)]
pub struct LogSink {
    tx: Option<Sender<LogMsg>>,
    dropped: Arc<AtomicU64>,
}

impl LogSink {
    pub(crate) fn new(tx: Sender<LogMsg>, dropped: Arc<AtomicU64>) -> LogSink {
        LogSink { tx: Some(tx), dropped }
    }

    /// A sink for runs with logging off: `push` returns true and discards.
    pub fn disabled() -> LogSink {
        LogSink { tx: None, dropped: Arc::new(AtomicU64::new(0)) }
    }

    /// Queue `msg` for the logger. False, and a counted drop, if the channel is full or the logger is gone.
    #[inline]
    pub fn push(&self, msg: LogMsg) -> bool {
        match &self.tx {
            None => true,
            Some(tx) => match tx.try_send(msg) {
                Ok(()) => true,
                Err(_) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                    false
                }
            },
        }
    }

    /// Messages dropped so far (channel full or logger gone).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// True for [`LogSink::disabled`].
    pub fn is_disabled(&self) -> bool {
        self.tx.is_none()
    }

    /// Waits while the channel is full: for producers that are not real-time (lockstep runs, replay,
    /// benchmarks, tests), which must lose nothing. It sleeps rather than blocks in the channel, so the
    /// logger never has a waiting sender to wake (as with the RT thread). Never call it on the RT thread.
    pub fn push_waiting(&self, mut msg: LogMsg) -> bool {
        let Some(tx) = &self.tx else { return true };
        loop {
            match tx.try_send(msg) {
                Ok(()) => return true,
                Err(crossbeam_channel::TrySendError::Full(m)) => {
                    msg = m;
                    std::thread::sleep(std::time::Duration::from_micros(200));
                }
                Err(crossbeam_channel::TrySendError::Disconnected(_)) => return false,
            }
        }
    }
}

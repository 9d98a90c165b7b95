//! What the control thread hands the RT loop, and how the loop hands back what it must not free.
//!
//! Requests are validated and built (allocated) on the control thread and moved through a bounded
//! lock-free channel; the loop `try_recv`s them at a cycle boundary. A plan the loop is done with goes
//! back through `retired`, so that its memory is freed off the RT thread.

use controllers::LawKind;
use crossbeam_channel::{Receiver, Sender};

use crate::experiment::Schedule;

/// One operator request, whole.
pub enum RtRequest {
    /// Switch to this law (validated); the estimator keeps its state.
    SetLaw(LawKind),
    /// Run this plan from the cycle that takes it (built and checked against the config).
    StartExperiment(Box<Schedule>),
    /// Stop the plan started from the socket, if one runs, and go back to the state before it.
    StopExperiment,
}

/// The RT loop's ends of the control channels.
pub struct Mailbox {
    /// Requests, taken with `try_recv` at cycle boundaries.
    pub requests: Receiver<RtRequest>,
    /// Plans the loop is done with (or refused), to be dropped by the control thread.
    pub retired: Sender<Box<Schedule>>,
}

/// The control thread's ends.
pub struct MailboxSender {
    /// Where requests go.
    pub requests: Sender<RtRequest>,
    /// Where finished plans come back; drained (and freed) by the control thread.
    pub retired: Receiver<Box<Schedule>>,
}

/// A connected pair: `depth` requests may wait for the loop.
pub fn mailbox(depth: usize) -> (MailboxSender, Mailbox) {
    let (req_tx, req_rx) = crossbeam_channel::bounded(depth);
    // Room for every plan in flight: one running, one refused, one stopping; the loop keeps a plan it
    // could not hand back and retries next cycle rather than freeing it.
    let (ret_tx, ret_rx) = crossbeam_channel::bounded(4);
    (MailboxSender { requests: req_tx, retired: ret_rx }, Mailbox { requests: req_rx, retired: ret_tx })
}

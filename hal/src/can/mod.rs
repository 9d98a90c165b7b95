//! The SocketCAN backend: frames described by a DBC file, DBC signals mapped to rig signals by
//! `[can]` (docs/can.md).
//!
//! - [`codec`]: one signal's bit layout and scaling (Intel and Motorola, signed and unsigned).
//! - [`layout`]: the DBC (parsed by `can-dbc`) compiled against the mapping, with the config errors.
//! - [`stale`], [`receiver`]: frames in, a [`crate::Sample`] out, with staleness and counters (no socket).
//! - [`rig`]: [`CanRig`], the socket side (SYNC, draining, timestamps, error frames, the command frame).
//! - [`busload`]: frame lengths on the wire and the bus load of a cycle.

pub mod busload;
pub mod codec;
pub mod config;
pub mod layout;
pub mod receiver;
pub mod rig;
pub mod stale;

pub use codec::SignalCodec;
pub use config::{CanConfig, CommandConfig, SignalRef, SignalsConfig, CANOPEN_SYNC_ID};
pub use layout::{CanConfigError, CanLayout, CompiledSignal, RIG_SIGNALS};
pub use receiver::{LatencyStats, Receiver};
pub use rig::{CanCounters, CanRig};

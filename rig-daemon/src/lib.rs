//! The rig daemon's library: the control cycle, its runners, sweeps, analysis and the CLI commands.
//!
//! See docs/architecture.md for how the crates fit together.

pub mod analysis;
pub mod backend;
pub mod bench;
pub mod can;
pub mod cli;
pub mod comedi_backend;
pub mod comedi_config;
pub mod commands;
pub mod config;
pub mod control;
pub mod cycle;
pub mod damper_map_cmd;
pub mod daq_check;
pub mod events;
pub mod experiment;
pub mod export;
pub mod hal_events;
pub mod histogram;
pub mod lockstep;
pub mod log;
pub mod plot;
pub mod predict;
pub mod record;
pub mod replay;
pub mod report;
pub mod rt;
pub mod safety;
pub mod summary;
pub mod sweep;

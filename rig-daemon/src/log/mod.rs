//! The MCAP logger (being written).

mod config;
pub use config::LogConfig;

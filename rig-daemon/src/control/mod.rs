//! Operator control while the rig runs (docs/control.md): a Unix domain socket served off the RT
//! thread ([`server`]), a small versioned NDJSON protocol ([`protocol`]) and the `rig ctl` client
//! ([`client`]). Accepted changes reach the RT loop through a bounded lock-free mailbox and apply whole
//! at a cycle boundary; nothing on the socket can pass I_max (the loop clamps) or disable the
//! fail-safe (it can only force it).

pub mod client;
pub mod protocol;
pub mod server;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// `[control]`: the control socket.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Serve the socket (off by default: /run/rig needs the service's RuntimeDirectory).
    pub enabled: bool,
    /// Socket path.
    pub socket: PathBuf,
    /// Socket mode, octal, e.g. "0660".
    pub mode: String,
    /// Group the socket is given to (e.g. "rig"); none: the daemon's own.
    pub group: Option<String>,
    /// Laws an operator may switch to; empty: all.
    pub allowed_laws: Vec<String>,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            socket: PathBuf::from("/run/rig/control.sock"),
            mode: "0660".into(),
            group: None,
            allowed_laws: Vec::new(),
        }
    }
}

impl ControlConfig {
    /// The mode as bits.
    pub fn mode(&self) -> anyhow::Result<u32> {
        let m = u32::from_str_radix(self.mode.trim_start_matches("0o"), 8)
            .map_err(|_| anyhow::anyhow!("control.mode = {:?}: not an octal mode such as \"0660\"", self.mode))?;
        if m > 0o777 {
            anyhow::bail!("control.mode = {:?}: must be at most 0777", self.mode);
        }
        Ok(m)
    }

    /// Check the fields (names in `allowed_laws`, the mode).
    pub fn validate(&self) -> anyhow::Result<()> {
        self.mode()?;
        for l in &self.allowed_laws {
            if !controllers::laws::LAW_NAMES.contains(&l.as_str()) {
                anyhow::bail!(
                    "control.allowed_laws: {l:?} is not a law; use {}",
                    controllers::laws::LAW_NAMES.join(", ")
                );
            }
        }
        Ok(())
    }
}

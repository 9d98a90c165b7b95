//! What the log says about its run: the daemon config and the experiment plan, from its metadata.

use std::collections::BTreeMap;
use std::path::Path;

use sim_hal::DamperConfig;

use crate::config::DaemonConfig;
use crate::experiment::PlanSpec;

/// The run behind a log, as far as its metadata tells.
#[derive(Debug, Clone, Default)]
pub(crate) struct LogContext {
    /// The daemon config, when it parses.
    pub config: Option<DaemonConfig>,
    /// The expanded plan, when the log has one and it parses.
    pub plan: Option<PlanSpec>,
    /// Control period, ns (0 until known).
    pub period_ns: u64,
    /// Backend name.
    pub backend: String,
    /// True once a "config" record was seen.
    pub saw_config: bool,
    /// True once an "experiment" record was seen (parsed or not).
    pub saw_plan: bool,
}

impl LogContext {
    /// Take in a metadata record; problems become `warnings`.
    pub fn metadata(&mut self, path: &Path, name: &str, map: &BTreeMap<String, String>, warnings: &mut Vec<String>) {
        match name {
            "config" if !self.saw_config => {
                self.saw_config = true;
                self.period_ns = map.get("period_ns").and_then(|v| v.parse().ok()).unwrap_or(0);
                self.backend = map.get("backend").cloned().unwrap_or_default();
                match map.get("config_toml").map(String::as_str) {
                    Some(text) if !text.trim().is_empty() => match DaemonConfig::parse(text, path) {
                        Ok(c) => self.config = Some(c),
                        Err(e) => warnings.push(format!(
                            "the logged config does not parse ({e}); no natural frequency or damper from it"
                        )),
                    },
                    _ => warnings.push("the log's config metadata has no config_toml".into()),
                }
            }
            "experiment" if !self.saw_plan => {
                self.saw_plan = true;
                match map.get("plan_json").map(|t| serde_json::from_str::<PlanSpec>(t)) {
                    Some(Ok(p)) => self.plan = Some(p),
                    Some(Err(e)) => warnings.push(format!(
                        "the log's experiment plan does not parse ({e}); steps get basic statistics only"
                    )),
                    None => warnings.push("the log's experiment metadata has no plan_json".into()),
                }
            }
            _ => {}
        }
    }

    /// Natural frequency for eta: the plan's override, else the config's plant.
    pub fn natural_freq_hz(&self) -> Option<f64> {
        let f = self
            .plan
            .as_ref()
            .and_then(|p| p.natural_freq_hz)
            .or_else(|| self.config.as_ref().map(|c| c.sim.plant.natural_freq_hz()))?;
        (f.is_finite() && f > 0.0).then_some(f)
    }

    /// The ideal damper's (zeta_max, i_max), when the logged config's damper is the ideal one.
    pub fn ideal_damper(&self) -> Option<(f64, f64)> {
        match &self.config.as_ref()?.sim.damper {
            DamperConfig::Ideal(d) => Some((d.zeta_max, d.i_max)),
            _ => None,
        }
    }

    /// Damper model name of the logged config.
    pub fn damper_name(&self) -> Option<String> {
        self.config.as_ref().map(|c| c.sim.damper.model_name().to_string())
    }

    /// Control period, s (2 kHz when the log does not say).
    pub fn period_s(&self) -> f64 {
        if self.period_ns > 0 {
            self.period_ns as f64 * 1e-9
        } else {
            5e-4
        }
    }
}

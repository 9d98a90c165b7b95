//! `rig ctl`: send one request to the daemon's control socket and print the reply (human-readable
//! by default, the raw JSON with `--json`); `watch` repeats `status` as a live line.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

use anyhow::{bail, Context as _};

/// Send `request` (one JSON object) and return the reply line.
pub fn request(socket: &Path, request: &serde_json::Value) -> anyhow::Result<serde_json::Value> {
    let mut s = UnixStream::connect(socket).with_context(|| {
        format!("connecting to {}: is the daemon running with [control] enabled = true?", socket.display())
    })?;
    s.set_read_timeout(Some(Duration::from_secs(10)))?;
    writeln!(s, "{request}")?;
    let mut line = String::new();
    BufReader::new(&s).read_line(&mut line).context("reading the reply")?;
    if line.is_empty() {
        bail!("{}: the daemon closed the connection without a reply", socket.display());
    }
    serde_json::from_str(&line).with_context(|| format!("the reply is not JSON: {line:?}"))
}

/// The request a `rig ctl` command line describes.
pub fn build(command: &str, args: &[String]) -> anyhow::Result<serde_json::Value> {
    Ok(match (command, args) {
        ("status" | "watch", []) => serde_json::json!({ "cmd": "status" }),
        ("set-law", [name, rest @ ..]) => {
            let mut law =
                serde_json::to_value(controllers::LawKind::from_name(name).map_err(|e| anyhow::anyhow!("{e}"))?)?;
            for kv in rest {
                let Some((k, v)) = kv.split_once('=') else { bail!("set-law {name}: '{kv}' is not KEY=VALUE") };
                let v: f64 = v.parse().with_context(|| format!("set-law {name}: '{v}' is not a number"))?;
                law[k] = v.into();
            }
            serde_json::json!({ "cmd": "set-law", "law": law })
        }
        ("set-param", [kv]) => {
            let Some((k, v)) = kv.split_once('=') else { bail!("set-param: '{kv}' is not KEY=VALUE") };
            let v: f64 = v.parse().with_context(|| format!("set-param: '{v}' is not a number"))?;
            serde_json::json!({ "cmd": "set-param", "name": k, "value": v })
        }
        ("start-experiment", [plan]) => {
            let text = std::fs::read_to_string(plan).with_context(|| format!("start-experiment: reading {plan}"))?;
            let name = Path::new(plan).file_name().map_or(plan.clone(), |n| n.to_string_lossy().into_owned());
            serde_json::json!({ "cmd": "start-experiment", "plan_toml": text, "name": name })
        }
        (
            "stop-experiment" | "start-recording" | "stop-recording" | "fail-safe" | "clear-fail-safe" | "shutdown",
            [],
        ) => serde_json::json!({ "cmd": command }),
        _ => bail!(
            "rig ctl {command} {}: unknown command or wrong arguments; use status, watch, set-law LAW [k=v ...], \
             set-param k=v, start-experiment PLAN.toml, stop-experiment, start-recording, stop-recording, \
             fail-safe, clear-fail-safe, shutdown",
            args.join(" ")
        ),
    })
}

/// One line for humans.
pub fn human(reply: &serde_json::Value) -> String {
    if reply["ok"] != true {
        return format!("refused: {}", reply["error"].as_str().unwrap_or("?"));
    }
    if reply.get("state").is_some() {
        let law = &reply["law"];
        let experiment = match &reply["experiment"] {
            serde_json::Value::Null => String::new(),
            e => format!(" experiment {} step {}/{}", e["name"].as_str().unwrap_or(""), e["step"], e["steps"]),
        };
        let latency = match &reply["latency_us"] {
            serde_json::Value::Null => String::new(),
            l => format!(
                " latency p99 {:.0} us max {:.0} us",
                l["p99"].as_f64().unwrap_or(f64::NAN),
                l["max"].as_f64().unwrap_or(f64::NAN)
            ),
        };
        let recording = if reply["recording"] == true { "on" } else { "off" };
        return format!(
            "{} cycle {} law {} current {:.4} A fail-safe {} overruns {}{latency} log drops {} recording \
             {recording}{experiment}",
            reply["state"].as_str().unwrap_or("?"),
            reply["cycle"],
            crate::experiment::law_label(
                &serde_json::from_value(law.clone()).unwrap_or(controllers::LawKind::Passive { fraction: 0.0 })
            ),
            reply["current_a"].as_f64().unwrap_or(f64::NAN),
            match (reply["fail_safe"].as_str(), reply["operator_fail_safe"] == true) {
                (_, true) => "operator (latched)".to_string(),
                (Some(c), false) => c.to_string(),
                (None, false) => "no".to_string(),
            },
            reply["overruns"],
            reply["log_dropped"],
        );
    }
    let mut m = reply.clone();
    if let Some(o) = m.as_object_mut() {
        o.remove("v");
        o.remove("ok");
    }
    format!("ok {m}")
}

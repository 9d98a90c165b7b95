//! The control socket's protocol, version 1 (docs/control.md): one JSON object per line each way.
//!
//! Requests are tagged by `cmd`; unknown commands and unknown fields are refused. Every reply has
//! `v` (the protocol version) and `ok`; a refusal has `error`, which names what was wrong.

use controllers::LawKind;
use serde::{Deserialize, Serialize};

/// Protocol version in every reply.
pub const VERSION: u32 = 1;
/// Longest request line accepted, bytes (a longer one is refused and the connection closed).
pub const MAX_LINE: usize = 16 * 1024;

/// A request. The field-less commands are empty struct variants so that unknown fields are refused
/// for them too (serde ignores extra fields of unit variants).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "cmd", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Request {
    /// The loop's state.
    Status {},
    /// Switch law (whole, at the next cycle boundary; the estimator keeps its state).
    SetLaw {
        /// The law and its parameters, as `[cycle.law]`.
        law: LawKind,
    },
    /// Change one parameter of the law in force.
    SetParam {
        /// `beta`, `gamma`, `fraction`, `delta_m`.
        name: String,
        /// The new value.
        value: f64,
    },
    /// Run an experiment plan now (checked against the config first); it gets a log file of its own.
    StartExperiment {
        /// The plan, as TOML text (docs/experiments.md); `rig ctl` sends the file's contents.
        plan_toml: String,
        /// Where the plan came from, for messages (e.g. its file name).
        #[serde(default)]
        name: Option<String>,
    },
    /// Stop the experiment started from the socket; the rig goes back to its state before it.
    StopExperiment {},
    /// Write the log again (a new file).
    StartRecording {},
    /// Stop writing the log (the current file is closed, complete); the loop goes on.
    StopRecording {},
    /// Force the fail-safe current; latched until `clear-fail-safe`.
    FailSafe {},
    /// Release the operator's fail-safe latch.
    ClearFailSafe {},
    /// Stop the daemon (as SIGTERM).
    Shutdown {},
}

/// Parse one request line; the error text is what the client is told.
pub fn parse(line: &str) -> Result<Request, String> {
    let req: Request = serde_json::from_str(line.trim()).map_err(|e| {
        format!(
            "bad request: {e}; send one JSON object per line, e.g. {{\"cmd\":\"status\"}} (commands: status, set-law, \
             set-param, start-experiment, stop-experiment, start-recording, stop-recording, fail-safe, \
             clear-fail-safe, shutdown)"
        )
    })?;
    if let Request::SetParam { value, name } = &req {
        if !value.is_finite() {
            return Err(format!("set-param {name}: {value} is not a finite number"));
        }
    }
    Ok(req)
}

/// A reply line (without the newline).
pub fn reply(ok: bool, body: serde_json::Value) -> String {
    let mut v = match body {
        serde_json::Value::Object(m) => serde_json::Value::Object(m),
        serde_json::Value::Null => serde_json::json!({}),
        other => serde_json::json!({ "result": other }),
    };
    v["v"] = VERSION.into();
    v["ok"] = ok.into();
    v.to_string()
}

/// A refusal.
pub fn refusal(error: impl Into<String>) -> String {
    reply(false, serde_json::json!({ "error": error.into() }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_parse_and_bad_ones_say_why() {
        assert_eq!(parse("{\"cmd\":\"status\"}\n"), Ok(Request::Status {}));
        assert_eq!(
            parse(r#"{"cmd":"set-law","law":{"law":"nrs","beta":0.0,"gamma":0.6}}"#),
            Ok(Request::SetLaw { law: LawKind::Nrs { beta: 0.0, gamma: 0.6 } })
        );
        for (bad, want) in [
            ("status", "bad request"),
            ("{\"cmd\":\"explode\"}", "explode"),
            ("{\"cmd\":\"status\",\"extra\":1}", "extra"),
            ("{\"cmd\":\"set-law\",\"law\":{\"law\":\"warp\"}}", "warp"),
            ("{\"cmd\":\"set-param\",\"name\":\"beta\"}", "value"),
            ("", "bad request"),
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(want), "{bad}: {e}");
        }
        let r: serde_json::Value = serde_json::from_str(&refusal("no")).unwrap();
        assert_eq!((r["v"].as_u64(), r["ok"].as_bool(), r["error"].as_str()), (Some(1), Some(false), Some("no")));
    }

    #[test]
    fn random_input_never_panics_the_parser() {
        // A property test with many random inputs: printable noise, JSON-ish fragments, and mutations
        // of valid requests. The parser must return, never panic.
        let valid = r#"{"cmd":"set-law","law":{"law":"rakheja-sankar","beta":0.1}}"#.as_bytes();
        let alphabet = br#"{}[]":,0123456789.-eE abcdfgilmnoprstuvw\"#;
        let mut s: u64 = 0x1234_5678;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for i in 0..20_000 {
            let len = (next() % 120) as usize;
            let bytes: Vec<u8> = if i % 2 == 0 {
                (0..len).map(|_| alphabet[(next() % alphabet.len() as u64) as usize]).collect()
            } else {
                let mut v = valid.to_vec();
                for _ in 0..(1 + next() % 4) {
                    let at = (next() % v.len() as u64) as usize;
                    v[at] = alphabet[(next() % alphabet.len() as u64) as usize];
                }
                v
            };
            let _ = parse(&String::from_utf8_lossy(&bytes));
        }
    }
}

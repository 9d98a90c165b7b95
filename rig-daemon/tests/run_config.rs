//! `rig check-config`: one test per class of config error, pinning that the message names the field's
//! path and what is allowed; the shipped configs pass; `rig run` refuses the same configs (exit 2)
//! before touching anything.

use std::path::PathBuf;
use std::process::{Command, Output};

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn rig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().expect("run rig")
}

/// check-config on `text`: must fail with exit 2 and a message containing every one of `wants`.
fn rejects(name: &str, text: &str, wants: &[&str]) -> String {
    let path = write(name, text);
    let o = rig(&["check-config", path.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr).trim().to_string();
    assert_eq!(o.status.code(), Some(2), "{name}: {err}");
    assert!(o.stdout.is_empty(), "{name}: nothing on stdout");
    assert!(err.starts_with(&format!("rig: {}", path.display())), "{name}: the file is named: {err}");
    for w in wants {
        assert!(err.contains(w), "{name}: {err:?} does not contain {w:?}");
    }
    println!("{err}");
    err
}

#[test]
fn unknown_field() {
    rejects(
        "unknown-field",
        "[rt]\npriority = 80\nprioity = 90\n",
        &[":3:1: rt.prioity: unknown field `prioity`", "expected one of `priority`, `cpu`"],
    );
    rejects("unknown-table", "[rtt]\n", &["rtt: unknown field `rtt`", "`backend`, `sim`, `cycle`, `rt`"]);
}

#[test]
fn bad_type() {
    rejects(
        "bad-type",
        "[rt]\npriority = \"high\"\n",
        &[":2:12: rt.priority: invalid type: string \"high\"", "expected i64"],
    );
    rejects(
        "bad-type-tagged",
        "[sim.damper]\nmodel = \"mr\"\nc1 = \"fifty\"\n",
        &[":3:1: sim.damper.c1: invalid type: string \"fifty\", expected f64"],
    );
}

#[test]
fn out_of_range_priority() {
    rejects("priority", "[rt]\npriority = 120\n", &["rt.priority = 120: must be in 1..=99"]);
    rejects("priority-zero", "[rt]\npriority = 0\n", &["rt.priority = 0: must be in 1..=99"]);
}

#[test]
fn fail_safe_above_i_max() {
    rejects(
        "fail-safe",
        "[cycle.limits]\ni_max_a = 0.4\nfail_safe_a = 0.5\n",
        &["cycle.limits.fail_safe_a = 0.5: must be a finite number in [0, 0.4]"],
    );
}

#[test]
fn unknown_backend_kind() {
    rejects(
        "backend",
        "[backend]\nkind = \"socketcan\"\n",
        &[":2:8: backend.kind: unknown backend \"socketcan\": must be one of \"sim\""],
    );
}

#[test]
fn bad_law_parameter() {
    rejects(
        "law-beta",
        "[cycle.law]\nlaw = \"nrs\"\nbeta = 0.9\ngamma = 0.7\n",
        &["cycle.law.beta = 0.9: must not exceed law.gamma = 0.7", "0 <= beta <= Gamma <= 1"],
    );
    rejects(
        "law-name",
        "[cycle.law]\nlaw = \"rs\"\n",
        &[":2:7: cycle.law.law: unknown variant `rs`", "`passive`, `rakheja-sankar`, `nrs`"],
    );
    rejects("law-missing", "[cycle.law]\nlaw = \"lrd\"\n", &["cycle.law.delta_m: missing field `delta_m`"]);
}

#[test]
fn physics_step_not_dividing_the_period() {
    rejects(
        "physics-step",
        "[sim]\nperiod_ns = 500000\nphysics_step_ns = 70000\n",
        &["sim.physics_step_ns = 70000: must divide period_ns = 500000 into 10 to 100000 sub-steps", "e.g. 50000"],
    );
}

#[test]
fn toml_syntax_error_shows_file_and_line() {
    rejects("syntax", "[rt]\npriority = 80\n[overrun\n", &[":3:9: TOML syntax error"]);
}

#[test]
fn overrun_and_stall_fields() {
    rejects(
        "recover",
        "[overrun]\nrecover_after_s = -1\n",
        &["overrun.recover_after_s = -1: must be a finite number of seconds in [0, 1e6]"],
    );
    rejects(
        "on-refused",
        "[rt]\non_refused = \"ignore\"\n",
        &["rt.on_refused: unknown variant `ignore`, expected `best-effort` or `fail`"],
    );
    rejects(
        "stalls",
        "[test]\nstalls = [{ at_cycle = 100, periods = 3 }, { at_cycle = 103, periods = 1 }]\n",
        &["test.stalls[1].at_cycle = 103: must be at least 104"],
    );
}

#[test]
fn shipped_configs_pass_and_nothing_is_written() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/");
    let o = rig(&["check-config", &format!("{root}default.toml")]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.starts_with("ok: sim backend") && out.contains("law nrs (beta 0, gamma 0.7)"), "{out}");
    assert!(out.contains("5 to 15 Hz log sweep over 30 s") && out.contains("for 30 s"), "{out}");
    // check-config builds everything but starts nothing: no log directory appears.
    let logs = std::env::temp_dir().join(format!("rig-config-logs-{}", std::process::id()));
    let path = write("with-logs", &format!("[log]\ndir = \"{}\"\n", logs.display()));
    let o = rig(&["check-config", path.to_str().unwrap()]);
    assert!(o.status.success());
    assert!(!logs.exists(), "check-config must not create the log directory");
}

#[test]
fn run_refuses_a_bad_config_before_starting() {
    let path = write("run-bad", "[rt]\npriority = 120\n");
    let o = rig(&["run", "--config", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("rt.priority = 120: must be in 1..=99"), "{err}");
    assert!(o.stdout.is_empty());
    let o = rig(&["run", "--config", "/nonexistent/rig.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/rig.toml: cannot read"));
}

/// The CAN backend's DBC problems, at `check-config` (the same check `rig run` makes before it opens
/// the interface): each names the file or the message and signal, and the fix.
#[test]
fn bad_dbc_files_and_mappings_are_named() {
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/qemu/can-guest.toml")).unwrap();
    let good =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/can/rig-sensor-node.dbc")).unwrap();
    let with_dbc = |name: &str, dbc: &str, extra: &str| {
        let path = write(&format!("{name}-dbc"), "").with_extension("dbc");
        std::fs::write(&path, dbc).unwrap();
        let text = base.replace("dbc = \"config/can/rig-sensor-node.dbc\"", &format!("dbc = \"{}\"", path.display()));
        assert_ne!(text, base, "tests/qemu/can-guest.toml changed");
        (format!("{text}\n{extra}"), path)
    };
    let (text, path) = with_dbc("garbage", "BO_ 385 Broken: x Node\n", "");
    rejects("dbc-garbage", &text, &["can.dbc", &path.display().to_string(), "not a valid DBC file"]);
    let (text, _) = with_dbc("nosignal", &good.replace("SG_ RelDisp ", "SG_ RelDisplacement "), "");
    rejects("dbc-nosignal", &text, &["can.signals.x_rel.signal", "RelDisp", "SensorNode_Data", "use one of"]);
    let (text, _) =
        with_dbc("short", &good.replace("SG_ BaseAccel : 0|16@1- (0.005,0)", "SG_ BaseAccel : 0|8@1- (0.005,0)"), "");
    rejects("dbc-short", &text, &["can.signals.a_base.signal", "BaseAccel", "SensorNode_Data", "8 bits", "widen"]);
    let (text, path) = with_dbc("current", &good, "[cycle.limits]\ni_max_a = 0.8\n");
    rejects("dbc-current", &text, &["cycle.limits.i_max_a", "0.8", "DamperCurrent", &path.display().to_string()]);
}

/// The shaker drive swings to +/- the excitation's amplitude; ShakerDrive (16 bits of 1 um) holds
/// +/-32.768 mm. A larger amplitude, in the config or in an experiment step, is refused at start
/// (naming the signal, its message, the DBC, the range and the fix); the largest that fits is not.
#[test]
fn shaker_drive_beyond_its_signal_is_refused() {
    let base = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/qemu/can-guest.toml")).unwrap();
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/can/rig-sensor-node.dbc");
    let base = base.replace("dbc = \"config/can/rig-sensor-node.dbc\"", &format!("dbc = \"{dbc}\""));
    let amplitude = |a: &str| {
        let text = base.replace("amplitude_m = 0.002\n", &format!("amplitude_m = {a}\n"));
        assert_ne!(text, base, "tests/qemu/can-guest.toml changed");
        text
    };
    let err = rejects(
        "shaker-too-far",
        &amplitude("0.05"),
        &["sim.excitation.amplitude_m = 0.05", "ShakerDrive", "Rig_Command", dbc, "[-0.032768, 0.032767] m", "widen"],
    );
    assert!(err.contains("lower the amplitude"), "{err}");
    // The edge: 32.767 mm is the signal's largest positive value.
    let ok = rig(&["check-config", write("shaker-edge", &amplitude("0.032767")).to_str().unwrap()]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    rejects("shaker-just-over", &amplitude("0.0328"), &["sim.excitation.amplitude_m = 0.0328", "ShakerDrive"]);
    // An experiment step's excitation goes through the same drive.
    let plan = write(
        "shaker-plan",
        "name = \"far\"\n[[block]]\nkind = \"step\"\nname = \"big\"\nlaw = { law = \"passive\" }\nduration_s = 1.0\n\
         excitation = { kind = \"sine\", amplitude_m = 0.04, freq_hz = 5.0 }\n",
    );
    let good = write("shaker-plan-cfg", &base);
    let o = rig(&["check-config", good.to_str().unwrap(), "--experiment", plan.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "the plan's 40 mm step was accepted");
    for w in ["excitation.amplitude_m = 0.04", "ShakerDrive", "[-0.032768, 0.032767] m"] {
        assert!(err.contains(w), "{err:?} does not contain {w:?}");
    }
    println!("{err}");
}

//! `rig analyze` on real log files: table, JSON and plots out, bad files named.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use controllers::current_map::CurrentMapConfig;
use controllers::LawKind;
use rig_daemon::analysis::fixtures::write_lockstep_plan;
use rig_daemon::config::DaemonConfig;
use sim_hal::{DamperConfig, Excitation, IdealDamperConfig, SensorsConfig};

fn rig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().expect("run rig")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-analyze-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A two-point passive/R-S sweep plus a spectrum step on the ideal damper, in lockstep.
fn sweep_log(dir: &Path) -> PathBuf {
    let mut cfg = DaemonConfig::default();
    cfg.sim.damper = DamperConfig::Ideal(IdealDamperConfig { zeta_max: 0.8, i_max: 0.4, response_time_s: 0.0 });
    cfg.sim.sensors = SensorsConfig::ideal();
    cfg.sim.excitation = Excitation::None;
    cfg.cycle.law = LawKind::Passive { fraction: 1.0 };
    let plan = rig_daemon::experiment::parse(
        r#"
        name = "cli"
        [[block]]
        kind = "sweep"
        name = "sweep"
        laws = [{ law = "passive" }, { law = "rakheja-sankar" }]
        amplitude_m = 0.002
        freqs_hz = [5.0, 8.0]
        settle_s = 2.0
        measure_s = 2.0
        [[block]]
        kind = "step"
        name = "spectrum"
        excitation = { kind = "sine", amplitude_m = 0.002, freq_hz = 5.0 }
        law = { law = "rakheja-sankar" }
        duration_s = 5.0
        settle_s = 2.0
        spectrum = true
        "#,
        "cli.toml",
        &CurrentMapConfig::Linear { i_max_a: 0.4 },
    )
    .unwrap();
    write_lockstep_plan(dir, &cfg, &plan).unwrap()
}

#[test]
fn table_json_and_plots() {
    let dir = scratch("full");
    let log = sweep_log(&dir);
    let (json, plots) = (dir.join("a.json"), dir.join("plots"));
    let o =
        rig(&["analyze", log.to_str().unwrap(), "--json", json.to_str().unwrap(), "--plot", plots.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let out = text(&o.stdout);
    println!("{out}");
    for want in ["sine steps", "curve (RMS over r)", "spectrum of step 4", "rakheja-sankar", "JSON:", "plots: 2 files"]
    {
        assert!(out.contains(want), "missing {want:?} in\n{out}");
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["schema"], 1);
    assert_eq!(v["plan"], "cli");
    assert_eq!(v["steps"].as_array().unwrap().len(), 5);
    assert_eq!(v["curves"].as_array().unwrap().len(), 2);
    let s0 = &v["steps"][0];
    assert_eq!(s0["kind"], "sine");
    for key in ["eta", "lambda", "eta_periodic", "lambda_periodic", "eta_h1", "nonsync", "predicted_eta"] {
        assert!(s0["sine"][key].is_number(), "{key}: {s0}");
    }
    let sp = &v["steps"][4]["sine"]["spectrum"];
    assert!(sp["h3_over_h1"].as_f64().unwrap() > 0.2 && sp["peaks"].as_array().unwrap().len() > 2, "{sp}");
    assert!(sp.get("curve").is_none(), "the plot curve stays out of the JSON");
    let mut files: Vec<String> =
        std::fs::read_dir(&plots).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    files.sort();
    assert_eq!(files, ["spectrum-step4.svg", "transmissibility-sweep.svg"]);
    for f in &files {
        let svg = std::fs::read_to_string(plots.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{f}");
    }
    // --step and --quiet.
    let o = rig(&["analyze", log.to_str().unwrap(), "--step", "1", "--quiet", "--json", json.to_str().unwrap()]);
    assert!(o.status.success() && o.stdout.is_empty(), "{}{}", text(&o.stdout), text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["steps"].as_array().unwrap().len(), 1);
    let o = rig(&["analyze", log.to_str().unwrap(), "--step", "9"]);
    assert!(!o.status.success() && text(&o.stderr).contains("there is no step 9"), "{}", text(&o.stderr));
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn bad_files_are_named() {
    let dir = scratch("bad");
    let notes = dir.join("notes.txt");
    std::fs::write(&notes, "not a log").unwrap();
    let o = rig(&["analyze", notes.to_str().unwrap()]);
    let err = text(&o.stderr);
    assert!(!o.status.success() && err.contains("notes.txt") && err.contains("not an MCAP file"), "{err}");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, "").unwrap();
    let o = rig(&["analyze", empty.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o.stderr).contains("is empty"), "{}", text(&o.stderr));
    let missing = dir.join("missing.mcap");
    let o = rig(&["analyze", missing.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o.stderr).contains("missing.mcap"), "{}", text(&o.stderr));
    // A truncated log is analysed, with a warning.
    let log = sweep_log(&dir);
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let o = rig(&["analyze", cut.to_str().unwrap()]);
    let out = text(&o.stdout);
    assert!(o.status.success() && out.contains("TRUNCATED") && out.contains("truncated"), "{out}{}", text(&o.stderr));
    let _ = std::fs::remove_dir_all(dir);
}

/// The shipped response-time plan through `rig sim` and `rig analyze` (skipped while either is missing).
#[test]
fn shipped_response_time_plan_end_to_end() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let (plan, cfg) = (root.join("plans/response-time.toml"), root.join("config/damper-rig.toml"));
    if !plan.exists() || !cfg.exists() {
        println!("skipped: plans/response-time.toml or config/damper-rig.toml not in the tree");
        return;
    }
    let dir = scratch("e2e");
    let o = rig(&[
        "sim",
        "--experiment",
        plan.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--log-dir",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let log = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a log");
    let json = dir.join("rt.json");
    let o = rig(&["analyze", log.to_str().unwrap(), "--quiet", "--json", json.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let all = &v["response_times"]["all"];
    println!("response-time plan on the sim MR damper (true 13.0 ms): {all}");
    assert_eq!(all["count"], 20);
    for key in ["mean_ms", "min_ms", "max_ms"] {
        let t = all[key].as_f64().unwrap();
        assert!((t - 13.0).abs() < 1.0, "{key} {t}");
    }
    let _ = std::fs::remove_dir_all(dir);
}

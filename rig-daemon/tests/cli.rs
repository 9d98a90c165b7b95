//! The `rig` binary on its real path: arguments in, tables, JSON and plots out, errors named.

use std::process::{Command, Output};

fn rig(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().expect("run rig")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn predict_reproduces_table_13() {
    let o = rig(&["predict", "--zeta", "0.8", "--beta", "0", "--gamma", "0.7", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let thesis = [("passive", 11.050, 0.936), ("rakheja-sankar", 5.872, 0.923), ("nrs", 4.996, 0.950)];
    for (law, eta, lambda) in thesis {
        let p = v.as_array().unwrap().iter().find(|p| p["law"] == law).unwrap();
        let (e, l) = (p["rms_eta"].as_f64().unwrap(), p["rms_lambda"].as_f64().unwrap());
        println!("{law}: RMS eta {e:.4} (Table 13: {eta}), RMS lambda {l:.4} (Table 13: {lambda})");
        assert!((e - eta).abs() / eta < 0.002, "{law} eta {e}");
        assert!((l - lambda).abs() / lambda < 0.002, "{law} lambda {l}");
    }
    // The human table carries the same figures.
    let o = rig(&["predict"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("rakheja-sankar") && text.contains("5.87"), "{text}");
}

#[test]
fn sweep_writes_table_json_and_svg() {
    let dir = std::env::temp_dir().join(format!("rig-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (json, svg) = (dir.join("s.json"), dir.join("s.svg"));
    const SWEEP: [&str; 9] = ["sweep", "--laws", "passive,rs", "--hz", "6:8:1", "--settle", "1", "--measure", "1"];
    let o = rig(&[&SWEEP[..], &["--json", json.to_str().unwrap(), "--plot", svg.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("rakheja-sankar") && out.contains("RMS"), "{out}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["laws"].as_array().unwrap().len(), 2);
    assert_eq!(v["laws"][0]["points"].as_array().unwrap().len(), 3);
    // Determinism on the real path: the same command writes the same bytes.
    let json2 = dir.join("s2.json");
    let o = rig(&[&SWEEP[..], &["--quiet", "--json", json2.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&json).unwrap(), std::fs::read(&json2).unwrap(), "same sweep, different JSON bytes");
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(svg_text.starts_with("<svg") && svg_text.contains("polyline"), "not an SVG plot");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_is_named() {
    let cases: &[(&[&str], &str)] = &[
        (&["sweep", "--laws", "fuzzzy"], "must be one of"),
        (&["sweep", "--laws", "nrs", "--beta", "0.8", "--gamma", "0.5"], "law.beta"),
        (&["sweep", "--hz", "15:5:1"], "STOP >= START"),
        (&["sweep", "--hz", "5:x:1"], "not a number"),
        (&["sweep", "--hz", ""], "sweep.points"),
        (&["sweep", "--hz", "5000"], "sweep.points[0]"),
        (&["sweep", "--amplitude-mm", "-1"], "sweep.amplitude_m"),
        (&["sweep", "--damper", "magic"], "--damper"),
        (&["sweep", "--signs", "oracle"], "estimator or truth"),
        (&["predict", "--beta", "2"], "law.beta"),
    ];
    for (args, needle) in cases {
        let o = rig(args);
        assert!(!o.status.success(), "{args:?} should fail");
        let e = stderr(&o);
        assert!(e.contains(needle), "{args:?}: error '{e}' does not name '{needle}'");
        assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
    }
}

#[test]
fn bad_config_files_are_named() {
    let dir = std::env::temp_dir().join(format!("rig-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        ("neg_mass", "[sim.plant]\nmass_kg = -1.0\n", "mass_kg"),
        ("substep", "[sim]\nphysics_step_ns = 30000\n", "physics_step_ns"),
        ("unknown", "wobble = 3\n", "wobble"),
        ("law", "laws = [{ law = \"nrs\", beta = 0.9, gamma = 0.5 }]\n", "law.beta"),
        ("nolaws", "laws = []\n", "sweep.laws"),
        ("nopoints", "points = []\n", "sweep.points"),
    ];
    for (name, text, needle) in cases {
        let p = dir.join(format!("{name}.toml"));
        std::fs::write(&p, text).unwrap();
        let o = rig(&["sweep", "--config", p.to_str().unwrap()]);
        assert!(!o.status.success(), "{name} should fail");
        let e = stderr(&o);
        assert!(e.contains(needle), "{name}: error '{e}' does not name '{needle}'");
    }
    std::fs::remove_dir_all(&dir).ok();
}

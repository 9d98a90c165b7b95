//! The fuzzy law and a damper-map current map through the real binary (thesis 6.2: the fuzzy law
//! demands a damping coefficient, the damper's inverse map turns it into a current):
//! `rig damper-map` learns a map from the config's MR damper, `rig run` (the real-time thread) runs
//! the fuzzy law through it, the log holds the law's whole configuration and the map itself, and
//! `rig replay` reproduces every command without the map file. On the quarter car, `rig sweep
//! --c-max` runs every law at each C_max (fig. 104).

use std::path::{Path, PathBuf};
use std::process::Command;

use controllers::{Branch, LawKind};
use rig_daemon::log::read_states;

mod common;
use common::{rig, root, temp_dir, text};

/// A figure printed as `NAME VALUE UNIT` in `s`.
fn figure(s: &str, name: &str) -> f64 {
    let at = s.find(name).unwrap_or_else(|| panic!("no {name:?} in {s}"));
    s[at + name.len()..].split_whitespace().next().unwrap().trim_end_matches(',').parse().unwrap()
}

/// The shipped config/fuzzy.toml (the bed, MR damper, 2 kHz, the fuzzy law through a damper map) with
/// its map at `map` and its log in `dir/logs`.
fn fuzzy_config(dir: &Path, map: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/fuzzy.toml")).unwrap();
    let shipped_map = "file = \"config/maps/bed-mr.json\"";
    assert!(text.contains(shipped_map) && text.contains("dir = \"out/logs\""));
    let text = text
        .replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()))
        .replace(shipped_map, &format!("file = \"{}\"", map.display()));
    let path = dir.join("fuzzy.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn fuzzy_law_through_a_learned_damper_map_in_real_time() {
    let dir = temp_dir("rt");
    let map = dir.join("bed-mr.json");
    let o = rig(&[
        "damper-map",
        "--config",
        root().join("config/default.toml").to_str().unwrap(),
        "--out",
        map.to_str().unwrap(),
    ]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    println!("{out}");
    // The inverse map recovers the current that produced a held-out force to within 1 % of I_max
    // (0.4 A): finer than a current amplifier's own accuracy.
    let (rms_ma, max_ma) = (figure(&out, "current (|v| >= 5 mm/s) RMS"), figure(&out, "mA, max"));
    assert!(rms_ma <= max_ma && max_ma < 4.0, "inverse error RMS {rms_ma} mA, max {max_ma} mA");
    // The shipped map is what the command writes for the shipped model (it cannot drift from it).
    assert_eq!(
        std::fs::read_to_string(&map).unwrap(),
        std::fs::read_to_string(root().join("config/maps/bed-mr.json")).unwrap(),
        "config/maps/bed-mr.json is stale: rig damper-map --config config/default.toml --out config/maps/bed-mr.json"
    );
    // The shipped config checks from the repository root, where its relative map path points.
    let o = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["check-config", "config/fuzzy.toml"])
        .current_dir(root())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));

    let cfg = fuzzy_config(&dir, &map);
    let o = rig(&["check-config", cfg.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let o = rig(&["run", "--config", cfg.to_str().unwrap(), "--duration", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    let logs: Vec<PathBuf> = std::fs::read_dir(dir.join("logs")).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    let log = read_states(&logs[0]).unwrap();
    let LawKind::Fuzzy(f) = log.params[0].law else { panic!("{:?}", log.params[0].law) };
    assert_eq!((f.c_max_nspm, f.v_rel.support), (300.0, 0.05), "the shipped config's law");
    // The logged config holds the map itself, not the file's name.
    let logged = log.config_toml().unwrap();
    assert!(logged.contains("[cycle.current_map.map]") && !logged.contains("bed-mr.json"), "{logged}");

    let run: Vec<_> = log.records.iter().filter(|r| r.fail_safe.is_none()).collect();
    assert!(run.len() > 3000, "{} cycles out of fail-safe", run.len());
    assert!(run.iter().all(|r| r.branch == Branch::Fuzzy && r.law_id == 6));
    // The demand moves continuously and so does the current: 0 A where the demanded force is below the
    // damper's 0 A friction (low speed), a good part of the range otherwise. (With all three rule tables
    // on the output stays near the middle of [0, C_max]: 0.42 .. 0.58 in this run; docs/fuzzy.md.)
    let distinct = |v: Vec<f64>| {
        let mut v = v;
        v.sort_by(f64::total_cmp);
        v.dedup();
        v.len()
    };
    assert!(distinct(run.iter().map(|r| r.fraction).collect()) > 1000);
    assert!(distinct(run.iter().map(|r| r.current_a).collect()) > 1000);
    let at = |i: f64| run.iter().filter(|r| r.current_a == i).count();
    let top = run.iter().map(|r| r.current_a).fold(0.0, f64::max);
    assert!(at(0.0) > 10 && top > 0.1, "0 A {} cycles, largest current {top} A", at(0.0));
    assert!(run.iter().all(|r| (0.0..=0.4).contains(&r.current_a)));

    // Replay needs neither the map file nor anything but the log.
    std::fs::remove_file(&map).unwrap();
    let o = rig(&["replay", logs[0].to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("every current command is bit-identical"), "{}", text(&o));
}

#[test]
fn bad_damper_map_files_are_named() {
    let dir = temp_dir("bad");
    let missing = dir.join("nope.json");
    let o = rig(&["check-config", fuzzy_config(&dir, &missing).to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("cycle.current_map.file") && t.contains("nope.json") && t.contains("cannot be read"), "{t}");
    let junk = dir.join("junk.json");
    std::fs::write(&junk, "{\"kind\": \"table\", \"grid\": 3}").unwrap();
    let o = rig(&["check-config", fuzzy_config(&dir, &junk).to_str().unwrap()]);
    let t = text(&o);
    assert!(o.status.code() == Some(2) && t.contains("is not a damper map"), "{t}");
    // A map of a damper that cannot be tabulated is refused with the reason.
    let bw = dir.join("bw.toml");
    let base = std::fs::read_to_string(root().join("config/default.toml")).unwrap();
    assert!(base.contains("[sim.damper]\nmodel = \"mr\""));
    std::fs::write(&bw, base.replace("[sim.damper]\nmodel = \"mr\"", "[sim.damper]\nmodel = \"bouc-wen\"")).unwrap();
    let o = rig(&["damper-map", "--config", bw.to_str().unwrap(), "--out", dir.join("x.json").to_str().unwrap()]);
    let t = text(&o);
    assert!(!o.status.success() && t.contains("bouc-wen") && t.contains("no algebraic steady force"), "{t}");
    let o = rig(&[
        "damper-map",
        "--config",
        root().join("config/default.toml").to_str().unwrap(),
        "--kind",
        "nn",
        "--out",
        "x",
    ]);
    assert!(!o.status.success() && text(&o).contains("must be table or mlp"), "{}", text(&o));
}

#[test]
fn quarter_car_sweep_at_several_c_max() {
    let dir = temp_dir("sweep");
    let json = dir.join("sweep.json");
    let o = rig(&[
        "sweep",
        "--config",
        root().join("config/quarter-car.toml").to_str().unwrap(),
        "--laws",
        "passive,skyhook,fuzzy",
        "--c-max",
        "4000,16000",
        "--hz",
        "0.5,1,2,5",
        // 12 s: at C_max 4000 the body mode (zeta 0.15) decays by e^-12 before the window.
        "--settle",
        "12",
        "--measure",
        "4",
        "--json",
        json.to_str().unwrap(),
    ]);
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("Fig. 104"), "{out}");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let laws = v["laws"].as_array().unwrap();
    assert_eq!(laws.len(), 6);
    let get = |name: &str, c: f64| {
        laws.iter()
            .find(|l| l["law"] == name && l["c_max_nspm"].as_f64() == Some(c))
            .unwrap_or_else(|| panic!("{name} {c}"))
    };
    // The fuzzy law got each C_max as its output range's top.
    for c in [4000.0, 16000.0] {
        assert_eq!(get("fuzzy", c)["params"]["c_max_nspm"].as_f64(), Some(c));
    }
    // The damper was rescaled: passive at C_max is the closed form of the car at that C (the sweep's
    // own prediction, to 1 %), and more damping means less stroke at the body resonance (1 Hz).
    let car = sim_hal::QuarterCarConfig::preset("quarter-car-table17").unwrap();
    for c in [4000.0, 16000.0] {
        for p in get("passive", c)["points"].as_array().unwrap() {
            let f = p["freq_hz"].as_f64().unwrap();
            let want = car.frequency_response(c, f).lambda;
            let got = p["lambda"].as_f64().unwrap();
            assert!((got / want - 1.0).abs() < 0.01, "passive C {c} at {f} Hz: lambda {got} vs {want}");
        }
    }
    let at_1hz = |c: f64| get("passive", c)["points"][1]["lambda"].as_f64().unwrap();
    assert!(at_1hz(16000.0) < 0.5 * at_1hz(4000.0));
    // A damper model with its own C_max is refused.
    let o = rig(&["sweep", "--laws", "passive", "--c-max", "4000", "--hz", "5", "--quiet"]);
    assert!(!o.status.success() && text(&o).contains("needs the ideal damper"), "{}", text(&o));
}

/// `rig sim --experiment PLAN --config CONFIG --log-dir DIR`, which must succeed: its log.
fn simulated_log(plan: &Path, config: &Path, dir: &Path) -> PathBuf {
    let (plan_s, cfg_s, dir_s) = (plan.to_str().unwrap(), config.to_str().unwrap(), dir.to_str().unwrap());
    let o = rig(&["sim", "--experiment", plan_s, "--config", cfg_s, "--log-dir", dir_s]);
    assert!(o.status.success(), "{}", text(&o));
    let logs: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    logs[0].clone()
}

#[test]
fn damper_map_from_a_characterisation_log() {
    let dir = temp_dir("fromlog");
    let cfg = root().join("config/damper-rig.toml");
    let plan = root().join("plans/damper-map.toml");
    let log = simulated_log(&plan, &cfg, &dir.join("logs"));
    let map_path = dir.join("map.json");
    let speeds = "0.01,0.02,0.05,0.1,0.2";
    let from_log = |extra: &[&str]| {
        let mut args = vec!["damper-map", "--from-log", log.to_str().unwrap(), "--out", map_path.to_str().unwrap()];
        args.extend_from_slice(extra);
        rig(&args)
    };
    let o = from_log(&["--velocities-mps", speeds]);
    assert!(o.status.success(), "{}", text(&o));
    println!("{}", text(&o));
    // The map learned from the logged (noisy, estimated) data against the simulated damper's own
    // steady force, relative to the force at the top current at that velocity: within 2 % from
    // 0.02 m/s up (measured: 1.1 %), within 10 % at 0.01 m/s (measured: 8 %), where the estimator's
    // velocity error of a few mm/s lands on the friction term's steep turn (150 s/m inside tanh).
    let map_cfg: controllers::DamperMapConfig =
        serde_json::from_str(&std::fs::read_to_string(&map_path).unwrap()).unwrap();
    let map = controllers::DamperMap::new(&map_cfg).unwrap();
    let daemon = rig_daemon::config::DaemonConfig::load(&cfg).unwrap();
    let model = &daemon.sim.damper;
    let mut worst = [0.0f64; 2];
    for v in [-0.2, -0.1, -0.05, -0.02, -0.01, 0.01, 0.02, 0.05, 0.1, 0.2] {
        for k in 0..=8 {
            let i = 0.05 * k as f64;
            let want = model.steady_force(v, i, 1.0).unwrap();
            let scale = model.steady_force(v, 0.4, 1.0).unwrap().abs();
            let slow = (v.abs() < 0.015) as usize;
            worst[slow] = worst[slow].max((map.force(v, i) - want).abs() / scale);
        }
    }
    println!("worst cell error: {:.2} % from 0.02 m/s, {:.2} % at 0.01 m/s", worst[0] * 100.0, worst[1] * 100.0);
    assert!(worst[0] < 0.02 && worst[1] < 0.10, "{worst:?}");
    // Its inverse finds the current of a force the model gives between the cells (0.125 A at 0.15 m/s)
    // to within 0.03 A, a 13th of the range.
    let f = model.steady_force(0.15, 0.125, 1.0).unwrap();
    let got = map.current(0.15, f).current_a;
    assert!((got - 0.125).abs() < 0.03, "{got}");

    // Bad input is named.
    let o = from_log(&["--velocities-mps", "0.01,0.02,0.05,0.1,0.3"]);
    assert!(!o.status.success() && text(&o).contains("too few samples (< 10) at 0 A and -0.3 m/s"), "{}", text(&o));
    let o = from_log(&["--velocities-mps", "0.1,0.11"]);
    assert!(!o.status.success() && text(&o).contains("would share samples"), "{}", text(&o));
    // The plan on a rig without a load cell.
    let text_cfg = std::fs::read_to_string(&cfg).unwrap();
    assert!(text_cfg.contains("[sim.sensors.load_cell]\nenabled = true"));
    let no_cell = dir.join("no-load-cell.toml");
    std::fs::write(
        &no_cell,
        text_cfg.replace("[sim.sensors.load_cell]\nenabled = true", "[sim.sensors.load_cell]\nenabled = false"),
    )
    .unwrap();
    let no_cell_log = simulated_log(&plan, &no_cell, &dir.join("no-load-cell"));
    let o = rig(&[
        "damper-map",
        "--from-log",
        no_cell_log.to_str().unwrap(),
        "--velocities-mps",
        speeds,
        "--out",
        "x.json",
    ]);
    assert!(!o.status.success() && text(&o).contains("needs a load cell"), "{}", text(&o));
}

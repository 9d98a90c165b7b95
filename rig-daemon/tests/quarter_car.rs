//! The 2-DOF quarter car through the real binary (docs/quarter-car.md): `rig sim` on the shipped
//! config/quarter-car.toml logs the axle accelerometer (`a_unsprung`) fresh and bit for bit what an
//! independent `QuarterCarRig` driven with the logged commands reads, `rig replay` reproduces every
//! command, and a passive `rig sweep` agrees with the car's closed-form response.

use std::path::{Path, PathBuf};

use hal::{Rig, SignalStatus};
use rig_daemon::config::DaemonConfig;
use rig_daemon::log::{read_states, StepPhase};
use sim_hal::{Excitation, QuarterCarRig};

mod common;
use common::{rig, root, temp_dir, text};

/// The shipped quarter-car config, logging into `dir/logs`.
fn config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/quarter-car.toml")).unwrap();
    let text = text.replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()));
    let path = dir.join("quarter-car.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn the_log(dir: &Path) -> PathBuf {
    let v: Vec<PathBuf> = std::fs::read_dir(dir.join("logs"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(v.len(), 1, "{v:?}");
    v[0].clone()
}

/// The road sines of the plan's two steps (skyhook, the config's law, then passive).
const ROADS: [(f64, f64); 2] = [(0.1, 1.0), (0.05, 2.5)];

fn plan(dir: &Path) -> PathBuf {
    let p = dir.join("plan.toml");
    let step = |name: &str, (a, f): (f64, f64), law: &str, secs: f64| {
        format!(
            "[[block]]\nkind = \"step\"\nname = \"{name}\"\nexcitation = {{ kind = \"sine\", amplitude_m = {a:?}, \
             freq_hz = {f:?} }}\n{law}duration_s = {secs:?}\n"
        )
    };
    let text = format!(
        "name = \"quarter-car\"\n{}{}",
        // 6 s: the car's estimator settles for 4 s (config/quarter-car.toml), then skyhook runs.
        step("skyhook", ROADS[0], "law = { law = \"skyhook\", beta = 0.0 }\n", 6.0),
        step("passive", ROADS[1], "law = { law = \"passive\", fraction = 0.5 }\n", 2.0)
    );
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn lockstep_logs_the_axle_accelerometer_and_replay_reproduces_it() {
    let dir = temp_dir("sim");
    let cfg_path = config(&dir);
    let o = rig(&["sim", "--experiment", plan(&dir).to_str().unwrap(), "--config", cfg_path.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let log = read_states(the_log(&dir)).unwrap();
    assert_eq!(log.records.len(), 16_000, "8 s at 2 kHz");
    assert!(log.records.iter().all(|r| r.a_unsprung_status == SignalStatus::Fresh), "a_unsprung logged fresh");
    let starts: Vec<u64> = log.steps.iter().filter(|s| s.phase == StepPhase::Start).map(|s| s.cycle).collect();
    assert_eq!(starts, vec![0, 12_000]);
    // The law ran (not only the fail-safe): skyhook switches between its two branches. Its 2 s after the
    // 4 s settle at the fail-safe 0 A are the body mode's decay from that undamped start, so mostly on.
    let on = log.records[..12_000].iter().filter(|r| r.fail_safe.is_none() && r.current_a > 1.0).count();
    let off = log.records[..12_000].iter().filter(|r| r.fail_safe.is_none() && r.current_a == 0.0).count();
    assert!(on > 500 && off > 100, "skyhook on {on}, off {off} cycles");

    // An independent car from the same config, driven with the logged commands and the plan's road
    // switches at the logged cycles, reads the same samples bit for bit.
    let daemon = DaemonConfig::load(&cfg_path).unwrap();
    let mut car = QuarterCarRig::new(&daemon.sim.quarter_car_config()).unwrap();
    // Exact equality: bit for bit but for the sign of a zero, which proto3 does not keep.
    for r in &log.records {
        let s = car.read().unwrap();
        let t = car.truth();
        assert_eq!(s.a_unsprung.value, t.a_unsprung, "cycle {}: a_unsprung is x_w''", r.cycle);
        assert_eq!(s.a_base.value, t.a_road, "cycle {}: a_base is the road's y''", r.cycle);
        assert_eq!(s.x_rel.value, t.stroke, "cycle {}: x_rel is the stroke", r.cycle);
        assert_eq!(
            [r.a_unsprung, r.a_base, r.a_mass, r.x_rel],
            [s.a_unsprung.value, s.a_base.value, s.a_mass.value, s.x_rel.value],
            "cycle {}",
            r.cycle
        );
        if let Some(i) = starts.iter().position(|&c| c == r.cycle) {
            let (amplitude_m, freq_hz) = ROADS[i];
            let mut p = car.prepare_excitation(Excitation::Sine { amplitude_m, freq_hz }).unwrap();
            car.swap_excitation(&mut p);
        }
        car.write(&hal::Command { current: r.current_a, shaker: None }).unwrap();
    }
    let peak = log.records.iter().map(|r| r.a_unsprung.abs()).fold(0.0, f64::max);
    assert!(peak > 1.0, "the axle moves: peak |a_unsprung| {peak} m/s^2");

    let json = dir.join("replay.json");
    let o = rig(&["replay", log.path.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("every current command is bit-identical"), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["identical_decisions"], v["cycles"]);
    assert_eq!(v["cycles"].as_u64().unwrap(), 16_000);
}

#[test]
fn passive_sweep_matches_the_closed_form() {
    let dir = temp_dir("sweep");
    let cfg_path = config(&dir);
    let json = dir.join("sweep.json");
    let o = rig(&[
        "sweep",
        "--config",
        cfg_path.to_str().unwrap(),
        "--laws",
        "passive",
        "--hz",
        "0.5,1,2.5,6,10",
        // The estimator settles for 4 s at the fail-safe 0 A (undamped), then the body mode's
        // transient decays at zeta w_b = 2 /s: 16 s leaves e^-24 of it.
        "--settle",
        "16",
        "--measure",
        "4",
        "--quiet",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["model"], "quarter-car");
    assert_eq!(v["amplitude_m"], 0.1, "the config's road amplitude");
    // The closed form, independently: the ideal damper at i_max gives zeta_max.
    let daemon = DaemonConfig::load(&cfg_path).unwrap();
    let car = &daemon.sim.quarter_car;
    let sim_hal::DamperConfig::Ideal(d) = &daemon.sim.damper else { panic!("the ideal damper") };
    let c = car.damping_coeff(d.zeta_max);
    assert!((c - 8000.0).abs() < 1e-6, "C_max {c}");
    for p in v["laws"][0]["points"].as_array().unwrap() {
        let f = p["freq_hz"].as_f64().unwrap();
        let want = car.frequency_response(c, f);
        let (eta, lambda) = (p["eta"].as_f64().unwrap(), p["lambda"].as_f64().unwrap());
        let (de, dl) = (eta / want.eta - 1.0, lambda / want.lambda - 1.0);
        println!(
            "{f} Hz: eta {eta:.5} (closed form {:.5}, {de:+.2e}), lambda {lambda:.5} ({:.5}, {dl:+.2e})",
            want.eta, want.lambda
        );
        assert!(de.abs() < 0.01 && dl.abs() < 0.01, "{f} Hz");
        let pred = p["predicted_eta"].as_f64().unwrap();
        assert!((pred / want.eta - 1.0).abs() < 1e-12, "the sweep's prediction {pred} is the closed form");
    }
}

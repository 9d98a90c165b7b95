//! The issue's end-to-end figures through the real binary: a transmissibility plan run by the lockstep
//! and the real-time runner on the simulated MR test bed, analysed from its log, agrees with
//! `rig sweep` within 1 %; the response-time plan measures the damper's configured 90 % time within
//! 1 ms; the harmonics plan shows the 3rd harmonic of x'' under R-S and not under passive.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rig-expan-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn rig(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_rig")).args(args).output().unwrap();
    assert!(
        o.status.success(),
        "rig {args:?}:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// A shipped config with its log directory moved into `dir` and `extra` appended.
fn config(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config").join(name)).unwrap();
    let text = text.replace("dir = \"out/logs\"", &format!("dir = \"{}\"", dir.join("logs").display()));
    let path = dir.join(name);
    std::fs::write(&path, format!("{text}\n{extra}")).unwrap();
    path
}

fn the_log(dir: &Path) -> PathBuf {
    let logs: Vec<PathBuf> =
        std::fs::read_dir(dir.join("logs")).unwrap().filter_map(|e| e.ok().map(|e| e.path())).collect();
    assert_eq!(logs.len(), 1, "{logs:?}");
    logs[0].clone()
}

fn analyze(log: &Path) -> serde_json::Value {
    let json = log.with_extension("analysis.json");
    rig(&["analyze", log.to_str().unwrap(), "--json", json.to_str().unwrap(), "--quiet"]);
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

/// (law name, frequency, eta, lambda, deadlines skipped in the step) of the analysis' sine steps.
fn sine_points(a: &serde_json::Value) -> Vec<(String, f64, f64, f64, u64)> {
    a["steps"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| !s["sine"].is_null())
        .map(|s| {
            let sine = &s["sine"];
            let law = s["law"]["law"].as_str().unwrap().to_string();
            let skipped = s["stats"]["missing_cycles"].as_u64().unwrap();
            (
                law,
                sine["freq_hz"].as_f64().unwrap(),
                sine["eta"].as_f64().unwrap(),
                sine["lambda"].as_f64().unwrap(),
                skipped,
            )
        })
        .collect()
}

const PLAN: &str = r#"
name = "transmissibility-short"
[[block]]
kind = "sweep"
name = "transmissibility"
amplitude_m = 0.002
freqs_hz = [7.0, 10.0, 13.0]
settle_s = 2.0
measure_s = 2.0
ramp_s = 1.0
i_max_a = 0.4
laws = [{ law = "passive", fraction = 1.0 }, { law = "rakheja-sankar", beta = 0.0 }]
"#;

#[test]
fn transmissibility_plan_matches_rig_sweep_in_lockstep_and_real_time() {
    let dir = temp_dir("trans");
    let plan = dir.join("plan.toml");
    std::fs::write(&plan, PLAN).unwrap();
    // Exact sensors: the logged signals are the plant's truth, which is what `rig sweep` measures. The
    // sweep starts every point from rest with a fresh estimator (0.75 s to settle), so it needs longer
    // to reach the steady state than a plan step, which starts from the previous step's: 2 s of
    // settling leaves R-S at 7 Hz 1.3 % off its steady state, 4 s 0.06 %, 8 s 0.00 %.
    let sweep_json = dir.join("sweep.json");
    rig(&[
        "sweep",
        "--laws",
        "passive,rs",
        "--hz",
        "7,10,13",
        "--damper",
        "mr",
        "--i-max",
        "0.4",
        "--sensors",
        "ideal",
        "--settle",
        "6",
        "--measure",
        "2",
        "--quiet",
        "--json",
        sweep_json.to_str().unwrap(),
    ]);
    let sweep: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&sweep_json).unwrap()).unwrap();
    let mut want = Vec::new();
    for law in sweep["laws"].as_array().unwrap() {
        for p in law["points"].as_array().unwrap() {
            let name = law["law"].as_str().unwrap().to_string();
            want.push((
                name,
                p["freq_hz"].as_f64().unwrap(),
                p["eta"].as_f64().unwrap(),
                p["lambda"].as_f64().unwrap(),
            ));
        }
    }
    assert_eq!(want.len(), 6);
    for runner in ["sim", "run"] {
        let d = dir.join(runner);
        std::fs::create_dir_all(&d).unwrap();
        let cfg = config(&d, "default.toml", "[sim.sensors]\nideal = true\n");
        rig(&[runner, "--experiment", plan.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
        let got = sine_points(&analyze(&the_log(&d)));
        assert_eq!(got.len(), 6, "{got:?}");
        let mut compared = 0;
        for (law, f, eta, lambda) in &want {
            let g = got.iter().find(|g| &g.0 == law && (g.1 - f).abs() < 1e-9).unwrap_or_else(|| panic!("{law} {f}"));
            let (de, dl) = (g.2 / eta - 1.0, g.3 / lambda - 1.0);
            println!("{runner}: {law} {f} Hz: eta {:.4} vs sweep {eta:.4} ({:+.3} %), lambda {:.4} vs {lambda:.4} ({:+.3} %), {} deadlines skipped", g.2, 100.0 * de, g.3, 100.0 * dl, g.4);
            let within = de.abs() < 0.01 && dl.abs() < 0.01;
            // An overrun in the real-time run holds the command over the skipped periods: the plant
            // really was driven differently, so a step with one need not be at the steady state.
            if g.4 > 0 {
                assert_eq!(runner, "run", "the lockstep runner never skips");
            } else {
                assert!(within, "{runner}: {law} at {f} Hz differs from rig sweep by more than 1 %");
            }
            compared += within as usize;
        }
        assert!(compared >= 4, "{runner}: only {compared} of 6 steps within 1 % (overruns in the others)");
    }
}

#[test]
fn response_time_plan_measures_the_configured_lag() {
    let dir = temp_dir("resp");
    let plan = root().join("plans/response-time.toml");
    // Driver tau 0.3 ms so that 2 ms is reachable; the field lag sets the rest of each 90 % time.
    for t90_ms in [2.0, 5.0, 10.0, 13.5] {
        let d = dir.join(format!("{t90_ms}"));
        std::fs::create_dir_all(&d).unwrap();
        let tau2 = field_tau_for(0.3e-3, t90_ms * 1e-3);
        let base = std::fs::read_to_string(root().join("config/damper-rig.toml")).unwrap();
        let text = base
            .replace("field_tau_s = 0.0043", &format!("field_tau_s = {tau2}\n[sim.damper.driver]\ntau_s = 0.0003"))
            .replace("dir = \"out/logs\"", &format!("dir = \"{}\"", d.join("logs").display()));
        assert_ne!(text, base);
        let cfg = d.join("damper-rig.toml");
        std::fs::write(&cfg, text).unwrap();
        rig(&["sim", "--experiment", plan.to_str().unwrap(), "--config", cfg.to_str().unwrap(), "--quiet"]);
        let a = analyze(&the_log(&d));
        let all = &a["response_times"]["all"];
        let (mean, min, max) =
            (all["mean_ms"].as_f64().unwrap(), all["min_ms"].as_f64().unwrap(), all["max_ms"].as_f64().unwrap());
        println!(
            "configured {t90_ms} ms: measured mean {mean:.3}, min {min:.3}, max {max:.3} ms over {} steps",
            all["count"]
        );
        assert_eq!(all["count"].as_u64().unwrap(), 20);
        assert!((mean - t90_ms).abs() < 1.0, "configured {t90_ms} ms, measured {mean} ms");
        assert!((min - t90_ms).abs() < 1.0 && (max - t90_ms).abs() < 1.0, "{t90_ms}: {min}..{max}");
    }
}

/// Field lag tau2 that gives a driver (tau1) + field cascade the 90 % step time t90 (bisection on the
/// cascade's step response 1 - (tau1 e^-t/tau1 - tau2 e^-t/tau2) / (tau1 - tau2)).
fn field_tau_for(tau1: f64, t90: f64) -> f64 {
    let step = |t: f64, tau2: f64| {
        if (tau1 - tau2).abs() < 1e-12 {
            1.0 - (1.0 + t / tau1) * (-t / tau1).exp()
        } else {
            1.0 - (tau1 * (-t / tau1).exp() - tau2 * (-t / tau2).exp()) / (tau1 - tau2)
        }
    };
    let (mut lo, mut hi) = (1e-7, t90);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if step(t90, mid) > 0.9 {
            lo = mid
        } else {
            hi = mid
        }
    }
    0.5 * (lo + hi)
}

#[test]
fn harmonics_plan_shows_the_third_harmonic_for_rs_only() {
    let dir = temp_dir("harm");
    let cfg = config(&dir, "sim-ideal.toml", "");
    rig(&[
        "sim",
        "--experiment",
        root().join("plans/harmonics.toml").to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--quiet",
    ]);
    let a = analyze(&the_log(&dir));
    let steps = a["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 4);
    for s in steps {
        let law = s["law"]["law"].as_str().unwrap();
        let h = s["sine"]["eta_harmonics"].as_array().unwrap();
        let ratio = h[2].as_f64().unwrap() / h[0].as_f64().unwrap();
        println!("{}: 3rd/1st harmonic of x'' = {ratio:.4}", s["label"]);
        match law {
            "passive" => assert!(ratio < 0.005, "passive has a 3rd harmonic: {ratio}"),
            _ => assert!(ratio > 0.05, "R-S has no clear 3rd harmonic: {ratio}"),
        }
        assert!(!s["sine"]["spectrum"].is_null(), "spectrum requested");
    }
}

//! End-to-end checks of the analysis on logs written by the real logger.

use std::path::{Path, PathBuf};

use controllers::averaging::passive_closed_form;
use controllers::current_map::CurrentMapConfig;
use controllers::LawKind;
use hal::{Command, Rig, SignalStatus};
use sim_hal::{DamperConfig, Excitation, IdealDamperConfig, PlantConfig, SensorsConfig, SimRig};

use super::fixtures::{write_lockstep_plan, LogWriter};
use super::response::NO_FORCE;
use super::*;
use crate::config::DaemonConfig;
use crate::experiment::{cycle_at, PlanSpec};
use crate::log::synthetic::scratch_dir;
use crate::log::LogError;
use crate::record::Record;

/// The test bed with the ideal damper at `zeta_max` (0.4 A), exact sensors, the given law.
fn ideal_config(zeta_max: f64, law: LawKind) -> DaemonConfig {
    let mut c = DaemonConfig::default();
    c.sim.damper = DamperConfig::Ideal(IdealDamperConfig { zeta_max, i_max: 0.4, response_time_s: 0.0 });
    c.sim.sensors = SensorsConfig::ideal();
    c.sim.excitation = Excitation::None;
    c.cycle.law = law;
    c.cycle.current_map = CurrentMapConfig::Linear { i_max_a: 0.4 };
    c
}

fn plan(toml: &str) -> PlanSpec {
    crate::experiment::parse(toml, "test.toml", &CurrentMapConfig::Linear { i_max_a: 0.4 }).unwrap()
}

fn analyse(path: &Path) -> AnalysisReport {
    analyze_path(path, &AnalyzeOptions::default()).unwrap()
}

#[test]
fn passive_sweep_matches_the_closed_forms() {
    let dir = scratch_dir("analysis-passive");
    let zeta = 0.3;
    let cfg = ideal_config(zeta, LawKind::Passive { fraction: 1.0 });
    let p = plan(
        r#"
        name = "passive"
        [[block]]
        kind = "sweep"
        name = "passive sweep"
        law = { law = "passive", fraction = 1.0 }
        amplitude_m = 0.002
        freqs_hz = [3.25, 5.0, 6.5, 9.0, 13.0]
        settle_s = 3.0
        measure_s = 2.0
        "#,
    );
    let log = write_lockstep_plan(&dir, &cfg, &p).unwrap();
    let rep = analyse(&log);
    assert_eq!(rep.steps.len(), 5);
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    let fnat = cfg.sim.plant.natural_freq_hz();
    assert_eq!(rep.natural_freq_hz, Some(fnat));
    let mut worst: f64 = 0.0;
    for st in &rep.steps {
        let s = st.sine.as_ref().unwrap_or_else(|| panic!("step {}: {:?}", st.index, st.error));
        let (eta, lambda) = passive_closed_form(zeta, s.r);
        for (name, got, want) in [
            ("eta", s.eta, eta),
            ("lambda", s.lambda, lambda),
            ("eta_periodic", s.eta_periodic, eta),
            ("lambda_periodic", s.lambda_periodic, lambda),
            ("eta_sync", s.eta_sync, eta),
            ("lambda_sync", s.lambda_sync, lambda),
            ("eta_h1", s.eta_h1, eta),
            ("lambda_h1", s.lambda_h1, lambda),
            ("predicted_eta", s.predicted_eta.unwrap(), eta),
            ("predicted_lambda", s.predicted_lambda.unwrap(), lambda),
        ] {
            let dev = (got / want - 1.0).abs();
            worst = worst.max(dev);
            assert!(dev < 0.01, "step {} r {:.3}: {name} {got} vs {want}", st.index, s.r);
        }
        assert!(s.periods >= 6 && Some(s.periods) == s.planned_periods, "{s:?}");
        assert!(!s.nonsync_flag && s.mean_offset.abs() < 1e-3 && s.skipped == 0);
        assert!((s.mean_current_a - 0.4).abs() < 1e-12);
    }
    eprintln!("passive closed-form worst deviation: {:.4} %", worst * 100.0);
    assert_eq!(rep.curves.len(), 1);
    let c = &rep.curves[0];
    assert_eq!(c.points.len(), 5);
    assert!(c.points.windows(2).all(|w| w[0].freq_hz < w[1].freq_hz));
    let (pe, pl) = (c.rms.predicted_eta.unwrap(), c.rms.predicted_lambda.unwrap());
    assert!((c.rms.eta / pe - 1.0).abs() < 0.01 && (c.rms.lambda / pl - 1.0).abs() < 0.01, "{:?}", c.rms);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn rakheja_sankar_has_a_third_harmonic_and_passive_has_none() {
    let dir = scratch_dir("analysis-harmonics");
    let cfg = ideal_config(0.8, LawKind::Passive { fraction: 1.0 });
    let p = plan(
        r#"
        name = "harmonics"
        [[block]]
        kind = "step"
        name = "5 Hz"
        excitation = { kind = "sine", amplitude_m = 0.002, freq_hz = 5.0 }
        laws = [{ law = "passive", fraction = 1.0 }, { law = "rakheja-sankar", beta = 0.0 }]
        duration_s = 8.0
        settle_s = 3.0
        spectrum = true
        "#,
    );
    let log = write_lockstep_plan(&dir, &cfg, &p).unwrap();
    let rep = analyse(&log);
    let sp = |i: usize| rep.steps[i].sine.as_ref().unwrap().spectrum.clone().unwrap();
    let (passive, rs) = (sp(0), sp(1));
    eprintln!("h3/h1: passive {:.2e}, R-S {:.4}", passive.h3_over_h1, rs.h3_over_h1);
    assert!(passive.h3_over_h1 < 1e-3, "{passive:?}");
    assert!(rs.h3_over_h1 > 0.2, "{rs:?}");
    assert!(rs.peaks.iter().any(|p| (p.order - 3.0).abs() < 1e-6), "{:?}", rs.peaks);
    assert_eq!(rs.samples, 10_000);
    // The fit's third harmonic agrees with the FFT's.
    let s = rep.steps[1].sine.as_ref().unwrap();
    assert!((s.eta_harmonics[2] / s.eta_harmonics[0] - rs.h3_over_h1).abs() < 0.01 * rs.h3_over_h1);
    // Plots: one spectrum per step.
    let plots = dir.join("plots");
    let files = plots::write_plots(&rep, &plots).unwrap();
    assert_eq!(files.len(), 2, "{files:?}");
    let _ = std::fs::remove_dir_all(dir);
}

/// A crude normal deviate from a xorshift state (sum of 12 uniforms).
fn gauss(x: &mut u64) -> f64 {
    let mut s = 0.0;
    for _ in 0..12 {
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        s += (*x >> 11) as f64 / (1u64 << 53) as f64;
    }
    s - 6.0
}

const TRIANGLE: &str = r#"
    name = "response"
    [[block]]
    kind = "current-steps"
    name = "rt"
    excitation = { kind = "triangle", amplitude_m = 0.01, velocity_mps = 0.1, corner_s = 0.005 }
    low_a = 0.0
    high_a = 0.4
    repetitions = 3
"#;

/// The current each step of a current-steps plan commands (passive fraction x the map's maximum).
fn step_current(s: &crate::experiment::StepSpec) -> f64 {
    match s.law {
        LawKind::Passive { fraction } => fraction * s.i_max_a(),
        _ => 0.0,
    }
}

#[test]
fn response_time_of_a_known_exponential() {
    let dir = scratch_dir("analysis-exp");
    let t90 = 8e-3;
    let tau = t90 / 10f64.ln();
    let p = plan(TRIANGLE);
    let mut cfg = DaemonConfig::default();
    cfg.sim.excitation = Excitation::None;
    let exc = p.steps[0].excitation.clone().unwrap();
    let w = LogWriter::start(&dir, &cfg, Some(&p)).unwrap();
    let (mut i_eff, mut rng) = (0.0, 7u64);
    let mut k = 0u64;
    for (i, s) in p.steps.iter().enumerate() {
        w.step(i, k, k * 500_000);
        let target = step_current(s);
        let end = cycle_at(s.end_s(), 500_000);
        while k < end {
            let t = k as f64 * 5e-4;
            // Force opposes the damper velocity -y' (heavy frame): 5 N + 45 N per 0.4 A.
            let v = -exc.motion(t).v;
            let f = (5.0 + 45.0 * i_eff / 0.4) * v.signum() + 0.15 * gauss(&mut rng);
            w.record(&Record { cycle: k, t_ns: k * 500_000, force: f, current_a: target, ..Record::default() });
            // The record's current acts from its sample on.
            i_eff = target + (i_eff - target) * (-5e-4 / tau).exp();
            k += 1;
        }
    }
    w.plan_end(p.steps.len(), k, k * 500_000, true);
    let log = w.finish().unwrap();
    let rep = analyse(&log);
    let rt = rep.response_times.clone().unwrap();
    assert_eq!((rt.rising.unwrap().count, rt.falling.unwrap().count, rt.failed), (3, 3, 0), "{rt:?}");
    for st in rep.steps.iter().filter(|s| s.kind == StepKind::CurrentStep) {
        let r = st.current_step.as_ref().unwrap();
        assert!((r.t90_ms - 8.0).abs() < 0.5, "step {}: {r:?}", st.index);
        assert!((r.f0_n.abs() - if r.rising { 5.0 } else { 50.0 }).abs() < 0.2, "{r:?}");
    }
    let all = rt.all.unwrap();
    eprintln!("exponential 8 ms: mean {:.3} min {:.3} max {:.3}", all.mean_ms, all.min_ms, all.max_ms);
    assert!((all.mean_ms - 8.0).abs() < 0.2);
    let _ = std::fs::remove_dir_all(dir);
}

/// Current steps on the simulated MR damper stroked at constant speed by a triangle: the damper
/// between the table and a 1000 kg mass, so its velocity is the table's. Returns the log.
fn mr_current_steps(dir: &Path, mass_kg: f64, t90_s: Option<f64>, load_cell: bool) -> PathBuf {
    let p = plan(TRIANGLE);
    let mut cfg = DaemonConfig::default();
    cfg.sim.plant = PlantConfig { mass_kg, stiffness_n_per_m: 11300.0 };
    cfg.sim.sensors.load_cell.enabled = load_cell;
    cfg.sim.excitation = Excitation::None;
    if let Some(t) = t90_s {
        if let DamperConfig::Mr(m) = &mut cfg.sim.damper {
            m.driver.tau_s = 2e-4;
        }
        cfg.sim.damper.set_response_time(t).unwrap();
    }
    let mut rig = SimRig::new(&cfg.sim).unwrap();
    let w = LogWriter::start(dir, &cfg, Some(&p)).unwrap();
    let mut k = 0u64;
    for (i, s) in p.steps.iter().enumerate() {
        if let Some(e) = &s.excitation {
            rig.set_excitation(e.clone()).unwrap();
        }
        w.step(i, k, k * 500_000);
        let current = step_current(s);
        let end = cycle_at(s.end_s(), 500_000);
        while k < end {
            let sm = rig.read().unwrap();
            w.record(&Record {
                cycle: k,
                t_ns: sm.t_ns,
                a_base: sm.a_base.value,
                a_mass: sm.a_mass.value,
                x_rel: sm.x_rel.value,
                force: sm.force.value,
                status: [sm.a_base.status, sm.a_mass.status, sm.x_rel.status, sm.force.status],
                a_unsprung: f64::NAN,
                a_unsprung_status: SignalStatus::Missing,
                current_a: current,
                ..Record::default()
            });
            rig.write(&Command { current, shaker: None }).unwrap();
            k += 1;
        }
    }
    w.plan_end(p.steps.len(), k, k * 500_000, true);
    w.finish().unwrap()
}

#[test]
fn response_time_on_the_sim_mr_damper_within_1_ms() {
    for (mass, t90, want_ms) in [(1000.0, Some(2e-3), 2.0), (1000.0, None, 13.0), (10_000.0, None, 13.0)] {
        let dir = scratch_dir("analysis-mr");
        let log = mr_current_steps(&dir, mass, t90, true);
        let rep = analyze_path(&log, &AnalyzeOptions { step: None, keep_traces: true }).unwrap();
        let rt = rep.response_times.clone().unwrap();
        assert_eq!(rt.failed, 0, "{:?}", rep.steps.iter().map(|s| &s.error).collect::<Vec<_>>());
        let all = rt.all.unwrap();
        eprintln!(
            "sim MR damper, {mass} kg frame, true t90 {want_ms} ms: mean {:.3} min {:.3} max {:.3} (rising {:.3}, falling {:.3})",
            all.mean_ms,
            all.min_ms,
            all.max_ms,
            rt.rising.unwrap().mean_ms,
            rt.falling.unwrap().mean_ms
        );
        assert_eq!(all.count, 6);
        assert!((all.min_ms - want_ms).abs() < 1.0 && (all.max_ms - want_ms).abs() < 1.0, "{all:?}");
        let files = plots::write_plots(&rep, &dir.join("plots")).unwrap();
        assert!(files.iter().any(|f| f.ends_with("response-overlay.svg")), "{files:?}");
        assert!(files.len() >= 3 && files.len() <= 5, "{files:?}");
        let _ = std::fs::remove_dir_all(dir);
    }
}

#[test]
fn a_log_without_force_says_how_to_get_one() {
    let dir = scratch_dir("analysis-noforce");
    let rep = analyse(&mr_current_steps(&dir, 1000.0, None, false));
    let current: Vec<&StepReport> = rep.steps.iter().filter(|s| s.kind == StepKind::CurrentStep).collect();
    assert_eq!(current.len(), 6);
    for s in current {
        assert_eq!(s.error.as_deref(), Some(NO_FORCE));
    }
    assert_eq!(rep.response_times.unwrap().failed, 6);
    let _ = std::fs::remove_dir_all(dir);
}

/// A plain `rig run`-style log: no plan, a 10 Hz sine from the config, 5.3 s.
fn plain_run_log(dir: &Path) -> PathBuf {
    let mut cfg = ideal_config(0.3, LawKind::Passive { fraction: 1.0 });
    cfg.sim.excitation = Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.0 };
    let mut run = crate::lockstep::Lockstep::new(&cfg.sim, &cfg.cycle).unwrap();
    let w = LogWriter::start(dir, &cfg, None).unwrap();
    run.run(10_600, |s| w.record(s.record));
    w.finish().unwrap()
}

#[test]
fn a_log_without_a_plan_is_one_sine_step_settled_2_s() {
    let dir = scratch_dir("analysis-plain");
    let rep = analyse(&plain_run_log(&dir));
    assert_eq!((rep.plan.as_deref(), rep.plan_steps, rep.steps.len()), (None, 1, 1));
    let st = &rep.steps[0];
    assert_eq!((st.label.as_str(), st.kind, st.complete), ("whole log", StepKind::Sine, true));
    let s = st.sine.as_ref().unwrap();
    // 5.3 s - 2 s settling = 33 whole periods of 10 Hz.
    assert_eq!((s.periods, s.planned_periods, s.samples), (33, None, 6600));
    let (eta, _) = passive_closed_form(0.3, s.r);
    assert!((s.eta / eta - 1.0).abs() < 0.01);
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn step_option_and_truncated_files() {
    let dir = scratch_dir("analysis-trunc");
    let cfg = ideal_config(0.3, LawKind::Passive { fraction: 1.0 });
    let p = plan(
        r#"
        name = "three"
        [[block]]
        kind = "step"
        name = "a"
        excitation = { kind = "sine", amplitude_m = 0.002, freq_hz = 8.0 }
        laws = [{ law = "passive", fraction = 1.0 }, { law = "passive", fraction = 0.5 }, { law = "rakheja-sankar" }]
        duration_s = 3.0
        settle_s = 1.5
        "#,
    );
    let log = write_lockstep_plan(&dir, &cfg, &p).unwrap();
    let one = analyze_path(&log, &AnalyzeOptions { step: Some(1), keep_traces: false }).unwrap();
    assert_eq!(one.steps.len(), 1);
    assert_eq!(one.steps[0].index, 1);
    assert!(one.warnings.is_empty(), "{:?}", one.warnings);
    let full = analyse(&log);
    let (a, b) = (one.steps[0].sine.as_ref().unwrap(), full.steps[1].sine.as_ref().unwrap());
    assert_eq!(a.eta, b.eta);
    match analyze_path(&log, &AnalyzeOptions { step: Some(3), keep_traces: false }) {
        Err(AnalyzeError::NoSuchStep { step: 3, steps: 3, .. }) => {}
        other => panic!("{other:?}"),
    }
    // Cut the file inside step 1's window: step 0 intact, step 1 cut short (whole periods only), no step 2.
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();
    let rep = analyse(&cut);
    assert!(rep.truncated);
    assert!(rep.warnings.iter().any(|w| w.contains("truncated")), "{:?}", rep.warnings);
    assert!(rep.steps.len() >= 2 && !rep.steps.last().unwrap().complete, "{:?}", rep.steps.len());
    assert_eq!(rep.steps[0].sine.as_ref().unwrap().eta, full.steps[0].sine.as_ref().unwrap().eta);
    // Any cut, anywhere: a report or a reader error, never a panic.
    for i in 0..60 {
        let n = bytes.len() * i / 60 + (i * 7919) % 1000;
        std::fs::write(&cut, &bytes[..n.min(bytes.len())]).unwrap();
        let _ = analyze_path(&cut, &AnalyzeOptions::default());
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn files_that_are_not_rig_logs() {
    let dir = scratch_dir("analysis-bad");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(analyze_path(&empty, &AnalyzeOptions::default()), Err(AnalyzeError::Log(LogError::Empty { .. }))));
    let text = dir.join("notes.mcap");
    std::fs::write(&text, b"this is not an MCAP file at all").unwrap();
    let e = analyze_path(&text, &AnalyzeOptions::default()).unwrap_err();
    assert!(matches!(e, AnalyzeError::Log(LogError::NotMcap { .. })) && e.to_string().contains("notes.mcap"), "{e}");
    // Another program's MCAP: a camera topic and no /rig/state.
    let other = dir.join("camera.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&other).unwrap())).unwrap();
        let ch = w.add_channel(0, "/camera/image", "raw", &Default::default()).unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader { channel_id: ch, sequence: 0, log_time: 1, publish_time: 1 },
            b"pixels",
        )
        .unwrap();
        w.finish().unwrap();
    }
    let e = analyze_path(&other, &AnalyzeOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, AnalyzeError::NoState { .. }), "{msg}");
    assert!(msg.contains("camera.mcap") && msg.contains("/camera/image") && msg.contains("/rig/state"), "{msg}");
    // Garbage after the magic.
    let junk = dir.join("junk.mcap");
    let mut bytes = mcap::MAGIC.to_vec();
    bytes.extend((0..5000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8));
    std::fs::write(&junk, &bytes).unwrap();
    assert!(analyze_path(&junk, &AnalyzeOptions::default()).is_err());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn broken_metadata_gives_basic_statistics_and_warnings() {
    let dir = scratch_dir("analysis-meta");
    let w = LogWriter::start_raw(&dir, "not = [valid toml".into(), 500_000, "{\"name\": 3}".into()).unwrap();
    w.step(0, 0, 0);
    for k in 0..2000 {
        w.record(&Record { cycle: k, t_ns: k * 500_000, x_rel: 1e-3, ..Record::default() });
    }
    w.plan_end(1, 2000, 1_000_000_000, true);
    let rep = analyse(&w.finish().unwrap());
    assert_eq!(rep.steps.len(), 1);
    assert_eq!(rep.steps[0].kind, StepKind::None);
    assert_eq!(rep.steps[0].stats.records, 2000);
    assert!((rep.steps[0].stats.x_rel_mean_m - 1e-3).abs() < 1e-12);
    assert!(rep.warnings.iter().any(|w| w.contains("config does not parse")), "{:?}", rep.warnings);
    assert!(rep.warnings.iter().any(|w| w.contains("plan does not parse")), "{:?}", rep.warnings);
    let table = table::report_table(&rep);
    assert!(table.contains("warnings:"), "{table}");
    // A plan whose sine cannot be sampled, and one with an absurd step length: errors, not hangs.
    let mut p = plan(
        r#"
        name = "bad"
        [[block]]
        kind = "step"
        name = "s"
        excitation = { kind = "sine", amplitude_m = 0.002, freq_hz = 5.0 }
        law = { law = "passive" }
        duration_s = 2.0
        "#,
    );
    p.steps[0].analysis = crate::experiment::StepAnalysis::Sine { freq_hz: 1e9, amplitude_m: 0.002, spectrum: true };
    p.steps.push(crate::experiment::StepSpec { index: 1, duration_s: 1e300, ..p.steps[0].clone() });
    let w = LogWriter::start(&dir, &DaemonConfig::default(), Some(&p)).unwrap();
    for k in 0..4000u64 {
        if k % 2000 == 0 {
            w.step((k / 2000) as usize, k, k * 500_000);
        }
        w.record(&Record { cycle: k, t_ns: k * 500_000, ..Record::default() });
    }
    let rep = analyse(&w.finish().unwrap());
    assert_eq!(rep.steps.len(), 2);
    for st in &rep.steps {
        assert!(st.error.as_deref().is_some_and(|e| e.contains("cannot be analysed")), "{:?}", st.error);
    }
    let _ = std::fs::remove_dir_all(dir);
}

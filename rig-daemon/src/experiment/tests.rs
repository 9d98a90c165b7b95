//! Plan expansion and the schedule.

use controllers::current_map::CurrentMapConfig;
use controllers::LawKind;
use sim_hal::Excitation;

use super::*;
use crate::config::DaemonConfig;

fn map() -> CurrentMapConfig {
    CurrentMapConfig::Linear { i_max_a: 0.4 }
}

fn shipped(name: &str) -> PlanSpec {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../plans").join(name);
    load(&path, &map()).unwrap_or_else(|e| panic!("{e}")).0
}

fn err(text: &str) -> String {
    parse(text, "plan.toml", &map()).unwrap_err().to_string()
}

#[test]
fn shipped_plans_expand() {
    let t = shipped("transmissibility.toml");
    assert_eq!(t.steps.len(), 21 * 5 * 4);
    // Frequency outermost: the 20 settings at 5 Hz first, each 6 s.
    assert!(t.steps[..20].iter().all(|s| matches!(s.analysis, StepAnalysis::Sine { freq_hz, .. } if freq_hz == 5.0)));
    assert!((t.steps[1].start_s - 6.0).abs() < 1e-12);
    assert!(t.steps[0].excitation.is_some() && t.steps[1..].iter().all(|s| s.excitation.is_none()));
    assert_eq!(t.steps[5].law, LawKind::RakhejaSankar { beta: 0.0 });
    assert_eq!(t.steps[5].current_map, CurrentMapConfig::Linear { i_max_a: 0.3 });
    // Steps tile the plan without gaps; a frequency's last step runs on to the next peak.
    for w in t.steps.windows(2) {
        assert!((w[0].end_s() - w[1].start_s).abs() < 1e-9, "{} -> {}", w[0].label, w[1].label);
        assert!(w[0].duration_s >= 6.0 - 1e-9 && w[0].duration_s <= 6.0 + 0.5 / 5.0 + 1e-9);
    }
    assert!(t.duration_s() > 21.0 * 120.0 && t.duration_s() < 21.0 * 120.0 + 2.0);

    let r = shipped("response-time.toml");
    assert_eq!(r.steps.len(), 1 + 2 * 10);
    let half = 0.5 * (4.0 * 0.01 / 0.1 + 0.005);
    assert!((r.steps[1].start_s - 4.0 * half).abs() < 1e-12);
    assert!(r.steps[1..].iter().all(|s| (s.duration_s - half).abs() < 1e-12));
    assert_eq!(r.steps[1].analysis, StepAnalysis::CurrentStep { from_a: 0.0, to_a: 0.4 });
    assert_eq!(r.steps[2].analysis, StepAnalysis::CurrentStep { from_a: 0.4, to_a: 0.0 });
    assert_eq!(r.steps[1].law, LawKind::Passive { fraction: 1.0 });

    let h = shipped("harmonics.toml");
    assert_eq!(h.steps.len(), 4);
    assert!(h.steps.iter().all(|s| matches!(s.analysis, StepAnalysis::Sine { spectrum: true, .. })));
    assert!(h.steps[1].excitation.is_none(), "R-S continues the passive step's sine");
}

#[test]
fn plan_errors_name_the_problem() {
    let e = err("name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nlaw = { law = \"passive\" }\nduration_s = 1\nbogus = 3\n");
    assert!(e.contains("plan.toml") && e.contains("bogus"), "{e}");
    let e = err("name = \"x\"\n");
    assert!(e.contains("block"), "{e}");
    let e =
        err("name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nlaw = { law = \"passive\" }\nduration_s = -1\n");
    assert!(e.contains("block 1 (\"a\") duration_s") && e.contains("-1"), "{e}");
    let e = err("name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nduration_s = 1\n");
    assert!(e.contains("laws") && e.contains("missing"), "{e}");
    let e = err("name = \"x\"\n[[block]]\nkind = \"warp\"\nname = \"a\"\n");
    assert!(e.contains("warp"), "{e}");
    let e = err(
        "name = \"x\"\n[[block]]\nkind = \"sweep\"\nname = \"s\"\nlaw = { law = \"passive\" }\namplitude_m = 0.002\n\
         freqs_hz = [5.0, 0.1]\nsettle_s = 1\nmeasure_s = 1\nramp_s = 0.5\n",
    );
    assert!(e.contains("freqs_hz[1]") && e.contains("0.1 Hz"), "{e}");
    let e = err(
        "name = \"x\"\n[[block]]\nkind = \"current-steps\"\nname = \"r\"\nexcitation = { kind = \"sine\", amplitude_m = 0.01, \
         freq_hz = 2.0 }\nlow_a = 0\nhigh_a = 0.4\nrepetitions = 2\n",
    );
    assert!(e.contains("triangle"), "{e}");
    let e = err(
        "name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nlaw = { law = \"nrs\", beta = 0.9, gamma = 0.5 }\nduration_s = 1\n",
    );
    assert!(e.contains("laws[0]") && e.contains("beta"), "{e}");
    let e = err("name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nlaw = { law = \"passive\" }\ni_max_a = [0.1, -2]\nduration_s = 1\n");
    assert!(e.contains("i_max_a[1]"), "{e}");
}

#[test]
fn schedule_checks_limits_and_switches_without_allocating_new_things() {
    let plan = parse(
        "name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nexcitation = { kind = \"sine\", amplitude_m = 0.002, freq_hz = 8.0 }\n\
         laws = [{ law = \"passive\" }, { law = \"rakheja-sankar\" }]\ni_max_a = [0.2, 0.3]\nduration_s = 0.01\n",
        "p",
        &map(),
    )
    .unwrap();
    assert_eq!(plan.steps.len(), 4);
    let cfg = DaemonConfig::default();
    let (mut backend, mut cycle) = cfg.build().unwrap();
    let mut s = Schedule::new(&plan, 500_000, &cfg.cycle.limits, Some(&backend)).unwrap();
    assert_eq!((s.start_cycle(0), s.start_cycle(1), s.start_cycle(3), s.end_cycle()), (0, 20, 60, 80));
    assert_eq!(s.due(0), Some(0));
    let a = s.apply(0, &mut cycle, Some(&mut backend));
    assert_eq!(a.law_changed, Some(LawKind::Passive { fraction: 1.0 }));
    assert_eq!(s.due(0), None);
    assert_eq!(s.due(19), None);
    assert_eq!(s.due(60), Some(1), "a skip over several starts applies them in order");
    s.apply(1, &mut cycle, Some(&mut backend));
    assert_eq!(cycle.current_map().i_max(), 0.3);
    let Backend::Sim(sim) = &backend else { panic!("a sim backend") };
    assert!(matches!(sim.rig().excitation(), Excitation::Sine { freq_hz, .. } if *freq_hz == 8.0));

    let mut limits = cfg.cycle.limits;
    limits.i_max_a = 0.25;
    let e = Schedule::new(&plan, 500_000, &limits, None).err().unwrap().to_string();
    assert!(e.contains("step 1") && e.contains("0.3 A") && e.contains("limits.i_max_a"), "{e}");
    // An excitation too fast for the configured rate is refused when the schedule is built.
    let fast = parse(
        "name = \"x\"\n[[block]]\nkind = \"step\"\nname = \"a\"\nexcitation = { kind = \"sine\", amplitude_m = 0.002, freq_hz = 600.0 }\n\
         law = { law = \"passive\" }\nduration_s = 1\n",
        "p",
        &map(),
    )
    .unwrap();
    let e = Schedule::new(&fast, 500_000, &cfg.cycle.limits, Some(&backend)).err().unwrap().to_string();
    assert!(e.contains("freq_hz"), "{e}");
}

use crate::backend::Backend;

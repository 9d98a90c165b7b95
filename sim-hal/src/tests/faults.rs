//! The fault schedule: what each kind does to the signals and the HAL calls, its transitions, the
//! seeded draw, and config errors.

use hal::{Command, Rig, SignalStatus};

use crate::{FaultConfig, FaultKind, FaultSignal, RandomFaults, SensorsConfig, SimConfig, SimRig};

fn rig(faults: Vec<FaultConfig>) -> SimRig {
    let cfg = SimConfig { sensors: SensorsConfig::ideal(), faults, ..SimConfig::default() };
    SimRig::new(&cfg).unwrap()
}

fn fault(kind: FaultKind, signal: FaultSignal, magnitude: f64) -> FaultConfig {
    // Cycles 100..110 at 2 kHz.
    FaultConfig { at_s: 0.05, duration_s: 0.005, kind, signal, magnitude }
}

/// Run 200 cycles with and without the fault; return both sample streams (None for a failed read).
fn run(f: FaultConfig) -> (Vec<Option<hal::Sample>>, Vec<hal::Sample>, Vec<bool>, SimRig) {
    let (mut a, mut b) = (rig(vec![f]), rig(vec![]));
    let (mut got, mut want, mut wrote) = (Vec::new(), Vec::new(), Vec::new());
    let cmd = Command { current: 0.2, shaker: None };
    for _ in 0..200 {
        got.push(a.read().ok());
        want.push(b.read().unwrap());
        wrote.push(a.write(&cmd).is_ok());
        b.write(&cmd).unwrap();
    }
    (got, want, wrote, a)
}

#[test]
fn each_sensor_fault_changes_only_its_window_and_signal() {
    for (kind, mag) in [
        (FaultKind::Dropout, 0.0),
        (FaultKind::Stuck, 0.0),
        (FaultKind::Spike, 0.01),
        (FaultKind::Nan, 0.0),
        (FaultKind::Infinite, 0.0),
        (FaultKind::Drift, 0.5),
        (FaultKind::Rail, 0.0),
        (FaultKind::Delay, 0.002),
    ] {
        let (got, want, wrote, _) = run(fault(kind, FaultSignal::XRel, mag));
        assert!(wrote.iter().all(|w| *w));
        for k in 0..200 {
            let (g, w) = (got[k].unwrap(), want[k]);
            assert_eq!((g.a_base, g.a_mass, g.force), (w.a_base, w.a_mass, w.force), "{kind:?} at {k}: other signals");
            if !(100..110).contains(&k) {
                assert_eq!(g.x_rel, w.x_rel, "{kind:?} at {k}: outside the window");
                continue;
            }
            let (x, s) = (g.x_rel.value, g.x_rel.status);
            match kind {
                FaultKind::Dropout => assert_eq!((x, s), (want[99].x_rel.value, SignalStatus::Stale)),
                FaultKind::Stuck => assert_eq!((x, s), (want[99].x_rel.value, SignalStatus::Fresh)),
                FaultKind::Spike => assert_eq!(x, w.x_rel.value + 0.01),
                FaultKind::Nan => assert!(x.is_nan() && s == SignalStatus::Fresh),
                FaultKind::Infinite => assert!(x.is_infinite()),
                FaultKind::Drift => assert!((x - w.x_rel.value - 0.5 * (k - 100) as f64 * 5e-4).abs() < 1e-15),
                FaultKind::Rail => assert_eq!(s, SignalStatus::OutOfRange),
                FaultKind::Delay => assert_eq!(x, want[k - 4].x_rel.value, "2 ms = 4 cycles old"),
                _ => unreachable!(),
            }
        }
    }
}

#[test]
fn hal_faults_fail_the_calls_and_a_failed_write_keeps_the_old_command() {
    let (got, _, wrote, _) = run(fault(FaultKind::ReadError, FaultSignal::All, 0.0));
    for (k, g) in got.iter().enumerate() {
        assert_eq!(g.is_none(), (100..110).contains(&k), "read at {k}");
    }
    assert!(wrote.iter().all(|w| *w));
    let mut a = rig(vec![fault(FaultKind::WriteError, FaultSignal::All, 0.0)]);
    for k in 0..200 {
        a.read().unwrap();
        let cmd = Command { current: if k < 100 { 0.1 } else { 0.3 }, shaker: None };
        let r = a.write(&cmd);
        assert_eq!(r.is_err(), (100..110).contains(&k), "write at {k}");
        assert_eq!(a.time_ns(), (k + 1) * 500_000, "time runs on");
        if (100..110).contains(&k) {
            assert!(a.effective_current() <= 0.1 + 1e-9, "the damper kept 0.1 A at {k}");
        }
    }
}

#[test]
fn transitions_are_queued_for_the_runner() {
    let (_, _, _, mut a) = run(fault(FaultKind::Spike, FaultSignal::AMass, 3.0));
    let t = a.take_fault_transition().unwrap();
    assert!(t.start && t.kind == FaultKind::Spike && t.signal == FaultSignal::AMass && t.index == 0);
    assert!(!a.take_fault_transition().unwrap().start);
    assert!(a.take_fault_transition().is_none());
}

#[test]
fn random_schedule_is_seeded_and_validated() {
    let r = RandomFaults { seed: 7, count: 40, from_s: 1.0, to_s: 9.0, max_duration_s: 0.2, kinds: vec![] };
    let a = crate::faults::schedule(&[], Some(&r));
    assert_eq!(a, crate::faults::schedule(&[], Some(&r)));
    assert_ne!(a, crate::faults::schedule(&[], Some(&RandomFaults { seed: 8, ..r.clone() })));
    assert_eq!(a.len(), 40);
    assert!(a.iter().all(|f| (1.0..=9.0).contains(&f.at_s) && f.duration_s <= 0.2));
    let text = "[[faults]]\nat_s = 1\nkind = \"nan\"\nsignal = \"a-mass\"\nwobble = 2\n";
    let e = toml::from_str::<SimConfig>(text).unwrap_err().to_string();
    assert!(e.contains("wobble"), "{e}");
    let cfg = SimConfig {
        faults: vec![FaultConfig {
            at_s: 1.0,
            duration_s: 0.1,
            kind: FaultKind::Delay,
            signal: FaultSignal::All,
            magnitude: 5.0,
        }],
        ..SimConfig::default()
    };
    let e = SimRig::new(&cfg).unwrap_err().to_string();
    assert!(e.contains("faults[0].magnitude"), "{e}");
}

//! Excitation switching: prepared swaps behave like `set_excitation`, and stepped-sine step starts
//! agree with `current_step`.

use hal::{Command, Rig};

use crate::{Excitation, SimConfig, SimRig};

#[test]
fn swap_equals_set_excitation() {
    let cfg = SimConfig::default();
    let mut a = SimRig::new(&cfg).unwrap();
    let mut b = SimRig::new(&cfg).unwrap();
    let next = Excitation::Sine { amplitude_m: 1.5e-3, freq_hz: 7.25 };
    let mut prepared = b.prepare_excitation(next.clone()).unwrap();
    let cmd = Command { current: 0.2, shaker: None };
    for k in 0..4000 {
        if k == 1234 {
            a.set_excitation(next.clone()).unwrap();
            b.swap_excitation(&mut prepared);
        }
        assert_eq!(a.read().unwrap(), b.read().unwrap(), "cycle {k}");
        a.write(&cmd).unwrap();
        b.write(&cmd).unwrap();
    }
    assert_eq!(format!("{:?}", a.truth()), format!("{:?}", b.truth()), "zeta is NaN for the MR damper");
    assert_eq!(b.config().excitation, next);
    assert_eq!(prepared.excitation(), &cfg.excitation, "the old excitation is handed back");
}

#[test]
fn prepare_rejects_bad_excitation() {
    let rig = SimRig::new(&SimConfig::default()).unwrap();
    let e = rig.prepare_excitation(Excitation::Sine { amplitude_m: 1e-3, freq_hz: 400.0 }).unwrap_err();
    assert!(e.to_string().contains("freq_hz"), "{e}");
}

#[test]
fn step_starts_match_current_step() {
    let e =
        Excitation::SteppedSine { amplitude_m: 1e-3, freqs_hz: vec![5.0, 7.3, 11.1, 15.0], dwell_s: 0.77, ramp_s: 0.0 };
    let starts = e.step_starts_ns();
    assert_eq!(starts.len(), 4);
    assert_eq!(starts[0], 0);
    for (i, w) in starts.windows(2).enumerate() {
        assert!(w[1] >= w[0] + 770_000_000, "dwell kept: {starts:?}");
        assert!(w[1] - w[0] <= 770_000_000 + (0.5 / [5.0, 7.3, 11.1][i] * 1e9) as u64 + 1, "{starts:?}");
    }
    for (i, &s) in starts.iter().enumerate() {
        assert_eq!(e.current_step(s as f64 * 1e-9 + 1e-7), Some(i));
        if i > 0 {
            assert_eq!(e.current_step(s as f64 * 1e-9 - 1e-7), Some(i - 1));
        }
    }
    assert!(Excitation::Sine { amplitude_m: 1e-3, freq_hz: 5.0 }.step_starts_ns().is_empty());
}

//! The latency-arranged MR and Bouc-Wen integrators against the models as they were (libm-grade tanh,
//! plain stage-by-stage RK4, the original Bouc-Wen internal-state update), on the same
//! base motion and command, through holds, switches and a command that moves every period: force
//! within 1e-10 N (the brief allows 1e-9 N), state and accelerometer inputs to rounding.

use crate::damper::mr::reference::RefMr;
use crate::damper::{BoucWenDamper, MrDamper, NonlinearForce, RefBoucWen};
use crate::excitation::BaseDrive;
use crate::plant::{Plant, SubstepSink};
use crate::{BoucWenConfig, Excitation, MrDamperConfig, SimConfig};

/// Records what the plant pushes to the accelerometer poles.
#[derive(Default)]
struct Rec(Vec<(f64, f64)>);

impl SubstepSink for Rec {
    const ACTIVE: bool = true;
    fn push(&mut self, a_base: f64, a_mass: f64) {
        self.0.push((a_base, a_mass));
    }
    fn gains(&self) -> (f64, f64) {
        (0.0, 0.0)
    }
    fn state(&self) -> (f64, f64) {
        (0.0, 0.0)
    }
    fn set_state(&mut self, _base: f64, _mass: f64) {}
}

/// Largest differences seen: force (N), x (m), v (m/s), sub-step mass acceleration (m/s^2).
#[derive(Debug, Default)]
struct Worst {
    force: f64,
    x: f64,
    v: f64,
    a_mass: f64,
}

/// Three levels held 37 periods each, then a command that moves every period.
fn current(k: u64) -> f64 {
    if k > 3000 {
        0.05 + 0.35 * ((k % 7) as f64) / 7.0
    } else {
        [0.4, 0.0, 0.2][(k / 37 % 3) as usize]
    }
}

/// Run `periods` periods of `exc` from x_r = `x0` through `fast` and `slow`, which take the command
/// and advance one period, returning the end force.
fn compare(
    exc: &Excitation,
    x0: f64,
    periods: u64,
    mut fast: impl FnMut(&mut Plant, f64, &[f64], &mut Rec) -> f64,
    mut slow: impl FnMut(&mut Plant, f64, &[f64], &mut Rec) -> f64,
) -> Worst {
    let cfg = SimConfig { excitation: exc.clone(), ..SimConfig::default() };
    let n = cfg.substeps() as usize;
    let h = cfg.physics_step_ns as f64 * 1e-9;
    let mut pf = Plant::new(&cfg.plant, x0, 0.0, h, n);
    let mut ps = pf.clone();
    let mut drive = BaseDrive::new(exc, cfg.period_ns, cfg.physics_step_ns);
    let mut acc = vec![0.0; 2 * n + 1];
    let (mut rf, mut rs) = (Rec::default(), Rec::default());
    let mut w = Worst::default();
    for k in 0..periods {
        drive.fill(k * cfg.period_ns, &mut acc);
        let ff = fast(&mut pf, current(k), &acc, &mut rf);
        let fs = slow(&mut ps, current(k), &acc, &mut rs);
        w.force = w.force.max((ff - fs).abs());
        w.x = w.x.max((pf.x - ps.x).abs());
        w.v = w.v.max((pf.v - ps.v).abs());
    }
    assert_eq!(rf.0.len(), rs.0.len());
    for (a, b) in rf.0.iter().zip(&rs.0) {
        assert_eq!(a.0.to_bits(), b.0.to_bits(), "base acceleration differs");
        w.a_mass = w.a_mass.max((a.1 - b.1).abs());
    }
    w
}

fn excitations() -> [(Excitation, f64); 3] {
    [
        // Saturating (|150 v| well past 16 for most of the cycle) and switching in and out of it.
        (Excitation::Sine { amplitude_m: 2e-3, freq_hz: 10.07 }, 0.0),
        // Never saturating: every stage through the table.
        (Excitation::Sine { amplitude_m: 2e-4, freq_hz: 4.0 }, 0.0),
        // A free decay from 5 mm through zero velocity and the sgn(x) switch.
        (Excitation::None, 5e-3),
    ]
}

#[test]
fn mr_fast_rk4_matches_stagewise() {
    // The default damper, and one with so much friction that the row look-ahead does not apply.
    for m in [MrDamperConfig::default(), MrDamperConfig { f1: 400.0, ..MrDamperConfig::default() }] {
        for (exc, x0) in excitations() {
            let h = 50e-6;
            let (mut df, mut ds) = (MrDamper::new(&m, h), RefMr::new(&m, h));
            let w = compare(
                &exc,
                x0,
                6000,
                |p, i, acc, rec| {
                    df.lag.set_command(i);
                    p.advance_mr(&mut df, acc, rec)
                },
                |p, i, acc, rec| {
                    ds.lag.set_command(i);
                    p.advance_nonlinear(&mut ds, acc, rec);
                    ds.force_now(p.x, p.v)
                },
            );
            let label = format!("f1 {} {exc:?}", m.f1);
            // Seen: force 3e-12 N (1e-11 N at f1 = 400), x 5e-17 m, v 3e-15 m/s.
            assert!(w.force < 1e-10, "{label}: {w:?}");
            assert!(w.x < 1e-15 && w.v < 1e-13 && w.a_mass < 1e-10, "{label}: {w:?}");
        }
    }
}

#[test]
fn bouc_wen_update_matches_previous() {
    for scale in [0.02, 1.0] {
        let c = BoucWenConfig { force_scale: scale, ..BoucWenConfig::default() };
        for (exc, x0) in excitations() {
            let h = 50e-6;
            let mut df = BoucWenDamper::new(&c, h);
            let mut ds = RefBoucWen(df.clone());
            let w = compare(
                &exc,
                x0,
                6000,
                |p, i, acc, rec| {
                    df.lag.set_command(i);
                    p.advance_bouc_wen(&mut df, acc, rec)
                },
                |p, i, acc, rec| {
                    ds.0.lag.set_command(i);
                    p.advance_nonlinear(&mut ds, acc, rec);
                    ds.force_now(p.x, p.v)
                },
            );
            let label = format!("scale {scale} {exc:?}");
            // Seen: force 1e-12 N, x 6e-17 m, v 2e-15 m/s.
            assert!(w.force < 1e-11, "{label}: {w:?}");
            assert!(w.x < 1e-15 && w.v < 1e-13 && w.a_mass < 1e-11, "{label}: {w:?}");
        }
    }
}

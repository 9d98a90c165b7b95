//! Deterministic, varied records for the logger's tests and its benchmark: every status, branch,
//! fail-safe cause and sign shows up, and values change every cycle (so compression is not flattered).

use std::path::PathBuf;

use controllers::{Branch, States};
use hal::SignalStatus;

use crate::record::{Record, Timing};
use crate::safety::FailCause;

const STATUSES: [SignalStatus; 4] =
    [SignalStatus::Fresh, SignalStatus::Stale, SignalStatus::OutOfRange, SignalStatus::Missing];
const BRANCHES: [Branch; 5] = [Branch::Constant, Branch::Max, Branch::High, Branch::Low, Branch::VeryLow];
const CAUSES: [Option<FailCause>; 7] = [
    None,
    Some(FailCause::BadSample),
    Some(FailCause::EstimatorSettling),
    Some(FailCause::HalError),
    Some(FailCause::Overrun),
    Some(FailCause::Operator),
    Some(FailCause::BadDemand),
];

/// Control period of the synthetic run, ns (2 kHz).
pub const PERIOD_NS: u64 = 500_000;

fn sign(v: f64) -> i8 {
    if v >= 0.0 {
        1
    } else {
        -1
    }
}

/// The record of cycle `k`.
pub fn record(k: u64) -> Record {
    let t = k as f64 * PERIOD_NS as f64 * 1e-9;
    let w = 2.0 * std::f64::consts::PI * 7.5;
    let x = 2e-3 * (w * t).sin();
    let v = 2e-3 * w * (w * t).cos();
    // Mostly fresh, every status now and then.
    let status =
        |i: u64| if (k + 3 * i) % 97 < 4 { STATUSES[((k / 97 + i) % 4) as usize] } else { SignalStatus::Fresh };
    let status = [status(0), status(1), status(2), status(3)];
    let fail_safe = if k % 53 < 7 { CAUSES[(k % 53) as usize] } else { None };
    Record {
        cycle: k,
        t_ns: k * PERIOD_NS,
        a_base: -w * w * 1e-3 * (w * t).sin() + 1e-4 * ((k * 7919) % 101) as f64,
        a_mass: -w * w * 1.5e-3 * (w * t + 0.3).sin(),
        x_rel: x,
        force: if status[3] == SignalStatus::Missing { f64::NAN } else { 150.0 * (w * t + 1.0).sin() },
        status,
        states: States {
            t_ns: k * PERIOD_NS,
            x_rel: x * 0.98,
            v_rel: v,
            v_mass: v * 0.4,
            v_base: -v * 0.6,
            sx: sign(x),
            sv: sign(v),
            s_vmass: sign(v * 0.4),
            s_vbase: sign(-v),
            valid: !k.is_multiple_of(211),
        },
        law_id: (k / 1000 % 6) as u8,
        branch: BRANCHES[(k % 5) as usize],
        fraction: (k % 11) as f64 / 10.0,
        requested_a: 0.04 * (k % 13) as f64,
        current_a: 0.4 * ((k % 17) as f64 / 16.0),
        fail_safe,
    }
}

/// The timing of cycle `k` of a run whose clock started at `t0_ns`: a few us of latency, tens of us of
/// execution, an occasional early wake.
pub fn timing(k: u64, t0_ns: u64) -> Timing {
    let deadline = t0_ns + k * PERIOD_NS;
    let woke = if k.is_multiple_of(1009) { deadline - 300 } else { deadline + 2_000 + (k * 7_919) % 6_000 };
    Timing {
        cycle: k,
        deadline_ns: deadline,
        woke_ns: woke,
        end_ns: woke + 20_000 + (k * 104_729) % 30_000,
        overruns: k / 50_000,
        missed: k / 100_000,
    }
}

/// A fresh, empty scratch directory under the system temp dir (for tests and the benchmark).
#[doc(hidden)]
pub fn scratch_dir(name: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    let dir = std::env::temp_dir().join(format!("rig-log-{name}-{}-{nanos}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("creating a scratch directory under the temp dir");
    dir
}

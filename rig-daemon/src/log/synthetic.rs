//! Deterministic, varied records for the logger's tests and its benchmark: every status, branch,
//! fail-safe cause and sign shows up, and values change every cycle (so compression is not flattered).
//! And a stepped-sine test ([`sine_plan`], [`sine_record`]) for the analysis benchmark.

use std::path::PathBuf;

use controllers::current_map::CurrentMapConfig;
use controllers::{Branch, LawKind, States};
use hal::SignalStatus;
use sim_hal::Excitation;

use crate::experiment::{PlanSpec, StepAnalysis, StepSpec};
use crate::record::{Record, Timing};
use crate::safety::FailCause;

const STATUSES: [SignalStatus; 4] =
    [SignalStatus::Fresh, SignalStatus::Stale, SignalStatus::OutOfRange, SignalStatus::Missing];
const BRANCHES: [Branch; 6] =
    [Branch::Constant, Branch::Max, Branch::High, Branch::Low, Branch::VeryLow, Branch::Fuzzy];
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
    let unsprung_status = status(4);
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
        // A 2-DOF signal in every status too (NaN when Missing, as the records of a real run).
        a_unsprung: if unsprung_status == SignalStatus::Missing {
            f64::NAN
        } else {
            -w * w * 1.2e-3 * (w * t + 0.1).sin()
        },
        a_unsprung_status: unsprung_status,
        states: States {
            t_ns: k * PERIOD_NS,
            x_rel: x * 0.98,
            v_rel: v,
            v_mass: v * 0.4,
            v_base: -v * 0.6,
            a_mass: -v * 31.0,
            sx: sign(x),
            sv: sign(v),
            s_vmass: sign(v * 0.4),
            s_vbase: sign(-v),
            valid: !k.is_multiple_of(211),
        },
        law_id: (k / 1000 % 7) as u8,
        branch: BRANCHES[(k % 6) as usize],
        fraction: (k % 11) as f64 / 10.0,
        requested_a: 0.04 * (k % 13) as f64,
        read_failed: k % 389 == 5,
        external_fault: if k % 401 < 3 { Some(FailCause::Overrun) } else { None },
        write_failed: k % 409 == 7,
        current_a: 0.4 * ((k % 17) as f64 / 16.0),
        fail_safe,
        // A CAN-like frame most cycles (counter wrapping at 256), now and then none, or no latency.
        frame_counter: (k % 31 != 4).then_some((k % 256) as i64),
        sync_latency_ns: (k % 31 != 4 && k % 37 != 9).then_some(400_000 + (k * 7_919) % 90_000),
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

/// Step length of [`sine_plan`], s (as `plans/transmissibility.toml`).
pub const SINE_STEP_S: f64 = 6.0;
/// Natural frequency of the bed [`sine_record`] responds like, Hz (the thesis bed: 6.78 kg, 11.3 kN/m).
pub const SINE_NATURAL_HZ: f64 = 6.5;
/// Base amplitude of [`sine_plan`], m.
pub const SINE_AMPLITUDE_M: f64 = 2e-3;
const SINE_FREQS: usize = 21; // 5 to 15 Hz in 0.5 Hz steps
const SINE_CURRENTS: [f64; 4] = [0.1, 0.3, 0.35, 0.4];
const SINE_LAWS: [LawKind; 5] = [
    LawKind::Passive { fraction: 1.0 },
    LawKind::RakhejaSankar { beta: 0.0 },
    LawKind::Nrs { beta: 0.0, gamma: 1.0 },
    LawKind::Nrs { beta: 0.0, gamma: 0.8 },
    LawKind::Nrs { beta: 0.0, gamma: 0.6 },
];

/// A stepped-sine transmissibility test of `cycles` cycles at 2 kHz, shaped like
/// `plans/transmissibility.toml`: 6 s steps (the last one shorter), 5 to 15 Hz at Y = 2 mm, each
/// frequency under 20 settings (passive, R-S, N-R-S Gamma 1, 0.8, 0.6 at four maximum currents), half
/// of each step settling. Past 420 steps (42 min) the pattern repeats in a new block. The plan of the
/// records [`sine_record`] makes, for analysis benchmarks.
pub fn sine_plan(cycles: u64) -> PlanSpec {
    let step_cycles = sine_step_cycles();
    let n = cycles.div_ceil(step_cycles).max(1);
    let steps = (0..n)
        .map(|i| {
            let i = i as usize;
            let freq_hz = 5.0 + 0.5 * (i % SINE_FREQS) as f64;
            let setting = i / SINE_FREQS % 20;
            let (law, i_max_a) = (SINE_LAWS[setting % 5], SINE_CURRENTS[setting / 5]);
            let cycles_here = (cycles.max(1) - i as u64 * step_cycles).min(step_cycles);
            let duration_s = cycles_here as f64 * PERIOD_NS as f64 * 1e-9;
            let pass = i / (SINE_FREQS * 20);
            StepSpec {
                index: i,
                block: if pass == 0 { "transmissibility".into() } else { format!("transmissibility-{pass}") },
                label: format!("transmissibility: {} {i_max_a} A, {freq_hz} Hz", crate::log::law_text(&law)),
                law,
                current_map: CurrentMapConfig::Linear { i_max_a },
                excitation: Some(Excitation::Sine { amplitude_m: SINE_AMPLITUDE_M, freq_hz }),
                start_s: i as f64 * SINE_STEP_S,
                duration_s,
                settle_s: duration_s / 2.0,
                analysis: StepAnalysis::Sine { freq_hz, amplitude_m: SINE_AMPLITUDE_M, spectrum: false },
            }
        })
        .collect();
    PlanSpec {
        name: "synthetic-transmissibility".into(),
        description: "synthetic stepped-sine response for the analysis benchmark".into(),
        natural_freq_hz: Some(SINE_NATURAL_HZ),
        steps,
    }
}

/// Cycles per step of [`sine_plan`].
pub fn sine_step_cycles() -> u64 {
    (SINE_STEP_S * 1e9 / PERIOD_NS as f64).round() as u64
}

/// A cheap deterministic noise in [-1, 1) (splitmix64 of `k` and a channel number).
fn noise(k: u64, channel: u64) -> f64 {
    let mut z = k.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ channel.wrapping_mul(0xD1B5_4A32_D192_ED03);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// The record of cycle `k` of the test `plan` (from [`sine_plan`]): the steady response of a 1-DOF bed
/// of natural frequency [`SINE_NATURAL_HZ`] to the step's base sine, with the step's law deciding the
/// damping from the signs of x_r and x_r' (so its effective damping ratio depends on the law and
/// current), a small third harmonic when the law switches, sensor noise, and the estimator settling
/// over the first 0.2 s. Fast (a few sin/cos), stateless, deterministic.
pub fn sine_record(plan: &PlanSpec, k: u64) -> Record {
    let step = &plan.steps[((k / sine_step_cycles()) as usize).min(plan.steps.len() - 1)];
    let (y_amp, freq) = match step.analysis {
        StepAnalysis::Sine { amplitude_m, freq_hz, .. } => (amplitude_m, freq_hz),
        _ => (SINE_AMPLITUDE_M, 10.0),
    };
    let i_max = step.i_max_a();
    let (semi_active, gamma) = match step.law {
        LawKind::Passive { .. } => (false, 1.0),
        LawKind::Nrs { gamma, .. } => (true, gamma),
        _ => (true, 1.0),
    };
    let zeta_max = 0.8 * i_max / 0.4;
    // On-off damping acts on about half of each period.
    let zeta = 0.02 + if semi_active { 0.5 * gamma * zeta_max } else { zeta_max };
    let (w, wn) = (2.0 * std::f64::consts::PI * freq, 2.0 * std::f64::consts::PI * SINE_NATURAL_HZ);
    let r = w / wn;
    // Transmissibility H = (1 + 2i zeta r) / (1 - r^2 + 2i zeta r): x = Y |H| sin(w t + arg H).
    let (nr, ni, dr, di) = (1.0, 2.0 * zeta * r, 1.0 - r * r, 2.0 * zeta * r);
    let d2 = dr * dr + di * di;
    let (hr, hi) = ((nr * dr + ni * di) / d2, (ni * dr - nr * di) / d2);
    let (x_amp, phase) = (y_amp * hr.hypot(hi), hi.atan2(hr));
    let t = k as f64 * PERIOD_NS as f64 * 1e-9;
    let (sy, cy) = (w * t).sin_cos();
    let (sx, cx) = (w * t + phase).sin_cos();
    let h3 = if semi_active { 0.03 * x_amp } else { 0.0 };
    let (s3, c3) = (3.0 * (w * t + phase)).sin_cos();
    let y = y_amp * sy;
    let x = x_amp * sx + h3 * s3;
    let (v_base, v_mass) = (y_amp * w * cy, x_amp * w * cx + 3.0 * w * h3 * c3);
    let (a_base, a_mass) = (-w * w * y, -w * w * x_amp * sx - 9.0 * w * w * h3 * s3);
    let (x_rel, v_rel) = (x - y, v_mass - v_base);
    let valid = k >= 400;
    let (branch, fraction) = match step.law {
        LawKind::Passive { fraction } => (Branch::Constant, fraction),
        _ if x_rel * v_rel <= 0.0 => (Branch::Low, 0.0),
        LawKind::Nrs { gamma, .. } if gamma < 1.0 => (Branch::High, gamma),
        _ => (Branch::Max, 1.0),
    };
    let requested_a = fraction * i_max;
    let fail_safe = (!valid).then_some(FailCause::EstimatorSettling);
    let current_a = if valid { requested_a } else { 0.0 };
    // m = 6.78 kg; c = 2 zeta_max fraction w_n m.
    let force = -2.0 * zeta_max * fraction * wn * 6.78 * v_rel + 0.5 * noise(k, 3);
    Record {
        cycle: k,
        t_ns: k * PERIOD_NS,
        a_base: a_base + 0.02 * noise(k, 0),
        a_mass: a_mass + 0.02 * noise(k, 1),
        x_rel: x_rel + 5e-6 * noise(k, 2),
        force,
        status: [SignalStatus::Fresh; 4],
        a_unsprung: f64::NAN,
        a_unsprung_status: SignalStatus::Missing,
        states: States {
            t_ns: k * PERIOD_NS,
            x_rel,
            v_rel,
            v_mass,
            v_base,
            a_mass,
            sx: sign(x_rel),
            sv: sign(v_rel),
            s_vmass: sign(v_mass),
            s_vbase: sign(v_base),
            valid,
        },
        law_id: step.law.id(),
        branch,
        fraction,
        requested_a,
        current_a,
        fail_safe,
        read_failed: false,
        external_fault: None,
        write_failed: false,
        frame_counter: None,
        sync_latency_ns: None,
    }
}

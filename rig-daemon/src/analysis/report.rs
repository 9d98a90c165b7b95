//! What `rig analyze` produces: the [`AnalysisReport`] (serialised as the JSON document of
//! docs/analysis-json.md, `schema: 1`) and its parts.

use controllers::LawKind;
use serde::Serialize;

use crate::sweep::RmsFigures;

/// Version of the JSON document.
pub const SCHEMA: u32 = 1;

/// The analysis of one log.
#[derive(Debug, Clone, Serialize)]
pub struct AnalysisReport {
    /// Schema version of this document ([`SCHEMA`]).
    pub schema: u32,
    /// The log analysed.
    pub path: String,
    /// The experiment plan's name; `None` for a log without one (a plain `rig run`).
    pub plan: Option<String>,
    /// Steps in the plan (1 for a log without one).
    pub plan_steps: usize,
    /// Backend that wrote the log (`sim`, `sim-lockstep`, ...), from its config metadata.
    pub backend: String,
    /// Control period, ns.
    pub period_ns: u64,
    /// Natural frequency used for eta = max|x''| / (w_n^2 Y), Hz (plan's, else the config's plant).
    pub natural_freq_hz: Option<f64>,
    /// Damper model of the logged config (`ideal`, `mr`, `bouc-wen`), when it has a `[sim]`.
    pub damper: Option<String>,
    /// `/rig/state` records read from the file.
    pub records: u64,
    /// Records that went into the analysed steps.
    pub records_analysed: u64,
    /// True when the file ends early (killed daemon, full disk): analysed up to there.
    pub truncated: bool,
    /// Everything the reader should know about the figures: truncation, non-fresh samples, steps cut
    /// short, missing metadata.
    pub warnings: Vec<String>,
    /// Per analysed step, in log order.
    pub steps: Vec<StepReport>,
    /// Transmissibility curves: sine steps grouped by (block, law, maximum current), by frequency.
    pub curves: Vec<Curve>,
    /// 90 % response times over all current steps; `None` without any.
    pub response_times: Option<ResponseSummary>,
}

/// What a step was analysed as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StepKind {
    /// Steady-state sine response.
    Sine,
    /// Damper force response to a current step.
    CurrentStep,
    /// Basic statistics only.
    None,
}

/// One step of the log.
#[derive(Debug, Clone, Serialize)]
pub struct StepReport {
    /// Step index in the plan (0 for a log without a plan).
    pub index: usize,
    /// The plan's label (`whole log` without a plan).
    pub label: String,
    /// The plan block it came from (empty without a plan).
    pub block: String,
    /// The law in force.
    pub law: Option<LawKind>,
    /// Maximum current of the step's current map, A.
    pub i_max_a: Option<f64>,
    /// What it was analysed as.
    pub kind: StepKind,
    /// Cycle of its first record.
    pub start_cycle: u64,
    /// Sample time of its first record, s.
    pub start_s: f64,
    /// False when the log ends (or the run stopped) before the step's planned end.
    pub complete: bool,
    /// Statistics over all its records.
    pub stats: BasicStats,
    /// Sine figures (kind `sine`, when they could be computed).
    pub sine: Option<SineResult>,
    /// Response-time figures (kind `current-step`, when they could be computed).
    pub current_step: Option<ResponseResult>,
    /// Why the step's figures are missing, if they are.
    pub error: Option<String>,
}

/// Statistics over every record of a step.
#[derive(Debug, Clone, Default, Serialize)]
pub struct BasicStats {
    /// Records in the step.
    pub records: u64,
    /// Cycles missing between its records: deadlines the RT loop skipped (overruns), or records lost to
    /// log drops or write errors.
    pub missing_cycles: u64,
    /// Length from the first to one period past the last record, s.
    pub duration_s: f64,
    /// Records whose a_base, a_mass, x_rel, force was not fresh (force: only when the log has one).
    pub not_fresh: [u64; 4],
    /// Records whose HAL read failed.
    pub read_failures: u64,
    /// Mean current written, A.
    pub mean_current_a: f64,
    /// Smallest current written, A.
    pub min_current_a: f64,
    /// Largest current written, A.
    pub max_current_a: f64,
    /// Share of records in fail-safe.
    pub fail_safe_share: f64,
    /// Mean measured x_r, m (fresh samples).
    pub x_rel_mean_m: f64,
    /// RMS of measured x_r, m (fresh samples).
    pub x_rel_rms_m: f64,
    /// Largest |x_r|, m (fresh samples).
    pub x_rel_max_abs_m: f64,
    /// RMS of measured x'', m/s^2 (fresh samples).
    pub a_mass_rms_mps2: f64,
    /// Largest |x''|, m/s^2 (fresh samples).
    pub a_mass_max_abs_mps2: f64,
    /// Mean measured damper force, N; `None` without a force signal.
    pub force_mean_n: Option<f64>,
}

/// Steady-state figures of a sine step, over whole excitation periods.
#[derive(Debug, Clone, Serialize)]
pub struct SineResult {
    /// Excitation frequency, Hz.
    pub freq_hz: f64,
    /// Base amplitude Y, m.
    pub amplitude_m: f64,
    /// Frequency ratio r = f / f_n.
    pub r: f64,
    /// Time from the step's start before the window, s.
    pub settle_s: f64,
    /// Start of the measured window after the step's start, s.
    pub window_start_s: f64,
    /// Whole excitation periods in the window.
    pub periods: u64,
    /// Periods the plan allowed for (`None` for a log without a plan, measured to its end).
    pub planned_periods: Option<u64>,
    /// Records in the window used (a_mass and x_rel fresh).
    pub samples: u64,
    /// Records in the window skipped because a_mass or x_rel was not fresh.
    pub skipped: u64,
    /// Max-Max eta from the raw measured x'': max|x''| / (w_n^2 Y).
    pub eta: f64,
    /// Max-Max lambda from the raw measured x_r: max|x_r| / Y.
    pub lambda: f64,
    /// Max-Max eta of the fitted periodic part of x'' (harmonics 1..7; its mean is left out, see
    /// `accel_offset`): robust to sensor noise.
    pub eta_periodic: f64,
    /// Max-Max lambda of the fitted periodic part of x_r (mean + harmonics 1..7).
    pub lambda_periodic: f64,
    /// Max-Max eta of the synchronous average of x'' (its mean waveform over the window's periods, in
    /// up to 128 phase bins; mean left out as for `eta_periodic`): robust to noise and, unlike the
    /// 7-harmonic fit, to jumps in x'' (switched or friction dampers).
    pub eta_sync: f64,
    /// Max-Max lambda of the synchronous average of x_r (mean kept).
    pub lambda_sync: f64,
    /// Mean of the measured x'' over w_n^2 Y. In a steady state x'' has no mean (x' is periodic), so
    /// this is the accelerometer's bias, which the raw `eta` carries and `eta_periodic` does not.
    pub accel_offset: f64,
    /// First-harmonic eta.
    pub eta_h1: f64,
    /// First-harmonic lambda.
    pub lambda_h1: f64,
    /// Harmonics 1..7 of x'', each over w_n^2 Y (index 0 is the first).
    pub eta_harmonics: [f64; 7],
    /// Mean of x_r over Y.
    pub mean_offset: f64,
    /// Non-synchronous part of x_r (sqrt 2 x residual RMS of the fit) over Y.
    pub nonsync: f64,
    /// `nonsync` above `sweep::NONSYNC_FLAG`: not a periodic steady state.
    pub nonsync_flag: bool,
    /// Mean current written over the window, A.
    pub mean_current_a: f64,
    /// Share of the window's records in fail-safe.
    pub fail_safe_share: f64,
    /// Averaging-method eta (ideal damper and a law with quadrant fractions only).
    pub predicted_eta: Option<f64>,
    /// Averaging-method lambda.
    pub predicted_lambda: Option<f64>,
    /// FFT amplitude spectrum of x'' (steps with `spectrum = true`).
    pub spectrum: Option<Spectrum>,
}

/// Hann-windowed FFT amplitude spectrum of x'' over the step's window.
#[derive(Debug, Clone, Serialize)]
pub struct Spectrum {
    /// Samples transformed (whole periods, at most 2^18).
    pub samples: usize,
    /// Bin spacing, Hz.
    pub resolution_hz: f64,
    /// Largest local maxima, largest first.
    pub peaks: Vec<Peak>,
    /// Amplitude at 3 f over the amplitude at f.
    pub h3_over_h1: f64,
    /// (frequency Hz, amplitude m/s^2) up to about 10.5 f, for plots (not in the JSON).
    #[serde(skip)]
    pub curve: Vec<(f64, f64)>,
}

/// One spectral peak.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Peak {
    /// Frequency, Hz.
    pub freq_hz: f64,
    /// Frequency over the excitation frequency.
    pub order: f64,
    /// Amplitude, m/s^2.
    pub amplitude_mps2: f64,
    /// Amplitude over w_n^2 Y.
    pub eta: f64,
}

/// The damper force's response to a current step.
#[derive(Debug, Clone, Serialize)]
pub struct ResponseResult {
    /// Current before the step, A.
    pub from_a: f64,
    /// Current after the step, A.
    pub to_a: f64,
    /// True when the current rises.
    pub rising: bool,
    /// Time from the sample of the first cycle with the new command to 90 % of the force change, ms.
    pub t90_ms: f64,
    /// Mean force before the step, N.
    pub f0_n: f64,
    /// Mean force well after the step, N.
    pub f1_n: f64,
    /// Standard deviation of the force in the F0 window, N (the load cell's noise there).
    pub noise_n: f64,
    /// F0 window, ms relative to the step ([start, end)).
    pub f0_window_ms: [f64; 2],
    /// F1 window, ms relative to the step ([start, end)).
    pub f1_window_ms: [f64; 2],
    /// Force samples used from the step's start to the F1 window's end.
    pub samples: u64,
    /// (t ms, force N) from before the step to the end of the F1 window, for plots (not in the JSON).
    #[serde(skip)]
    pub trace: Vec<(f64, f64)>,
}

/// One transmissibility curve: the sine steps of one block, law and maximum current, by frequency.
#[derive(Debug, Clone, Serialize)]
pub struct Curve {
    /// Plan block.
    pub block: String,
    /// Law name.
    pub law: String,
    /// The law and its parameters.
    pub params: LawKind,
    /// Maximum current of the map, A.
    pub i_max_a: f64,
    /// Points by frequency.
    pub points: Vec<CurvePoint>,
    /// RMS over r (trapezoidal, eq. 3-23) of Max-Max and first-harmonic figures (and the prediction).
    pub rms: RmsFigures,
    /// RMS of eta_periodic.
    pub rms_eta_periodic: f64,
    /// RMS of lambda_periodic.
    pub rms_lambda_periodic: f64,
    /// RMS of eta_sync.
    pub rms_eta_sync: f64,
    /// RMS of lambda_sync.
    pub rms_lambda_sync: f64,
    /// Points flagged as not periodic.
    pub nonsync_points: usize,
}

/// One point of a [`Curve`].
#[derive(Debug, Clone, Serialize)]
pub struct CurvePoint {
    /// Step index.
    pub step: usize,
    /// Frequency, Hz.
    pub freq_hz: f64,
    /// r = f / f_n.
    pub r: f64,
    /// Max-Max eta (raw).
    pub eta: f64,
    /// Max-Max lambda (raw).
    pub lambda: f64,
    /// Max-Max eta of the periodic part.
    pub eta_periodic: f64,
    /// Max-Max lambda of the periodic part.
    pub lambda_periodic: f64,
    /// Max-Max eta of the synchronous average.
    pub eta_sync: f64,
    /// Max-Max lambda of the synchronous average.
    pub lambda_sync: f64,
    /// First-harmonic eta.
    pub eta_h1: f64,
    /// First-harmonic lambda.
    pub lambda_h1: f64,
    /// Not periodic.
    pub nonsync_flag: bool,
    /// Averaging-method eta.
    pub predicted_eta: Option<f64>,
    /// Averaging-method lambda.
    pub predicted_lambda: Option<f64>,
}

/// Response times of the current steps (thesis Table 11 columns).
#[derive(Debug, Clone, Serialize)]
pub struct ResponseSummary {
    /// Rising current steps.
    pub rising: Option<TimeStats>,
    /// Falling current steps.
    pub falling: Option<TimeStats>,
    /// All of them.
    pub all: Option<TimeStats>,
    /// Current steps whose response time could not be measured (see their `error`).
    pub failed: usize,
}

/// Mean, min and max of a set of response times.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TimeStats {
    /// Steps.
    pub count: usize,
    /// Mean, ms.
    pub mean_ms: f64,
    /// Smallest, ms.
    pub min_ms: f64,
    /// Largest, ms.
    pub max_ms: f64,
}

impl TimeStats {
    /// Statistics of `v` (ms); `None` when empty.
    pub fn of(v: &[f64]) -> Option<TimeStats> {
        if v.is_empty() {
            return None;
        }
        let (mut min, mut max, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
        for &x in v {
            min = min.min(x);
            max = max.max(x);
            sum += x;
        }
        Some(TimeStats { count: v.len(), mean_ms: sum / v.len() as f64, min_ms: min, max_ms: max })
    }
}

//! The thesis's 6.2 study on the simulated Table 17 quarter car: fig. 104 (RMS of sprung-mass
//! acceleration against RMS of stroke over a 0-10 Hz sine road, Y = 0.1 m, for C_max = 4 000 ...
//! 20 000 N s/m) and Table 18 (time-domain reductions against passive, C_min,max = 0, 12 000 N s/m).
//!
//! `cargo run -p sim-hal --release --example quarter_car_study [-- --lag-ms T] [--quick]`
//!
//! - The damper is the ideal controllable one: c = fraction C_max, C_min = 0 (beta = 0), switched
//!   instantly at each 2 kHz control sample and held for the period (`--lag-ms T` puts a first-order
//!   lag with a 90 % time of T ms on the damping instead).
//! - The fuzzy law (6.2, `LawKind::Fuzzy` with the default sets) has [C_min, C_max] = [0, C_max] of
//!   the run, as the thesis's fig. 104 varies C_max for it too.
//! - The laws are the daemon's (`controllers::Law`) on the exact states with plain signs
//!   (`controllers::truth_states`): x_rel = stroke x_b - x_w, v_rel = its rate, v_mass = x_b',
//!   and v_base = x_w', the unsprung mass velocity, where the 1-DOF law reads the base velocity. So
//!   skyhook is eq. 1-18 (x_b' (x_b' - x_w') >= 0: C_max), groundhook eq. 1-20
//!   (x_w' (x_b' - x_w') >= 0: 0), R-S eq. 1-25, LRD eq. 1-26.
//! - Frequency domain (fig. 104): one run per frequency, 0.25 to 10 Hz in 0.25 Hz steps, from rest,
//!   the road faded in over 2 s, 20 s in all (6.2.3: "the simulations are run for 20 s"); the peaks of
//!   |x_b''| and |x_b - x_w| over the last whole cycles spanning at least 5 s are the steady-state
//!   amplitudes (the thesis's Max-Max reading, eq. 1-11 and 1-14); sqrt(2) times their RMS over the
//!   same window is printed too. RMS over frequency as eq. 3-23, sqrt(1 / (f_max - f_min) sum
//!   f^2 df), trapezoid on the grid with the 0 Hz point at 0 (nothing moves at 0 Hz).
//! - Time domain (Table 18): a 20 s linear chirp 0.1 -> 10 Hz, Y = 0.1 m; peak and RMS of x_b'' and
//!   of the stroke over the whole run, reductions against passive at C_max = 12 000 and at 6 000.

use controllers::filters::Biquad;
use controllers::fuzzy::RuleSets;
use controllers::{truth_states, FuzzyConfig, Law, LawKind};
use hal::{Command, Rig};
use sim_hal::{
    DamperConfig, Excitation, IdealDamperConfig, QuarterCarConfig, QuarterCarRig, QuarterCarSimConfig, QuarterCarTruth,
    SensorsConfig,
};

/// Road amplitude Y, m (6.2.1).
const Y: f64 = 0.1;
/// C_max values of fig. 104, N s/m.
const C_MAX: [f64; 5] = [4000.0, 6000.0, 8000.0, 16_000.0, 20_000.0];
/// C_max of the time-domain runs (6.2.2), N s/m.
const C_TIME: f64 = 12_000.0;
/// The nominal passive damper of the comparisons, N s/m.
const C_NOMINAL: f64 = 6000.0;
/// LRD threshold, m: half the road amplitude (the thesis does not give its "well-tuned" value).
const LRD_DELTA: f64 = 0.05;

/// A control law of the study: what it decides from the car's exact state.
#[derive(Debug, Clone, Copy)]
enum Controller {
    /// Constant c_passive, N s/m (the ideal damper then sits at c_passive / C_max).
    Passive(f64),
    /// Passive at C_max.
    PassiveMax,
    /// One of the daemon's on-off laws.
    Law(LawKind),
    /// A law fed the stroke through a 2nd-order high-pass at `cutoff` Hz, as the daemon's estimator
    /// removes the offset of x_r (0.2 Hz there) before the laws see it.
    LawHp(LawKind, f64),
    /// The fuzzy law of 6.2 (`LawKind::Fuzzy`, the default sets) with its output universe [0, C_max] of
    /// the run, fed x_b', x_w', the stroke rate and x_b'', with rule tables 14, 15, 16 on or off.
    Fuzzy([bool; 3]),
}

impl Controller {
    fn name(&self) -> String {
        match self {
            Controller::Passive(c) => format!("passive {c:.0}"),
            Controller::PassiveMax => "passive C_max".into(),
            Controller::Law(k) => match k {
                LawKind::Lrd { delta_m, .. } => format!("lrd {delta_m} m"),
                k => k.name().into(),
            },
            Controller::LawHp(k, fc) => format!("{} hp {fc} Hz", k.name()),
            Controller::Fuzzy([true, true, true]) => "fuzzy".into(),
            Controller::Fuzzy(on) => {
                let t: Vec<&str> = ["14", "15", "16"].iter().zip(on).filter(|(_, &b)| b).map(|(t, _)| *t).collect();
                format!("fuzzy T{}", t.join("+T"))
            }
        }
    }
}

/// A controller bound to a run: decides a damping fraction of C_max at each sample.
enum Running {
    Constant(f64),
    Law(Law),
    LawHp(Law, Biquad),
}

/// Control period of the study, s.
const DT: f64 = 500e-6;

impl Running {
    fn new(c: Controller, c_max: f64) -> Running {
        match c {
            Controller::Passive(cp) => Running::Constant((cp / c_max).min(1.0)),
            Controller::PassiveMax => Running::Constant(1.0),
            Controller::Law(k) => Running::Law(Law::new(k).expect("law parameters")),
            Controller::LawHp(k, fc) => {
                Running::LawHp(Law::new(k).expect("law parameters"), Biquad::high_pass(fc).expect("cutoff"))
            }
            Controller::Fuzzy([a, b, c]) => {
                let rule_sets = RuleSets { sprung_velocity: a, unsprung_velocity: b, sprung_acceleration: c };
                let cfg = FuzzyConfig { c_max_nspm: c_max, rule_sets, ..FuzzyConfig::default() };
                Running::Law(Law::new(LawKind::Fuzzy(cfg)).expect("fuzzy parameters"))
            }
        }
    }

    fn decide(&mut self, t_ns: u64, t: &QuarterCarTruth) -> f64 {
        match self {
            Running::Constant(f) => *f,
            Running::Law(law) => {
                // The unsprung mass velocity stands where the 1-DOF law reads the base velocity.
                let s = truth_states(t_ns, t.stroke, t.v_stroke, t.v_sprung, t.v_unsprung).with_a_mass(t.a_sprung);
                law.decide(&s).fraction
            }
            Running::LawHp(law, hp) => {
                let x = hp.update(t.stroke, DT);
                let s = truth_states(t_ns, x, t.v_stroke, t.v_sprung, t.v_unsprung);
                law.decide(&s).fraction
            }
        }
    }
}

/// The Table 17 car with the ideal damper at `c_max` and road `exc`.
fn car(c_max: f64, lag_s: f64, exc: Excitation) -> QuarterCarSimConfig {
    let plant = QuarterCarConfig::preset("quarter-car-table17").expect("preset");
    let zeta_max = plant.damping_ratio(c_max);
    QuarterCarSimConfig {
        plant,
        damper: DamperConfig::Ideal(IdealDamperConfig { zeta_max, i_max: 1.0, response_time_s: lag_s }),
        sensors: SensorsConfig::ideal(),
        excitation: exc,
        ..QuarterCarSimConfig::default()
    }
}

/// Peak and RMS of x_b'' and of the stroke over a window of a run.
#[derive(Debug, Clone, Copy, Default)]
struct Stats {
    peak_acc: f64,
    peak_stroke: f64,
    sum_acc2: f64,
    sum_stroke2: f64,
    sum_stroke: f64,
    n: u64,
}

impl Stats {
    fn push(&mut self, t: &QuarterCarTruth) {
        self.peak_acc = self.peak_acc.max(t.a_sprung.abs());
        self.peak_stroke = self.peak_stroke.max(t.stroke.abs());
        self.sum_acc2 += t.a_sprung * t.a_sprung;
        self.sum_stroke2 += t.stroke * t.stroke;
        self.sum_stroke += t.stroke;
        self.n += 1;
    }
    fn rms_acc(&self) -> f64 {
        (self.sum_acc2 / self.n.max(1) as f64).sqrt()
    }
    fn rms_stroke(&self) -> f64 {
        (self.sum_stroke2 / self.n.max(1) as f64).sqrt()
    }
    fn mean_stroke(&self) -> f64 {
        self.sum_stroke / self.n.max(1) as f64
    }
}

/// Run `cfg` under `ctl` for `total_s`, collecting statistics from `from_s` on.
fn simulate(cfg: &QuarterCarSimConfig, ctl: Controller, c_max: f64, total_s: f64, from_s: f64) -> Stats {
    let mut rig = QuarterCarRig::new(cfg).expect("config");
    let mut law = Running::new(ctl, c_max);
    let n = (total_s / (cfg.period_ns as f64 * 1e-9)).round() as u64;
    let mut st = Stats::default();
    for _ in 0..n {
        let t = rig.truth();
        if t.t_s >= from_s {
            st.push(&t);
        }
        let fraction = law.decide(rig.time_ns(), &t);
        rig.write(&Command { current: fraction, shaker: None }).expect("write");
    }
    let t = rig.truth();
    st.push(&t);
    st
}

/// Frequencies of the sweep, Hz.
fn freqs(quick: bool) -> Vec<f64> {
    let df = if quick { 1.0 } else { 0.25 };
    (1..).map(|k| k as f64 * df).take_while(|f| *f <= 10.0 + 1e-9).collect()
}

/// One frequency of a sweep: the window's statistics.
#[derive(Debug, Clone, Copy)]
struct Point {
    f: f64,
    st: Stats,
}

/// How a frequency's amplitude is read from its window.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Reading {
    /// The peak |value| (the thesis's Max-Max, eq. 1-11 and 1-14).
    Peak,
    /// sqrt(2) times the window's RMS (the amplitude of a sine of that RMS; insensitive to switching
    /// spikes and to a slow offset's extremes).
    Rms,
}

impl Point {
    /// (|x_b''| m/s^2, |stroke| m) read as `r`.
    fn read(&self, r: Reading) -> (f64, f64) {
        match r {
            Reading::Peak => (self.st.peak_acc, self.st.peak_stroke),
            Reading::Rms => (2f64.sqrt() * self.st.rms_acc(), 2f64.sqrt() * self.st.rms_stroke()),
        }
    }
}

/// The steady-state sweep of one controller at one C_max.
fn sweep(ctl: Controller, c_max: f64, lag_s: f64, quick: bool) -> Vec<Point> {
    freqs(quick)
        .into_iter()
        .map(|f| {
            let exc = Excitation::SteppedSine { amplitude_m: Y, freqs_hz: vec![f], dwell_s: 1e3, ramp_s: 2.0 };
            // The last whole number of cycles spanning at least 5 s (8 s at 0.25 Hz).
            let window = (5.0 * f).ceil() / f;
            Point { f, st: simulate(&car(c_max, lag_s, exc), ctl, c_max, 20.0, 20.0 - window) }
        })
        .collect()
}

/// Eq. 3-23 over 0..f_max: trapezoid on the grid, the 0 Hz point 0.
fn rms_over_freq(points: &[(f64, f64)]) -> f64 {
    let mut prev = (0.0, 0.0);
    let mut sum = 0.0;
    for &(f, v) in points {
        sum += 0.5 * (v * v + prev.1 * prev.1) * (f - prev.0);
        prev = (f, v);
    }
    (sum / prev.0).sqrt()
}

/// RMS over frequency of (|x_b''| m/s^2, |stroke| m) read as `r`.
fn rms_pair(s: &[Point], r: Reading) -> (f64, f64) {
    let a: Vec<(f64, f64)> = s.iter().map(|p| (p.f, p.read(r).0)).collect();
    let x: Vec<(f64, f64)> = s.iter().map(|p| (p.f, p.read(r).1)).collect();
    (rms_over_freq(&a), rms_over_freq(&x))
}

/// Run `jobs` on up to two threads (the machine is shared), results in job order.
fn par_map<J: Sync, R: Send>(jobs: &[J], f: impl Fn(&J) -> R + Sync) -> Vec<R> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get()).min(2);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, R)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(j) = jobs.get(i) else { break };
                        mine.push((i, f(j)));
                    }
                    mine
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("worker")).collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let lag_s = args
        .iter()
        .position(|a| a == "--lag-ms")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse::<f64>().expect("--lag-ms takes a number") * 1e-3)
        .unwrap_or(0.0);
    let plant = QuarterCarConfig::preset("quarter-car-table17").expect("preset");
    let (f1, f2) = plant.natural_freqs_hz();
    let lag = if lag_s > 0.0 { format!("lag t90 {:.1} ms", lag_s * 1e3) } else { "switched instantly".into() };
    println!("# Quarter car, thesis Table 17: m_b 2000 kg, m_w 100 kg, k1 90 000 N/m, k2 900 000 N/m");
    println!("natural frequencies {f1:.4} Hz (body), {f2:.3} Hz (wheel hop); w_b = {:.4} rad/s", plant.omega_b());
    println!("ideal damper, C_min = 0, {lag}; road Y = {Y} m; laws on exact states, 2 kHz zero-order hold\n");

    let laws = [
        Controller::PassiveMax,
        Controller::Law(LawKind::Skyhook { beta: 0.0 }),
        Controller::Law(LawKind::Groundhook { beta: 0.0 }),
        Controller::Law(LawKind::RakhejaSankar { beta: 0.0 }),
        Controller::LawHp(LawKind::RakhejaSankar { beta: 0.0 }, 0.2),
        Controller::Law(LawKind::Lrd { delta_m: LRD_DELTA, beta: 0.0 }),
        Controller::Fuzzy([true; 3]),
    ];
    // The fuzzy law with fewer rule tables (at C_max 12 000 only): how much the "medium" pull of the
    // neutral rows (docs/fuzzy.md) decides its result.
    let fuzzy_variants = [[true, false, false], [true, false, true], [true, true, false]].map(Controller::Fuzzy);

    // Fig. 104: every (law, C_max), plus C_max = 12 000 for the steady-state reading of Table 18.
    let c_list: Vec<f64> = C_MAX.iter().copied().chain([C_TIME]).collect();
    let mut jobs: Vec<(Controller, f64)> = Vec::new();
    for &c in &c_list {
        for &l in &laws {
            jobs.push((l, c));
        }
    }
    // LRD threshold sensitivity at C_max = 12 000, and the nominal passive.
    for d in [0.02, 0.1] {
        jobs.push((Controller::Law(LawKind::Lrd { delta_m: d, beta: 0.0 }), C_TIME));
    }
    jobs.push((Controller::Passive(C_NOMINAL), C_TIME));
    for f in fuzzy_variants {
        jobs.push((f, C_TIME));
    }
    let sweeps = par_map(&jobs, |&(l, c)| sweep(l, c, lag_s, quick));
    let get = |name: &str, c: f64| -> &Vec<Point> {
        let i = jobs.iter().position(|(l, cc)| l.name() == name && *cc == c).expect("job");
        &sweeps[i]
    };

    // The passive runs against the closed form: the steady-state method's own error.
    if lag_s == 0.0 {
        let (mut worst, mut at) = (0.0f64, (0.0, 0.0));
        for &c in &c_list {
            for p in get("passive C_max", c) {
                let r = plant.frequency_response(c, p.f);
                for reading in [Reading::Peak, Reading::Rms] {
                    let (acc, stroke) = p.read(reading);
                    let e = (acc / (r.sprung_accel_per_m * Y) - 1.0).abs().max((stroke / (r.lambda * Y) - 1.0).abs());
                    if e > worst {
                        (worst, at) = (e, (c, p.f));
                    }
                }
            }
        }
        println!(
            "passive sweeps against the closed-form response: worst amplitude error {:.2} % (C {}, {} Hz)\n",
            worst * 100.0,
            at.0,
            at.1
        );
    }

    let wb2 = plant.omega_b().powi(2);
    for (reading, what) in [(Reading::Peak, "peak"), (Reading::Rms, "sqrt(2) x time-RMS")] {
        println!("## Fig. 104 ({what} per frequency): RMS over 0-10 Hz of |x_b''| (m/s^2), of |x_b - x_w| (m)");
        println!("(eta = |x_b''| / (w_b^2 Y), lambda = |x_b - x_w| / Y: divide by {:.3} and {Y})\n", wb2 * Y);
        print!("| C_max (N s/m) |");
        for l in &laws {
            print!(" {} |", l.name());
        }
        println!();
        print!("|---|");
        for _ in &laws {
            print!("---|");
        }
        println!();
        for &c in &c_list {
            print!("| {c:.0} |");
            for l in &laws {
                let (a, x) = rms_pair(get(&l.name(), c), reading);
                print!(" {a:.2}, {x:.4} |");
            }
            println!();
        }
        println!();
    }
    let lrd_rows: Vec<String> = [0.02, LRD_DELTA, 0.1].iter().map(|d| format!("lrd {d} m")).collect();
    println!("LRD threshold at C_max {C_TIME:.0}:");
    for name in &lrd_rows {
        let (a, x) = rms_pair(get(name, C_TIME), Reading::Peak);
        println!("  {name}: RMS acc {a:.2} m/s^2, RMS stroke {x:.4} m (peak reading)");
    }
    let (a, x) = rms_pair(get(&Controller::Passive(C_NOMINAL).name(), C_TIME), Reading::Peak);
    println!("  passive {C_NOMINAL:.0}: RMS acc {a:.2} m/s^2, RMS stroke {x:.4} m (peak reading)\n");
    println!("Fuzzy rule tables at C_max {C_TIME:.0} (peak reading; time-RMS reading):");
    for f in [Controller::Fuzzy([true; 3])].iter().chain(&fuzzy_variants) {
        let (a, x) = rms_pair(get(&f.name(), C_TIME), Reading::Peak);
        let (ar, xr) = rms_pair(get(&f.name(), C_TIME), Reading::Rms);
        println!("  {}: RMS acc {a:.2} m/s^2, RMS stroke {x:.4} m; {ar:.2}, {xr:.4}", f.name());
    }
    println!();

    // Per-frequency detail at C_max = 12 000 (figs. 102-103).
    println!("## Peak |x_b''| (m/s^2) / peak stroke (m) / mean stroke (m) per frequency, C_max {C_TIME:.0}\n");
    print!("| f (Hz) |");
    for l in &laws {
        print!(" {} |", l.name());
    }
    println!();
    print!("|---|");
    for _ in &laws {
        print!("---|");
    }
    println!();
    let grid = get("passive C_max", C_TIME);
    for (k, f) in grid.iter().map(|p| p.f).enumerate() {
        if !quick && (k + 1) % 4 != 0 && k != 0 && k != 2 {
            continue; // every 1 Hz, plus 0.25 and 0.75 Hz
        }
        print!("| {f} |");
        for l in &laws {
            let p = get(&l.name(), C_TIME)[k].st;
            print!(" {:.2} / {:.4} / {:+.4} |", p.peak_acc, p.peak_stroke, p.mean_stroke());
        }
        println!();
    }
    println!();

    // Table 18, steady-state reading: reductions of the fig. 104 RMS at C_max = 12 000.
    let red = |base: f64, v: f64| 100.0 * (1.0 - v / base);
    for (reading, what) in [(Reading::Peak, "peak"), (Reading::Rms, "sqrt(2) x time-RMS")] {
        let (pa, px) = rms_pair(get("passive C_max", C_TIME), reading);
        let (na, nx) = rms_pair(get(&Controller::Passive(C_NOMINAL).name(), C_TIME), reading);
        println!("## Table 18, steady-state reading ({what}): reduction (%) of the 0-10 Hz RMS, C_max {C_TIME:.0}");
        println!("| law | acc vs passive {C_TIME:.0} | stroke vs passive {C_TIME:.0} | acc vs passive {C_NOMINAL:.0} | stroke vs passive {C_NOMINAL:.0} |");
        println!("|---|---|---|---|---|");
        for l in &laws[1..] {
            let (a, x) = rms_pair(get(&l.name(), C_TIME), reading);
            println!(
                "| {} | {:.1} | {:.1} | {:.1} | {:.1} |",
                l.name(),
                red(pa, a),
                red(px, x),
                red(na, a),
                red(nx, x)
            );
        }
        println!();
    }

    // Table 18, time-domain reading: a 20 s chirp 0.1 -> 10 Hz.
    let chirp =
        Excitation::LinearSweep { amplitude_m: Y, f_start_hz: 0.1, f_end_hz: 10.0, duration_s: 20.0, ramp_s: 0.5 };
    let mut td_jobs: Vec<Controller> = laws.to_vec();
    td_jobs.extend(fuzzy_variants);
    td_jobs.push(Controller::Passive(C_NOMINAL));
    let td = par_map(&td_jobs, |&l| simulate(&car(C_TIME, lag_s, chirp.clone()), l, C_TIME, 20.0, 0.0));
    let base = td[0];
    let nominal = td[td.len() - 1];
    println!("## Table 18, time-domain reading: 20 s chirp 0.1-10 Hz, Y {Y} m, C_min,max = 0, {C_TIME:.0}");
    println!("| law | peak acc (m/s^2) | RMS acc | peak stroke (m) | RMS stroke | reduction vs passive {C_TIME:.0}: peak acc, RMS acc, peak stroke, RMS stroke (%) | vs passive {C_NOMINAL:.0} (same order) |");
    println!("|---|---|---|---|---|---|---|");
    for (l, s) in td_jobs.iter().zip(&td) {
        let r = |b: &Stats| {
            format!(
                "{:.0}, {:.0}, {:.0}, {:.0}",
                red(b.peak_acc, s.peak_acc),
                red(b.rms_acc(), s.rms_acc()),
                red(b.peak_stroke, s.peak_stroke),
                red(b.rms_stroke(), s.rms_stroke())
            )
        };
        println!(
            "| {} | {:.1} | {:.2} | {:.4} | {:.4} | {} | {} |",
            l.name(),
            s.peak_acc,
            s.rms_acc(),
            s.peak_stroke,
            s.rms_stroke(),
            r(&base),
            r(&nominal)
        );
    }
}

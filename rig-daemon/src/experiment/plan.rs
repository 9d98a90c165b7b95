//! Experiment plans as written (TOML, docs/experiments.md) and their expansion into [`PlanSpec`] steps.
//!
//! A plan is a list of blocks. A `step` block is one step per (law, current) pair; a `sweep` block is a
//! stepped sine with one step per (frequency, law, current), the table running on phase-continuously
//! while the controller changes; a `current-steps` block alternates a low and a high current at
//! mid-stroke of a triangle wave (the response-time test). Expansion is pure: it needs no rig.

use std::path::Path;

use controllers::current_map::CurrentMapConfig;
use controllers::LawKind;
use serde::Deserialize;
use sim_hal::Excitation;

use super::spec::{PlanSpec, StepAnalysis, StepSpec};

/// Longest plan accepted, s (a week; beyond that it is a typo).
pub const MAX_PLAN_S: f64 = 7.0 * 86_400.0;
/// Most steps a plan may expand to.
pub const MAX_STEPS: usize = 100_000;

/// A plan file that cannot be used. The text names the file, the block and the field.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The file cannot be read.
    #[error("experiment plan {path}: {source}")]
    Read {
        /// The plan's path.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// TOML syntax or an unknown / mistyped key.
    #[error("experiment plan {path}: {message}")]
    Syntax {
        /// The plan's path.
        path: String,
        /// The parser's message (line, column, key).
        message: String,
    },
    /// A value out of range or a combination that cannot run.
    #[error("experiment plan {path}: {context}: {message}")]
    Invalid {
        /// The plan's path.
        path: String,
        /// Where: `block 2 ("sweep") i_max_a[1]`.
        context: String,
        /// What is wrong and what is allowed.
        message: String,
    },
}

/// One value or a list of them.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    fn to_vec(&self) -> Vec<T> {
        match self {
            OneOrMany::One(v) => vec![v.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

/// Frequencies: a list, or `"START:STOP:STEP"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum Freqs {
    List(Vec<f64>),
    Range(String),
}

/// Laws and current maps shared by the block kinds.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct Control {
    /// One law.
    law: Option<LawKind>,
    /// Several laws (one step each).
    laws: Option<Vec<LawKind>>,
    /// Linear current maps by their maximum current (one step each).
    i_max_a: Option<OneOrMany<f64>>,
    /// An explicit current map.
    current_map: Option<CurrentMapConfig>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
enum Block {
    Step {
        name: String,
        law: Option<LawKind>,
        laws: Option<Vec<LawKind>>,
        i_max_a: Option<OneOrMany<f64>>,
        current_map: Option<CurrentMapConfig>,
        excitation: Option<Excitation>,
        duration_s: f64,
        #[serde(default)]
        settle_s: f64,
        #[serde(default)]
        spectrum: bool,
    },
    Sweep {
        name: String,
        law: Option<LawKind>,
        laws: Option<Vec<LawKind>>,
        i_max_a: Option<OneOrMany<f64>>,
        current_map: Option<CurrentMapConfig>,
        amplitude_m: f64,
        freqs_hz: Freqs,
        settle_s: f64,
        measure_s: f64,
        #[serde(default = "default_ramp")]
        ramp_s: f64,
    },
    CurrentSteps {
        name: String,
        excitation: Excitation,
        low_a: f64,
        high_a: f64,
        repetitions: usize,
        #[serde(default = "default_settle_strokes")]
        settle_half_strokes: usize,
        #[serde(default = "default_hold_strokes")]
        hold_half_strokes: usize,
    },
}

fn default_ramp() -> f64 {
    1.0
}
fn default_settle_strokes() -> usize {
    4
}
fn default_hold_strokes() -> usize {
    1
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct PlanFile {
    name: String,
    #[serde(default)]
    description: String,
    natural_freq_hz: Option<f64>,
    #[serde(rename = "block")]
    blocks: Vec<Block>,
}

/// Read and expand the plan at `path`. `default_map` is the config's current map, used by blocks that
/// name none.
pub fn load(path: &Path, default_map: &CurrentMapConfig) -> Result<(PlanSpec, String), PlanError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| PlanError::Read { path: p.clone(), source })?;
    let spec = parse(&text, &p, default_map)?;
    Ok((spec, text))
}

/// Parse and expand plan text; `path` names it in errors.
pub fn parse(text: &str, path: &str, default_map: &CurrentMapConfig) -> Result<PlanSpec, PlanError> {
    let file: PlanFile =
        toml::from_str(text).map_err(|e| PlanError::Syntax { path: path.into(), message: e.to_string() })?;
    expand(&file, path, default_map)
}

struct Ctx<'a> {
    path: &'a str,
    block: String,
}

impl Ctx<'_> {
    fn err(&self, field: &str, message: impl Into<String>) -> PlanError {
        let context = if field.is_empty() { self.block.clone() } else { format!("{} {field}", self.block) };
        PlanError::Invalid { path: self.path.into(), context, message: message.into() }
    }
}

fn expand(file: &PlanFile, path: &str, default_map: &CurrentMapConfig) -> Result<PlanSpec, PlanError> {
    let top = Ctx { path, block: "plan".into() };
    if file.name.trim().is_empty() {
        return Err(top.err("name", "must not be empty"));
    }
    if let Some(f) = file.natural_freq_hz {
        if !(f.is_finite() && f > 0.0) {
            return Err(top.err("natural_freq_hz", format!("{f}: must be a positive frequency in Hz")));
        }
    }
    if file.blocks.is_empty() {
        return Err(top.err("block", "the plan has no [[block]]: add at least one"));
    }
    let mut steps: Vec<StepSpec> = Vec::new();
    let mut t = 0.0;
    // The excitation running when a block starts (for blocks that continue it).
    let mut running: Option<Excitation> = None;
    for (bi, block) in file.blocks.iter().enumerate() {
        let name = match block {
            Block::Step { name, .. } | Block::Sweep { name, .. } | Block::CurrentSteps { name, .. } => name,
        };
        let ctx = Ctx { path, block: format!("block {} (\"{name}\")", bi + 1) };
        let before = steps.len();
        match block {
            Block::Step { law, laws, i_max_a, current_map, excitation, duration_s, settle_s, spectrum, .. } => {
                let control = Control {
                    law: *law,
                    laws: laws.clone(),
                    i_max_a: i_max_a.clone(),
                    current_map: current_map.clone(),
                };
                let (laws, maps) = control_lists(&control, &ctx, default_map)?;
                positive(&ctx, "duration_s", *duration_s)?;
                if !(settle_s.is_finite() && *settle_s >= 0.0 && settle_s < duration_s) {
                    return Err(ctx.err("settle_s", format!("{settle_s}: must be >= 0 and below duration_s")));
                }
                let mut first = true;
                let effective = excitation.clone().or_else(|| running.clone()).unwrap_or(Excitation::None);
                if let Some(e) = excitation {
                    validate_excitation(&ctx, e)?;
                }
                for law in &laws {
                    for map in &maps {
                        let analysis = match &effective {
                            Excitation::Sine { amplitude_m, freq_hz } => {
                                StepAnalysis::Sine { freq_hz: *freq_hz, amplitude_m: *amplitude_m, spectrum: *spectrum }
                            }
                            _ => StepAnalysis::None,
                        };
                        steps.push(StepSpec {
                            index: steps.len(),
                            block: name.clone(),
                            label: format!("{name}: {}, {}", law_label(law), map_label(map)),
                            law: *law,
                            current_map: map.clone(),
                            excitation: if first { excitation.clone() } else { None },
                            start_s: t,
                            duration_s: *duration_s,
                            settle_s: *settle_s,
                            analysis,
                        });
                        first = false;
                        t += duration_s;
                    }
                }
                running = Some(effective);
            }
            Block::Sweep {
                law,
                laws,
                i_max_a,
                current_map,
                amplitude_m,
                freqs_hz,
                settle_s,
                measure_s,
                ramp_s,
                ..
            } => {
                let control = Control {
                    law: *law,
                    laws: laws.clone(),
                    i_max_a: i_max_a.clone(),
                    current_map: current_map.clone(),
                };
                let (laws, maps) = control_lists(&control, &ctx, default_map)?;
                positive(&ctx, "amplitude_m", *amplitude_m)?;
                positive(&ctx, "measure_s", *measure_s)?;
                if !(settle_s.is_finite() && *settle_s >= 0.0) {
                    return Err(ctx.err("settle_s", format!("{settle_s}: must be >= 0")));
                }
                if !(ramp_s.is_finite() && *ramp_s >= 0.0 && ramp_s <= settle_s) {
                    return Err(ctx.err(
                        "ramp_s",
                        format!(
                            "{ramp_s}: must be >= 0 and at most settle_s = {settle_s} (the fade-in is not measured)"
                        ),
                    ));
                }
                let freqs = freq_list(freqs_hz, &ctx)?;
                for (i, f) in freqs.iter().enumerate() {
                    if measure_s * f < 2.0 {
                        return Err(ctx.err(
                            &format!("freqs_hz[{i}]"),
                            format!("{f} Hz: measure_s = {measure_s} s covers under 2 periods; lengthen measure_s"),
                        ));
                    }
                }
                let n_cfg = laws.len() * maps.len();
                let slot = settle_s + measure_s;
                let exc = Excitation::SteppedSine {
                    amplitude_m: *amplitude_m,
                    freqs_hz: freqs.clone(),
                    dwell_s: slot * n_cfg as f64,
                    ramp_s: *ramp_s,
                };
                validate_excitation(&ctx, &exc)?;
                let starts: Vec<f64> = exc.step_starts_ns().iter().map(|&n| n as f64 * 1e-9).collect();
                let dwell = slot * n_cfg as f64;
                let block_t0 = t;
                for (fi, &f) in freqs.iter().enumerate() {
                    let f_start = starts[fi];
                    let f_end = starts.get(fi + 1).copied().unwrap_or(f_start + dwell);
                    let mut j = 0;
                    for law in &laws {
                        for map in &maps {
                            let s0 = f_start + j as f64 * slot;
                            let s1 = if j + 1 == n_cfg { f_end } else { s0 + slot };
                            steps.push(StepSpec {
                                index: steps.len(),
                                block: name.clone(),
                                label: format!("{name}: {}, {}, {f} Hz", law_label(law), map_label(map)),
                                law: *law,
                                current_map: map.clone(),
                                excitation: (fi == 0 && j == 0).then(|| exc.clone()),
                                start_s: block_t0 + s0,
                                duration_s: s1 - s0,
                                settle_s: *settle_s,
                                analysis: StepAnalysis::Sine { freq_hz: f, amplitude_m: *amplitude_m, spectrum: false },
                            });
                            j += 1;
                        }
                    }
                }
                t = block_t0 + starts.last().copied().unwrap_or(0.0) + dwell;
                running = Some(exc);
            }
            Block::CurrentSteps {
                excitation,
                low_a,
                high_a,
                repetitions,
                settle_half_strokes,
                hold_half_strokes,
                ..
            } => {
                let Excitation::Triangle { amplitude_m, velocity_mps, corner_s } = excitation else {
                    return Err(ctx.err(
                        "excitation",
                        "must be a triangle (kind = \"triangle\"): the force is measured at constant velocity",
                    ));
                };
                validate_excitation(&ctx, excitation)?;
                positive(&ctx, "high_a", *high_a)?;
                if !(low_a.is_finite() && *low_a >= 0.0 && low_a < high_a) {
                    return Err(ctx.err("low_a", format!("{low_a}: must be >= 0 and below high_a = {high_a}")));
                }
                if *repetitions == 0 || *repetitions > 10_000 {
                    return Err(ctx.err("repetitions", format!("{repetitions}: must be 1 to 10000")));
                }
                if *hold_half_strokes == 0 {
                    return Err(ctx.err("hold_half_strokes", "must be at least 1"));
                }
                // Mid-stroke (y = 0) recurs every half period of the triangle, starting at its t = 0.
                let half = 0.5 * (4.0 * amplitude_m / velocity_mps + corner_s);
                let map = CurrentMapConfig::Linear { i_max_a: *high_a };
                let low = LawKind::Passive { fraction: low_a / high_a };
                let high = LawKind::Passive { fraction: 1.0 };
                let settle = half * *settle_half_strokes as f64;
                let hold = half * *hold_half_strokes as f64;
                if settle > 0.0 {
                    steps.push(StepSpec {
                        index: steps.len(),
                        block: name.clone(),
                        label: format!("{name}: settle at {low_a} A"),
                        law: low,
                        current_map: map.clone(),
                        excitation: Some(excitation.clone()),
                        start_s: t,
                        duration_s: settle,
                        settle_s: 0.0,
                        analysis: StepAnalysis::None,
                    });
                    t += settle;
                }
                for r in 0..*repetitions {
                    for (law, from, to) in [(high, *low_a, *high_a), (low, *high_a, *low_a)] {
                        let first = steps.len() == before;
                        steps.push(StepSpec {
                            index: steps.len(),
                            block: name.clone(),
                            label: format!("{name}: {from} -> {to} A, repetition {}", r + 1),
                            law,
                            current_map: map.clone(),
                            excitation: first.then(|| excitation.clone()),
                            start_s: t,
                            duration_s: hold,
                            settle_s: 0.0,
                            analysis: StepAnalysis::CurrentStep { from_a: from, to_a: to },
                        });
                        t += hold;
                    }
                }
                running = Some(excitation.clone());
            }
        }
        if steps.len() > MAX_STEPS {
            return Err(ctx.err("", format!("the plan expands to more than {MAX_STEPS} steps")));
        }
        if t > MAX_PLAN_S {
            return Err(ctx.err("", format!("the plan runs {t:.0} s, more than the {MAX_PLAN_S:.0} s allowed")));
        }
    }
    Ok(PlanSpec {
        name: file.name.clone(),
        description: file.description.clone(),
        natural_freq_hz: file.natural_freq_hz,
        steps,
    })
}

fn positive(ctx: &Ctx, field: &str, v: f64) -> Result<(), PlanError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ctx.err(field, format!("{v}: must be a positive finite number")))
    }
}

/// Excitations are checked against the fastest control rate the daemon supports (10 kHz); the
/// runner checks them again against the configured one.
fn validate_excitation(ctx: &Ctx, e: &Excitation) -> Result<(), PlanError> {
    e.validate(100_000).map_err(|err| ctx.err("", err.to_string()))
}

fn control_lists(
    c: &Control,
    ctx: &Ctx,
    default_map: &CurrentMapConfig,
) -> Result<(Vec<LawKind>, Vec<CurrentMapConfig>), PlanError> {
    let laws = match (&c.law, &c.laws) {
        (Some(_), Some(_)) => return Err(ctx.err("law", "give either law or laws, not both")),
        (Some(l), None) => vec![*l],
        (None, Some(ls)) if !ls.is_empty() => ls.clone(),
        _ => return Err(ctx.err("laws", "missing: give law = { law = \"...\" } or laws = [ ... ]")),
    };
    for (i, l) in laws.iter().enumerate() {
        l.validate().map_err(|e| ctx.err(&format!("laws[{i}]"), e.to_string()))?;
    }
    let maps = match (&c.i_max_a, &c.current_map) {
        (Some(_), Some(_)) => return Err(ctx.err("i_max_a", "give either i_max_a or current_map, not both")),
        (Some(list), None) => {
            let v = list.to_vec();
            if v.is_empty() {
                return Err(ctx.err("i_max_a", "the list is empty"));
            }
            v.iter()
                .enumerate()
                .map(|(i, &a)| {
                    if a.is_finite() && a > 0.0 {
                        Ok(CurrentMapConfig::Linear { i_max_a: a })
                    } else {
                        Err(ctx.err(&format!("i_max_a[{i}]"), format!("{a}: must be a positive current in A")))
                    }
                })
                .collect::<Result<_, _>>()?
        }
        (None, Some(m)) => vec![m.clone()],
        (None, None) => vec![default_map.clone()],
    };
    for (i, m) in maps.iter().enumerate() {
        controllers::current_map::CurrentMap::new(m)
            .map_err(|e| ctx.err(&format!("current_map[{i}]"), e.to_string()))?;
    }
    Ok((laws, maps))
}

fn freq_list(f: &Freqs, ctx: &Ctx) -> Result<Vec<f64>, PlanError> {
    let v = match f {
        Freqs::List(v) => v.clone(),
        Freqs::Range(s) => crate::cli::parse_points(s, "freqs_hz").map_err(|e| ctx.err("freqs_hz", e.to_string()))?,
    };
    if v.is_empty() {
        return Err(ctx.err("freqs_hz", "no frequencies"));
    }
    Ok(v)
}

/// `rakheja-sankar beta 0`, `nrs beta 0 gamma 0.8`, `passive 1`.
pub fn law_label(l: &LawKind) -> String {
    let params: Vec<String> = l.param_names().iter().filter_map(|p| l.param(p).map(|v| format!("{p} {v}"))).collect();
    if params.is_empty() {
        l.name().to_string()
    } else {
        format!("{} {}", l.name(), params.join(" "))
    }
}

fn map_label(m: &CurrentMapConfig) -> String {
    match m {
        CurrentMapConfig::Linear { i_max_a } => format!("{i_max_a} A"),
        CurrentMapConfig::Calibrated { .. } => "calibrated map".into(),
        CurrentMapConfig::DamperMap { c_max_nspm, .. } => format!("damper map, C_max {c_max_nspm} N s/m"),
    }
}

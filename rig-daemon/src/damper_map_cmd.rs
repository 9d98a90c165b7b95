//! `rig damper-map`: learn a damper map (thesis 2.3) offline and write it as JSON for
//! `[cycle.current_map] kind = "damper-map"` (docs/damper-maps.md). Two data sets:
//!
//! - `--config`: the simulated damper the config describes: its steady force
//!   ([`sim_hal::DamperConfig::steady_force`]) on a grid of signed velocities (denser near 0, where an
//!   MR damper's friction term turns) and currents 0 .. I_max, checked on held-out points between the
//!   grid's.
//! - `--from-log`: a characterisation run's log (plans/damper-map.toml: triangle strokes at constant
//!   speeds, constant currents): the logged force averaged per (held current, speed), the speed being
//!   the estimator's relative velocity within `--tolerance` of one of `--velocities`, either sign.

use std::path::PathBuf;

use anyhow::{bail, Context};
use controllers::damper_map::TrainConfig;
use controllers::{DamperMap, DamperMapConfig, DamperMapKind, ForceGrid};

use crate::config::DaemonConfig;

/// `rig damper-map` options.
#[derive(Debug, clap::Args)]
pub struct DamperMapArgs {
    /// Daemon config whose `[sim]` damper is characterised (the plant sets the ideal damper's scale).
    #[arg(long, required_unless_present = "from_log", conflicts_with = "from_log")]
    pub config: Option<PathBuf>,
    /// Learn from a characterisation run's log instead (plans/damper-map.toml; needs the force signal).
    #[arg(long, requires = "velocities_mps")]
    pub from_log: Option<PathBuf>,
    /// With --from-log: the stroke speeds of the run, m/s, comma-separated (the map's velocity grid is
    /// them with both signs, and 0).
    #[arg(long = "velocities-mps", value_delimiter = ',')]
    pub velocities_mps: Vec<f64>,
    /// With --from-log: a sample counts for a speed V when its relative velocity is within this share
    /// of V of +V or -V.
    #[arg(long, default_value_t = 0.2)]
    pub tolerance: f64,
    /// With --from-log: seconds skipped after each experiment step starts (current lag, the stroke's
    /// start).
    #[arg(long, default_value_t = 1.0)]
    pub skip_s: f64,
    /// Map kind: table (the default: more accurate and faster, docs/damper-maps.md) or mlp (the thesis's
    /// 2-40-1 networks, trained by Levenberg-Marquardt; takes a few seconds).
    #[arg(long, default_value = "table")]
    pub kind: String,
    /// Largest |relative velocity| of the data set, m/s.
    #[arg(long, default_value_t = 0.5)]
    pub v_max: f64,
    /// Velocities per sign (the grid has 2 N + 1). 60 keeps the table's inverse within 0.5 % of I_max
    /// on the default MR damper (30: 2 %; the friction term's turn near 0 needs the density).
    #[arg(long, default_value_t = 60)]
    pub velocities: usize,
    /// Currents from 0 to I_max.
    #[arg(long, default_value_t = 9)]
    pub currents: usize,
    /// Write the map here (JSON).
    #[arg(long)]
    pub out: PathBuf,
}

/// Errors of a map against its model on held-out points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldOut {
    /// Forward force error RMS and max, N.
    pub force_rms_n: f64,
    /// See `force_rms_n`.
    pub force_max_n: f64,
    /// Inverse current error RMS and max, A, where |v| >= 5 mm/s (below it the force hardly depends
    /// on the current, and no map can tell currents apart).
    pub current_rms_a: f64,
    /// See `current_rms_a`.
    pub current_max_a: f64,
    /// Points compared (forward, inverse).
    pub points: (usize, usize),
}

/// The grid's velocities: `n` per sign, cubic in the index so that they are dense near 0.
fn velocities(v_max: f64, n: usize) -> Vec<f64> {
    let n = n as i64;
    (-n..=n).map(|k| v_max * (k as f64 / n as f64).powi(3)).collect()
}

/// The data set: the model's steady forces on the grid.
pub fn data_set(cfg: &DaemonConfig, v_max: f64, nv: usize, ni: usize) -> anyhow::Result<ForceGrid> {
    if !(v_max.is_finite() && v_max > 0.0) {
        bail!("--v-max {v_max}: must be a velocity > 0 m/s");
    }
    if nv < 2 || ni < 2 {
        bail!("--velocities {nv} / --currents {ni}: need at least 2 of each");
    }
    let d = &cfg.sim.damper;
    let i_max = d.i_max();
    let currents_a: Vec<f64> = (0..ni).map(|k| i_max * k as f64 / (ni - 1) as f64).collect();
    let velocities_mps = velocities(v_max, nv);
    let cc = cfg.sim.damping_coeff(1.0);
    let mut forces_n = Vec::with_capacity(ni);
    for &i in &currents_a {
        let row: Option<Vec<f64>> = velocities_mps.iter().map(|&v| d.steady_force(v, i, cc)).collect();
        let Some(row) = row else {
            bail!(
                "sim.damper.model = \"{}\" has no algebraic steady force to tabulate: use the ideal or mr model, or map the real damper from a characterisation experiment",
                d.model_name()
            );
        };
        forces_n.push(row);
    }
    Ok(ForceGrid { currents_a, velocities_mps, forces_n })
}

/// `map` against the model on points between the grid's.
pub fn held_out(cfg: &DaemonConfig, grid: &ForceGrid, map: &DamperMap) -> HeldOut {
    let (d, cc) = (&cfg.sim.damper, cfg.sim.damping_coeff(1.0));
    let mid = |xs: &[f64]| -> Vec<f64> { xs.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect() };
    let (vs, is) = (mid(&grid.velocities_mps), mid(&grid.currents_a));
    let (mut f2, mut fmax, mut i2, mut imax, mut nf, mut ni) = (0.0, 0.0f64, 0.0, 0.0f64, 0usize, 0usize);
    for &v in &vs {
        for &i in &is {
            let Some(f) = d.steady_force(v, i, cc) else { continue };
            let e = map.force(v, i) - f;
            (f2, fmax, nf) = (f2 + e * e, fmax.max(e.abs()), nf + 1);
            if v.abs() >= 5e-3 {
                let e = map.current(v, f).current_a - i;
                (i2, imax, ni) = (i2 + e * e, imax.max(e.abs()), ni + 1);
            }
        }
    }
    HeldOut {
        force_rms_n: (f2 / nf.max(1) as f64).sqrt(),
        force_max_n: fmax,
        current_rms_a: (i2 / ni.max(1) as f64).sqrt(),
        current_max_a: imax,
        points: (nf, ni),
    }
}

/// What a characterisation log gave: the grid and, per cell, how many samples and their spread.
#[derive(Debug, Clone, PartialEq)]
pub struct LogDataSet {
    /// Mean force per (current, signed velocity); the 0 m/s column is 0 N.
    pub grid: ForceGrid,
    /// Fewest samples in a cell.
    pub min_samples: usize,
    /// RMS over the cells of the samples' standard deviation in the cell, N (the data's noise).
    pub noise_rms_n: f64,
}

/// The data set of a characterisation log (see the module docs).
pub fn data_set_from_log(
    path: &std::path::Path,
    speeds: &[f64],
    tolerance: f64,
    skip_s: f64,
) -> anyhow::Result<LogDataSet> {
    let shown = path.display();
    if speeds.is_empty() || speeds.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        bail!("--velocities-mps {speeds:?}: give the run's stroke speeds, each > 0 m/s");
    }
    if !(tolerance > 0.0 && tolerance < 0.5) {
        bail!("--tolerance {tolerance}: must be in (0, 0.5) so that neighbouring speeds do not share samples");
    }
    let mut sorted: Vec<f64> = speeds.to_vec();
    sorted.sort_by(f64::total_cmp);
    if sorted.windows(2).any(|w| w[1] * (1.0 - tolerance) <= w[0] * (1.0 + tolerance)) {
        bail!("--velocities-mps {speeds:?}: speeds closer than the tolerance {tolerance} would share samples");
    }
    let log = crate::log::read_states(path).map_err(|e| anyhow::anyhow!("{shown}: {e}"))?;
    let period_ns = log.config.as_ref().map_or(0, |c| c.period_ns);
    if period_ns == 0 {
        bail!("{shown}: no config metadata with the control period: not a rig log");
    }
    let skip = (skip_s.max(0.0) * 1e9 / period_ns as f64).round() as u64;
    let starts: Vec<u64> =
        log.steps.iter().filter(|s| s.phase == crate::log::StepPhase::Start).map(|s| s.cycle).collect();
    if starts.is_empty() {
        bail!("{shown}: no experiment steps: run a characterisation plan (plans/damper-map.toml) to log one");
    }
    // (current bits, speed index, sign) -> (n, sum, sum of squares)
    let mut cells: std::collections::BTreeMap<(u64, usize, bool), (usize, f64, f64)> = Default::default();
    let mut with_force = 0usize;
    for r in &log.records {
        // Steps start in cycle order: the last start at or before this cycle.
        let since = starts.partition_point(|&c| c <= r.cycle).checked_sub(1).map(|k| r.cycle - starts[k]);
        let usable = r.status[3] == hal::SignalStatus::Fresh && r.fail_safe.is_none() && r.states.valid;
        with_force += (r.status[3] == hal::SignalStatus::Fresh) as usize;
        if !usable || since.is_none_or(|d| d < skip) {
            continue;
        }
        let v = r.states.v_rel;
        let Some(k) = sorted.iter().position(|&s| (v.abs() - s).abs() <= tolerance * s) else { continue };
        let e = cells.entry((r.current_a.to_bits(), k, v > 0.0)).or_default();
        *e = (e.0 + 1, e.1 + r.force, e.2 + r.force * r.force);
    }
    if with_force == 0 {
        bail!("{shown}: the force signal is never fresh: a damper map needs a load cell (sim.sensors.load_cell, or a force channel)");
    }
    let mut currents: Vec<f64> = cells.keys().map(|k| f64::from_bits(k.0)).collect();
    currents.sort_by(f64::total_cmp);
    currents.dedup();
    if currents.len() < 2 {
        bail!("{shown}: samples at {} current(s) only: a map needs at least two held currents", currents.len());
    }
    let mut velocities_mps: Vec<f64> = sorted.iter().rev().map(|v| -v).collect();
    velocities_mps.push(0.0);
    velocities_mps.extend(&sorted);
    let (mut min_samples, mut var_sum, mut n_cells) = (usize::MAX, 0.0, 0usize);
    let mut forces_n = Vec::with_capacity(currents.len());
    for &i in &currents {
        let mut row = Vec::with_capacity(velocities_mps.len());
        for &v in &velocities_mps {
            if v == 0.0 {
                row.push(0.0);
                continue;
            }
            let k = sorted.iter().position(|&s| s == v.abs()).unwrap_or(0);
            let Some(&(n, sum, sq)) = cells.get(&(i.to_bits(), k, v > 0.0)).filter(|c| c.0 >= 10) else {
                bail!(
                    "{shown}: too few samples (< 10) at {i} A and {v} m/s: the run must stroke the damper at that speed, in that direction, with that current held (or widen --tolerance, shorten --skip-s)"
                );
            };
            let mean = sum / n as f64;
            min_samples = min_samples.min(n);
            var_sum += (sq / n as f64 - mean * mean).max(0.0);
            n_cells += 1;
            row.push(mean);
        }
        forces_n.push(row);
    }
    let grid = ForceGrid { currents_a: currents, velocities_mps, forces_n };
    grid.validate().map_err(|e| {
        anyhow::anyhow!(
            "{shown}: the measured forces do not make a map: {e} (noisy or too few samples: longer steps, more speeds apart, or a smaller current step)"
        )
    })?;
    Ok(LogDataSet { grid, min_samples, noise_rms_n: (var_sum / n_cells.max(1) as f64).sqrt() })
}

/// `rig damper-map`.
pub fn run(a: &DamperMapArgs) -> anyhow::Result<()> {
    let kind = match a.kind.as_str() {
        "table" => DamperMapKind::Table,
        "mlp" => DamperMapKind::Mlp,
        other => bail!("--kind {other:?}: must be table or mlp"),
    };
    if let Some(log) = &a.from_log {
        return run_from_log(a, kind, log);
    }
    let Some(config) = &a.config else { bail!("give --config CONFIG (its sim damper) or --from-log LOG") };
    let cfg = DaemonConfig::load(config)?;
    cfg.sim.damper.validate().map_err(|e| anyhow::anyhow!("{}: sim.{e}", config.display()))?;
    let grid = data_set(&cfg, a.v_max, a.velocities, a.currents)?;
    let (_, map, fit_s) = fit_and_write(kind, &grid, &a.out)?;
    let h = held_out(&cfg, &grid, &map);
    let i_max = cfg.sim.damper.i_max();
    println!(
        "damper map ({}) of the {} damper: {} currents 0 .. {i_max} A x {} velocities -{v} .. {v} m/s, fitted in {fit_s:.2} s",
        a.kind,
        cfg.sim.damper.model_name(),
        grid.currents_a.len(),
        grid.velocities_mps.len(),
        v = a.v_max
    );
    println!(
        "held out ({} / {} points between the grid's): force RMS {:.4} N, max {:.4} N; current (|v| >= 5 mm/s) RMS {:.2} mA, max {:.2} mA",
        h.points.0,
        h.points.1,
        h.force_rms_n,
        h.force_max_n,
        h.current_rms_a * 1e3,
        h.current_max_a * 1e3
    );
    usage(&map, 0.1f64.min(a.v_max), i_max, &a.out);
    Ok(())
}

/// Fit the map of `kind` to `grid` and write it to `out`: (config, map, seconds fitting).
fn fit_and_write(
    kind: DamperMapKind,
    grid: &ForceGrid,
    out: &std::path::Path,
) -> anyhow::Result<(DamperMapConfig, DamperMap, f64)> {
    let started = std::time::Instant::now();
    let map_cfg = DamperMapConfig::fit(kind, grid, &TrainConfig::default())
        .map_err(|e| anyhow::anyhow!("fitting the map: {e}"))?;
    let fit_s = started.elapsed().as_secs_f64();
    let map = DamperMap::new(&map_cfg).map_err(|e| anyhow::anyhow!("the fitted map: {e}"))?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(&map_cfg)?;
    std::fs::write(out, text + "\n").with_context(|| format!("writing {}", out.display()))?;
    Ok((map_cfg, map, fit_s))
}

/// `rig damper-map --from-log`.
fn run_from_log(a: &DamperMapArgs, kind: DamperMapKind, log: &std::path::Path) -> anyhow::Result<()> {
    let d = data_set_from_log(log, &a.velocities_mps, a.tolerance, a.skip_s)?;
    let (_, map, fit_s) = fit_and_write(kind, &d.grid, &a.out)?;
    let g = &d.grid;
    let i_max = g.currents_a[g.currents_a.len() - 1];
    println!(
        "damper map ({}) from {}: {} currents {} .. {i_max} A x {} velocities, at least {} samples a cell, \
         within-cell spread RMS {:.3} N; fitted in {fit_s:.2} s",
        a.kind,
        log.display(),
        g.currents_a.len(),
        g.currents_a[0],
        g.velocities_mps.len(),
        d.min_samples,
        d.noise_rms_n
    );
    println!("measured mean force (N), currents down, velocities (m/s) across:");
    print!("{:>8}", "A \\ m/s");
    for v in &g.velocities_mps {
        print!(" {v:>8}");
    }
    println!();
    for (i, row) in g.currents_a.iter().zip(&g.forces_n) {
        print!("{i:>8}");
        for f in row {
            print!(" {f:>8.3}");
        }
        println!();
    }
    let v_ref = *g.velocities_mps.last().unwrap_or(&0.1);
    usage(&map, v_ref, i_max, &a.out);
    Ok(())
}

/// The closing lines: the damping range and how to use the file.
fn usage(map: &DamperMap, v_ref: f64, i_max: f64, out: &std::path::Path) {
    println!(
        "at {v_ref} m/s it gives {:.1} .. {:.1} N s/m (F / v at the lowest current and at {i_max} A)",
        map.force(v_ref, 0.0) / v_ref,
        map.force(v_ref, i_max) / v_ref
    );
    println!("written to {}; use it with", out.display());
    println!(
        "  [cycle.current_map]\n  kind = \"damper-map\"\n  c_max_nspm = ...   # the damping coefficient at fraction 1\n  file = \"{}\"",
        out.display()
    );
}

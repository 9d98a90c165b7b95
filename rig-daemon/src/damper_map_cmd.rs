//! `rig damper-map`: learn a damper map (thesis 2.3) offline from the simulated damper a config
//! describes, check it on held-out points, and write it as JSON for `[cycle.current_map] kind =
//! "damper-map"` (docs/damper-maps.md).
//!
//! The data set is the model's steady force ([`sim_hal::DamperConfig::steady_force`]) on a grid of
//! signed velocities (denser near 0, where an MR damper's friction term turns) and currents 0 ..
//! I_max. The held-out points lie between the grid's, in both directions.

use std::path::PathBuf;

use anyhow::{bail, Context};
use controllers::damper_map::TrainConfig;
use controllers::{DamperMap, DamperMapConfig, DamperMapKind, ForceGrid};

use crate::config::DaemonConfig;

/// `rig damper-map` options.
#[derive(Debug, clap::Args)]
pub struct DamperMapArgs {
    /// Daemon config whose `[sim]` damper is characterised (the plant sets the ideal damper's scale).
    #[arg(long)]
    pub config: PathBuf,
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

/// `c_crit` = 2 m w_n of the configured plant, N s/m (the ideal damper's zeta refers to it).
fn c_crit(cfg: &DaemonConfig) -> f64 {
    match cfg.sim.model {
        sim_hal::SimModel::Bed => 2.0 * (cfg.sim.plant.stiffness_n_per_m * cfg.sim.plant.mass_kg).sqrt(),
        sim_hal::SimModel::QuarterCar => cfg.sim.quarter_car.damping_coeff(1.0),
    }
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
    let cc = c_crit(cfg);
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
    let (d, cc) = (&cfg.sim.damper, c_crit(cfg));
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

/// `rig damper-map`.
pub fn run(a: &DamperMapArgs) -> anyhow::Result<()> {
    let kind = match a.kind.as_str() {
        "table" => DamperMapKind::Table,
        "mlp" => DamperMapKind::Mlp,
        other => bail!("--kind {other:?}: must be table or mlp"),
    };
    let cfg = DaemonConfig::load(&a.config)?;
    cfg.sim.damper.validate().map_err(|e| anyhow::anyhow!("{}: sim.{e}", a.config.display()))?;
    let grid = data_set(&cfg, a.v_max, a.velocities, a.currents)?;
    let started = std::time::Instant::now();
    let map_cfg = DamperMapConfig::fit(kind, &grid, &TrainConfig::default())
        .map_err(|e| anyhow::anyhow!("fitting the map: {e}"))?;
    let fit_s = started.elapsed().as_secs_f64();
    let map = DamperMap::new(&map_cfg).map_err(|e| anyhow::anyhow!("the fitted map: {e}"))?;
    let h = held_out(&cfg, &grid, &map);
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(&map_cfg)?;
    std::fs::write(&a.out, text + "\n").with_context(|| format!("writing {}", a.out.display()))?;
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
    let v_ref = 0.1f64.min(a.v_max);
    println!(
        "at {v_ref} m/s it gives {:.1} .. {:.1} N s/m (F / v at 0 A and at I_max)",
        map.force(v_ref, 0.0) / v_ref,
        map.force(v_ref, i_max) / v_ref
    );
    println!("written to {}; use it with", a.out.display());
    println!(
        "  [cycle.current_map]\n  kind = \"damper-map\"\n  c_max_nspm = ...   # the damping coefficient at fraction 1\n  file = \"{}\"",
        a.out.display()
    );
    Ok(())
}

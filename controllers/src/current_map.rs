//! From a law's damping fraction to a damper current.
//!
//! - [`CurrentMapConfig::Linear`]: `I = fraction * i_max`, what the thesis's tests did with Gamma.
//! - [`CurrentMapConfig::Calibrated`]: a measured force-velocity-current table. For a demanded fraction
//!   the desired force is `fraction * F(|v|, I_max)` (the fraction of the most the damper can give at this
//!   velocity), and the current is found by inverting `F(|v|, .)`: bilinear interpolation of the table in
//!   velocity, then the monotone piecewise-linear inverse in current. Below the smallest positive table
//!   velocity the map uses that velocity (a stalled damper has no force to scale, but the current should
//!   still follow the demand); above the largest it holds the last column (no extrapolation).
//! - [`CurrentMapConfig::DamperMap`]: thesis 6.2's way (the "neuro" half of its neuro-fuzzy law): the
//!   fraction demands a damping coefficient `fraction * c_max_nspm`, the desired force is that times the
//!   relative velocity, and the current is a [`DamperMap`]'s inverse at that velocity (signed: an
//!   asymmetric damper is mapped as measured). Where the damper cannot give so little force (an MR
//!   damper's yield force at 0 A, near zero velocity) the lowest current; so much, the highest.
//!
//! `current` never allocates and never panics; the table is copied and checked once, in `new`.

use serde::{Deserialize, Serialize};

use crate::damper_map::{DamperMap, DamperMapConfig};
use crate::error::{check_positive, check_range};
use crate::ParamError;

/// A measured damper map: `forces_n[i][j]` is the force at `currents_a[i]` and `velocities_mps[j]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DamperTable {
    /// Currents, A: at least 2, finite, >= 0, strictly increasing.
    pub currents_a: Vec<f64>,
    /// Velocity magnitudes, m/s: at least 2, finite, >= 0, strictly increasing (so all but the first > 0).
    pub velocities_mps: Vec<f64>,
    /// Forces, N, `[current][velocity]`: finite; at every velocity increasing with current (strictly
    /// where the velocity is > 0, so that the inverse is unique).
    pub forces_n: Vec<Vec<f64>>,
}

/// How fractions become currents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum CurrentMapConfig {
    /// `I = fraction * i_max_a`.
    Linear {
        /// Current at fraction 1, A (finite, in (0, 1000]).
        i_max_a: f64,
    },
    /// Invert a measured force map.
    Calibrated {
        /// The map.
        table: DamperTable,
    },
    /// A damping coefficient `fraction * c_max_nspm` through a damper map's inverse.
    DamperMap {
        /// The damping coefficient at fraction 1, N s/m (finite, > 0). With the fuzzy law, its
        /// `c_max_nspm`.
        c_max_nspm: f64,
        /// A map file (JSON, a [`DamperMapConfig`] as `rig damper-map` writes it), relative to the working
        /// directory as every path in a config. The daemon reads it when it loads the config and puts it in `map`, so that a log's
        /// config holds the map itself; a config with `file` still unread cannot build a map.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        file: Option<String>,
        /// The map itself (`kind = "table"` with its grid, or `"mlp"` with both networks).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        map: Option<Box<DamperMapConfig>>,
    },
}

impl Default for CurrentMapConfig {
    /// Linear to 0.4 A, the largest maximum current of the thesis's tests on this damper.
    fn default() -> Self {
        CurrentMapConfig::Linear { i_max_a: 0.4 }
    }
}

impl DamperTable {
    /// Check the table; errors name the offending row/column as `current_map.table.forces_n[i][j]`.
    pub fn validate(&self) -> Result<(), ParamError> {
        const P: &str = "current_map.table";
        axis(&format!("{P}.currents_a"), &self.currents_a)?;
        axis(&format!("{P}.velocities_mps"), &self.velocities_mps)?;
        if self.forces_n.len() != self.currents_a.len() {
            return Err(ParamError::new(
                format!("{P}.forces_n"),
                format!("{} rows", self.forces_n.len()),
                format!("must have one row per current ({} rows)", self.currents_a.len()),
            ));
        }
        for (i, row) in self.forces_n.iter().enumerate() {
            if row.len() != self.velocities_mps.len() {
                return Err(ParamError::new(
                    format!("{P}.forces_n[{i}]"),
                    format!("{} columns", row.len()),
                    format!("must have one column per velocity ({} columns)", self.velocities_mps.len()),
                ));
            }
            for (j, &f) in row.iter().enumerate() {
                if !f.is_finite() {
                    return Err(ParamError::new(format!("{P}.forces_n[{i}][{j}]"), f, "must be finite"));
                }
                if i > 0 {
                    let below = self.forces_n[i - 1][j];
                    let v = self.velocities_mps[j];
                    let bad = if v > 0.0 { f <= below } else { f < below };
                    if bad {
                        return Err(ParamError::new(
                            format!("{P}.forces_n[{i}][{j}]"),
                            f,
                            format!(
                                "must {} forces_n[{}][{j}] = {below}: force must increase with current (at {v} m/s, {} A vs {} A)",
                                if v > 0.0 { "exceed" } else { "be at least" },
                                i - 1,
                                self.currents_a[i],
                                self.currents_a[i - 1]
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// An axis: at least 2 values, finite, >= 0, strictly increasing.
fn axis(name: &str, xs: &[f64]) -> Result<(), ParamError> {
    if xs.len() < 2 {
        return Err(ParamError::new(name, format!("{} values", xs.len()), "needs at least 2 values"));
    }
    for (i, &x) in xs.iter().enumerate() {
        check_range(&format!("{name}[{i}]"), x, 0.0, 1e6)?;
        if i > 0 && x <= xs[i - 1] {
            return Err(ParamError::new(
                format!("{name}[{i}]"),
                x,
                format!("must be greater than {name}[{}] = {} (strictly increasing)", i - 1, xs[i - 1]),
            ));
        }
    }
    Ok(())
}

impl CurrentMapConfig {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), ParamError> {
        match self {
            CurrentMapConfig::Linear { i_max_a } => {
                check_positive("current_map.i_max_a", *i_max_a)?;
                check_range("current_map.i_max_a", *i_max_a, 0.0, 1000.0)?;
                Ok(())
            }
            CurrentMapConfig::Calibrated { table } => table.validate(),
            CurrentMapConfig::DamperMap { c_max_nspm, file, map } => {
                check_positive("current_map.c_max_nspm", *c_max_nspm)?;
                match (file, map) {
                    (Some(f), Some(_)) => Err(ParamError::new(
                        "current_map.file",
                        f,
                        "is given beside current_map.map: give the map inline or by file, not both",
                    )),
                    (Some(f), None) => Err(ParamError::new(
                        "current_map.file",
                        f,
                        "has not been read: load the config with `rig` (which reads the file), or give current_map.map inline",
                    )),
                    (None, None) => Err(ParamError::new(
                        "current_map.map",
                        "missing",
                        "give current_map.file = \"MAP.json\" (written by `rig damper-map`) or the map inline",
                    )),
                    (None, Some(m)) => DamperMap::new(m).map(drop),
                }
            }
        }
    }
}

#[derive(Debug, Clone)]
enum Map {
    Linear { i_max: f64 },
    Calibrated { table: DamperTable, v_floor: f64 },
    Damper { map: Box<DamperMap>, c_max: f64 },
}

/// The map: fraction (and relative velocity) to current.
#[derive(Debug, Clone)]
pub struct CurrentMap {
    map: Map,
}

/// Index `j` and weight `t` with `x` between `xs[j]` and `xs[j + 1]` (clamped to the axis).
fn locate(xs: &[f64], x: f64) -> (usize, f64) {
    let last = xs.len() - 1;
    if x <= xs[0] {
        return (0, 0.0);
    }
    if x >= xs[last] {
        return (last - 1, 1.0);
    }
    // First index with xs[k] > x, minus one: xs[j] <= x < xs[j + 1].
    let j = xs.partition_point(|&v| v <= x) - 1;
    (j, (x - xs[j]) / (xs[j + 1] - xs[j]))
}

impl CurrentMap {
    /// A map for `cfg` (validated; the table is copied).
    pub fn new(cfg: &CurrentMapConfig) -> Result<Self, ParamError> {
        cfg.validate()?;
        let map = match cfg {
            CurrentMapConfig::Linear { i_max_a } => Map::Linear { i_max: *i_max_a },
            CurrentMapConfig::Calibrated { table } => {
                let v_floor = table.velocities_mps.iter().copied().find(|&v| v > 0.0).unwrap_or(f64::MIN_POSITIVE);
                Map::Calibrated { table: table.clone(), v_floor }
            }
            CurrentMapConfig::DamperMap { c_max_nspm, map, .. } => {
                // validate() refused a missing map; this only keeps `new` total.
                let m = map.as_ref().ok_or_else(|| ParamError::new("current_map.map", "missing", "give the map"))?;
                Map::Damper { map: Box::new(DamperMap::new(m)?), c_max: *c_max_nspm }
            }
        };
        Ok(Self { map })
    }

    /// The current at fraction 1 (for the calibrated map, the table's largest current), A.
    pub fn i_max(&self) -> f64 {
        match &self.map {
            Map::Linear { i_max } => *i_max,
            Map::Calibrated { table, .. } => table.currents_a[table.currents_a.len() - 1],
            Map::Damper { map, .. } => map.current_range().1,
        }
    }

    /// The current for damping `fraction` (clamped to [0, 1]; NaN counts as 0) at relative velocity
    /// `v_rel` (m/s; NaN counts as 0: for the calibrated table the velocity floor; its sign matters to
    /// the damper map only).
    pub fn current(&self, fraction: f64, v_rel: f64) -> f64 {
        let fraction = if fraction.is_nan() { 0.0 } else { fraction.clamp(0.0, 1.0) };
        match &self.map {
            Map::Linear { i_max } => fraction * i_max,
            Map::Damper { map, c_max } => {
                let v = if v_rel.is_nan() { 0.0 } else { v_rel };
                map.current(v, fraction * c_max * v).current_a
            }
            Map::Calibrated { table, v_floor } => {
                let (j, t) = Self::column(table, *v_floor, v_rel);
                let force = |i: usize| {
                    let row = &table.forces_n[i];
                    row[j] + t * (row[j + 1] - row[j])
                };
                let n = table.currents_a.len();
                let (f_min, f_max) = (force(0), force(n - 1));
                let target = fraction * f_max;
                if target <= f_min {
                    return table.currents_a[0];
                }
                if target >= f_max {
                    return table.currents_a[n - 1];
                }
                // Monotone in current: walk up to the segment holding the target (tables are small).
                let mut lo = force(0);
                for i in 1..n {
                    let hi = force(i);
                    if target <= hi {
                        let (c0, c1) = (table.currents_a[i - 1], table.currents_a[i]);
                        return c0 + (target - lo) / (hi - lo) * (c1 - c0);
                    }
                    lo = hi;
                }
                table.currents_a[n - 1]
            }
        }
    }

    /// The table's force at `|v_rel|` (floored and clamped as in [`CurrentMap::current`]) and `current_a`
    /// (clamped to the table), bilinear; the damper map's forward force at signed `v_rel`; `None` for
    /// the linear map. For logging predicted forces.
    pub fn force(&self, v_rel: f64, current_a: f64) -> Option<f64> {
        match &self.map {
            Map::Linear { .. } => None,
            Map::Damper { map, .. } => Some(map.force(v_rel, current_a)),
            Map::Calibrated { table, v_floor } => {
                let (j, t) = Self::column(table, *v_floor, v_rel);
                let c = if current_a.is_nan() { table.currents_a[0] } else { current_a };
                let (i, s) = locate(&table.currents_a, c);
                let at = |i: usize| table.forces_n[i][j] + t * (table.forces_n[i][j + 1] - table.forces_n[i][j]);
                Some(at(i) + s * (at(i + 1) - at(i)))
            }
        }
    }

    /// Velocity column and weight for `v_rel`.
    fn column(table: &DamperTable, v_floor: f64, v_rel: f64) -> (usize, f64) {
        let v = if v_rel.is_nan() { 0.0 } else { v_rel.abs() };
        locate(&table.velocities_mps, v.max(v_floor))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference MR damper model without the displacement term: F = (40 + 50 I) v + (3 + 40 I) tanh(150 v).
    fn model(v: f64, i: f64) -> f64 {
        (40.0 + 50.0 * i) * v + (3.0 + 40.0 * i) * (150.0 * v).tanh()
    }

    fn table() -> DamperTable {
        let currents_a: Vec<f64> = (0..=8).map(|k| k as f64 * 0.05).collect();
        let velocities_mps = vec![0.0, 0.002, 0.005, 0.01, 0.02, 0.04, 0.08, 0.15, 0.3, 0.5];
        let forces_n = currents_a.iter().map(|&i| velocities_mps.iter().map(|&v| model(v, i)).collect()).collect();
        DamperTable { currents_a, velocities_mps, forces_n }
    }

    #[test]
    fn linear_is_exact() {
        let m = CurrentMap::new(&CurrentMapConfig::Linear { i_max_a: 0.35 }).unwrap();
        assert_eq!(m.i_max(), 0.35);
        for (f, i) in
            [(0.0, 0.0), (1.0, 0.35), (0.5, 0.175), (0.7, 0.7 * 0.35), (-1.0, 0.0), (2.0, 0.35), (f64::NAN, 0.0)]
        {
            assert_eq!(m.current(f, 0.1), i, "fraction {f}");
        }
        assert_eq!(m.force(0.1, 0.2), None);
        assert_eq!(CurrentMap::new(&CurrentMapConfig::default()).unwrap().i_max(), 0.4);
    }

    #[test]
    fn calibrated_map_inverts_the_table() {
        let t = table();
        let m = CurrentMap::new(&CurrentMapConfig::Calibrated { table: t.clone() }).unwrap();
        assert_eq!(m.i_max(), 0.4);
        let mut worst_grid = 0.0f64;
        let mut worst_rel = 0.0f64;
        for k in 0..=400 {
            // Velocities on and between the grid, both signs, below the floor too.
            let v = (if k % 2 == 0 { 1.0 } else { -1.0 }) * 0.6 * (k as f64 / 400.0).powi(2);
            for q in 0..=20 {
                let fraction = q as f64 / 20.0;
                let i = m.current(fraction, v);
                assert!((0.0..=0.4).contains(&i));
                let vf = v.abs().clamp(0.002, 0.5);
                // Exact against the table's own interpolation...
                let want = fraction * m.force(v, 0.4).unwrap();
                let got = m.force(v, i).unwrap();
                let f_min = m.force(v, 0.0).unwrap();
                if want >= f_min {
                    assert!((got - want).abs() < 1e-9 * want.max(1.0), "v {v} fraction {fraction}: {got} vs {want}");
                } else {
                    assert_eq!(i, 0.0, "below the passive force the lowest current");
                }
                // ... and against the model within the interpolation error in velocity (the model is
                // linear in current, so interpolating in current is exact).
                let on_grid = t.velocities_mps.iter().any(|&g| (g - vf).abs() < 1e-15);
                if want >= f_min {
                    let err = (model(vf, i) - fraction * model(vf, 0.4)).abs() / model(vf, 0.4);
                    if on_grid {
                        worst_grid = worst_grid.max(err);
                    } else {
                        worst_rel = worst_rel.max(err);
                    }
                }
            }
        }
        println!(
            "inverse vs model: {:.1e} on grid velocities, {:.2} % of F(v, I_max) between them",
            worst_grid,
            100.0 * worst_rel
        );
        assert!(worst_grid < 1e-9);
        // tanh(150 v) between 0.002 and 0.005 m/s etc.: the coarse table's interpolation error.
        assert!(worst_rel < 0.01);
    }

    #[test]
    fn calibrated_map_ends_and_monotonicity() {
        let m = CurrentMap::new(&CurrentMapConfig::Calibrated { table: table() }).unwrap();
        for v in [0.0, 1e-4, 0.003, -0.05, 0.3, 2.0, f64::NAN] {
            assert_eq!(m.current(0.0, v), 0.0, "fraction 0 -> lowest current at {v}");
            assert_eq!(m.current(1.0, v), 0.4, "fraction 1 -> highest current at {v}");
            let mut last = -1.0;
            for q in 0..=100 {
                let i = m.current(q as f64 / 100.0, v);
                assert!(i >= last, "monotone in fraction");
                last = i;
            }
        }
        // A stalled damper maps like the floor velocity (0.002 m/s): the demand is still followed.
        assert_eq!(m.current(0.6, 0.0), m.current(0.6, 0.002));
        assert!(m.current(0.6, 0.0) > 0.0 && m.current(0.6, 0.0) < 0.4);
        assert_eq!(m.current(f64::NAN, 0.1), 0.0);
        assert_eq!(m.current(7.0, 0.1), 0.4);
    }

    /// The model on a signed grid, as a damper map table.
    fn damper_map(c_max_nspm: f64) -> CurrentMapConfig {
        let t = table();
        let mut velocities_mps: Vec<f64> = t.velocities_mps.iter().rev().map(|v| -v).collect();
        velocities_mps.extend(&t.velocities_mps[1..]);
        let forces_n = t.currents_a.iter().map(|&i| velocities_mps.iter().map(|&v| model(v, i)).collect()).collect();
        let grid = crate::ForceGrid { currents_a: t.currents_a, velocities_mps, forces_n };
        CurrentMapConfig::DamperMap { c_max_nspm, file: None, map: Some(Box::new(DamperMapConfig::Table { grid })) }
    }

    #[test]
    fn damper_map_gives_the_demanded_damping_coefficient() {
        let cfg = damper_map(300.0);
        let m = CurrentMap::new(&cfg).unwrap();
        assert_eq!(m.i_max(), 0.4);
        let (mut reached, mut low, mut high) = (0, 0, 0);
        for k in -200..=200 {
            let v = 0.5 * (k as f64 / 200.0).powi(3);
            for q in 0..=20 {
                let fraction = q as f64 / 20.0;
                let i = m.current(fraction, v);
                assert!((0.0..=0.4).contains(&i), "{i}");
                let want = fraction * 300.0 * v;
                let (f0, f1) = (m.force(v, 0.0).unwrap(), m.force(v, 0.4).unwrap());
                // The force the map says this current gives: the demanded one where the damper can.
                if v != 0.0 && want.abs() > f0.abs() && want.abs() < f1.abs() {
                    let got = m.force(v, i).unwrap();
                    assert!(
                        (got - want).abs() < 1e-9 * want.abs().max(1.0),
                        "v {v} fraction {fraction}: {got} vs {want}"
                    );
                    reached += 1;
                } else if want.abs() <= f0.abs() {
                    assert_eq!(i, 0.0, "below the 0 A force at {v}: the lowest current");
                    low += 1;
                } else {
                    assert_eq!(i, 0.4, "beyond the I_max force at {v}: the highest current");
                    high += 1;
                }
            }
        }
        // Every regime occurred: the yield force wins at low speed, 300 N s/m beats the damper at high.
        assert!(reached > 1000 && low > 100 && high > 100, "{reached} {low} {high}");
        assert_eq!(m.current(f64::NAN, 0.1), 0.0);
        assert_eq!(m.current(1.0, f64::NAN), m.current(1.0, 0.0));
    }

    #[test]
    fn damper_map_config_errors_and_toml() {
        let param = |c: CurrentMapConfig| CurrentMap::new(&c).unwrap_err().param;
        let CurrentMapConfig::DamperMap { map, .. } = damper_map(1.0) else { unreachable!() };
        let dm = |c: f64, file: Option<&str>, map: Option<Box<DamperMapConfig>>| CurrentMapConfig::DamperMap {
            c_max_nspm: c,
            file: file.map(String::from),
            map,
        };
        assert_eq!(param(dm(0.0, None, map.clone())), "current_map.c_max_nspm");
        assert_eq!(param(dm(f64::NAN, None, map.clone())), "current_map.c_max_nspm");
        assert_eq!(param(dm(1.0, None, None)), "current_map.map");
        let e = CurrentMap::new(&dm(1.0, Some("m.json"), None)).unwrap_err();
        assert_eq!(e.param, "current_map.file");
        assert!(e.to_string().contains("has not been read"), "{e}");
        let e = CurrentMap::new(&dm(1.0, Some("m.json"), map.clone())).unwrap_err();
        assert!(e.to_string().contains("not both"), "{e}");
        // A bad grid is named as the map's.
        let mut bad = map.clone().unwrap();
        if let DamperMapConfig::Table { grid } = bad.as_mut() {
            grid.forces_n[3][15] = grid.forces_n[2][15];
        }
        assert!(param(dm(1.0, None, Some(bad))).starts_with("damper_map.grid.forces_n"));
        // TOML: the map is a sub-table, the file form has no map.
        let text = toml::to_string(&dm(500.0, None, map.clone())).unwrap();
        assert!(text.contains("kind = \"damper-map\"") && text.contains("[map]"), "{text}");
        assert_eq!(toml::from_str::<CurrentMapConfig>(&text).unwrap(), dm(500.0, None, map));
        let f: CurrentMapConfig =
            toml::from_str("kind = \"damper-map\"\nc_max_nspm = 8000.0\nfile = \"a.json\"\n").unwrap();
        assert_eq!(f, dm(8000.0, Some("a.json"), None));
        assert!(toml::from_str::<CurrentMapConfig>("kind = \"damper-map\"\nc_max = 1.0\n").is_err());
    }

    #[test]
    fn bad_tables_are_rejected_with_named_errors() {
        let bad = |edit: &dyn Fn(&mut DamperTable)| {
            let mut t = table();
            edit(&mut t);
            let e = CurrentMap::new(&CurrentMapConfig::Calibrated { table: t }).unwrap_err();
            println!("{e}");
            e.param
        };
        assert_eq!(bad(&|t| t.currents_a.swap(2, 3)), "current_map.table.currents_a[3]");
        assert_eq!(bad(&|t| t.velocities_mps[4] = t.velocities_mps[3]), "current_map.table.velocities_mps[4]");
        assert_eq!(bad(&|t| t.velocities_mps[0] = -0.1), "current_map.table.velocities_mps[0]");
        assert_eq!(bad(&|t| t.currents_a[1] = f64::NAN), "current_map.table.currents_a[1]");
        assert_eq!(
            bad(&|t| {
                t.currents_a.truncate(1);
                t.forces_n.truncate(1);
            }),
            "current_map.table.currents_a"
        );
        assert_eq!(
            bad(&|t| {
                t.velocities_mps = vec![0.0, 0.0001];
                t.velocities_mps[1] = 0.0;
            }),
            "current_map.table.velocities_mps[1]"
        );
        assert_eq!(bad(&|t| t.forces_n.pop().map(|_| ()).unwrap_or(())), "current_map.table.forces_n");
        assert_eq!(bad(&|t| t.forces_n[3].pop().map(|_| ()).unwrap_or(())), "current_map.table.forces_n[3]");
        assert_eq!(bad(&|t| t.forces_n[2][5] = f64::INFINITY), "current_map.table.forces_n[2][5]");
        assert_eq!(bad(&|t| t.forces_n[4][6] = t.forces_n[3][6]), "current_map.table.forces_n[4][6]");
        assert_eq!(bad(&|t| t.forces_n[1][2] = t.forces_n[0][2] - 1.0), "current_map.table.forces_n[1][2]");
        // At v = 0 equal forces are fine (the model gives 0 N at every current there).
        assert!(table().validate().is_ok());
        let mut t = table();
        t.velocities_mps = vec![0.0, 0.1];
        t.forces_n = vec![vec![0.0, 1.0], vec![0.0, 2.0]];
        t.currents_a = vec![0.0, 0.4];
        assert!(t.validate().is_ok());
        t.velocities_mps = vec![0.0, 1e-9];
        t.velocities_mps[1] = 0.0;
        assert!(t.validate().is_err());
        let lin = |i: f64| CurrentMap::new(&CurrentMapConfig::Linear { i_max_a: i }).map(|_| ()).map_err(|e| e.param);
        assert_eq!(lin(0.0), Err("current_map.i_max_a".into()));
        assert_eq!(lin(f64::NAN), Err("current_map.i_max_a".into()));
        assert_eq!(lin(5000.0), Err("current_map.i_max_a".into()));
        assert_eq!(lin(2.0), Ok(()));
    }
}

//! The 1-DOF base-excited bed and its integrator.
//!
//! m x'' + F_damper(x_r, x_r', I) + k x_r = 0 with x_r = x - y and the base motion y(t) prescribed.
//! The state is integrated in relative coordinates,
//!
//! ```text
//! x_r'' = -(k x_r + F) / m - y''        and        x'' = x_r'' + y'' = -(k x_r + F) / m,
//! ```
//!
//! so the absolute acceleration needs no base term and no difference of large numbers.
//!
//! # Integrator
//! Classic fourth-order Runge-Kutta at a fixed physics sub-step h (`physics_step_ns`, at least 10 per
//! control period). The stages sample y'' at the sub-step start, midpoint (both middle stages) and end,
//! and every lagged damper quantity at its exact value at those instants, so the scheme is RK4 for the
//! whole time-varying system and the damper command is a zero-order hold over the control period.
//!
//! For the ideal damper the ODE is linear and the plant runs it through `plant/linear.rs`: sub-step maps
//! evaluated from closed-form polynomials, composed into whole-period maps on the excitation's fast
//! path. Those are RK4 at the physics step to rounding; `fast_paths_equal_stagewise_rk4` in the tests
//! holds them against a plain stage-by-stage RK4. The MR and Bouc-Wen dampers ([`crate::damper`]) run
//! RK4 reassociated for latency (`plant/mr.rs`, `plant/bouc_wen.rs`): the same stages, arranged so
//! little arithmetic lies between one stage's force and the next stage's state. The tests hold them
//! against the plain stage-by-stage form (`Plant::advance_nonlinear`, test builds only) and the models
//! as they were.

mod bouc_wen;
pub(crate) mod linear;
mod mr;
pub mod quarter_car;

use serde::{Deserialize, Serialize};

use crate::damper::IdealDamper;
#[cfg(test)]
use crate::damper::NonlinearForce;
use crate::error::{positive, SimError};
use crate::excitation::BaseDrive;
use linear::{Bed, LinearCache};
pub use quarter_car::{QuarterCarConfig, QuarterCarResponse, QUARTER_CAR_PRESETS};

/// The bed: sprung mass on a spring, excited through the base.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PlantConfigToml")]
pub struct PlantConfig {
    /// Sprung mass, kg.
    pub mass_kg: f64,
    /// Total spring stiffness, N/m.
    pub stiffness_n_per_m: f64,
}

/// Named plants: (name, mass kg, stiffness N/m, where it comes from).
pub const PLANT_PRESETS: [(&str, f64, f64, &str); 5] = [
    ("test-bed", 6.78, 11_300.0, "thesis 6.1.3 test bed, 6.50 Hz"),
    ("test-bed-effective", 7.21, 11_300.0, "test bed with the effective mass behind the quoted 6.3 Hz"),
    ("table1", 5.7, 18_900.0, "thesis Table 1, w_n = 57.6 rad/s"),
    ("heavy-vehicle", 2000.0, 55_000.0, "thesis Tables 6 and 10, heavy-vehicle 1-DOF"),
    (
        "damper-rig",
        10_000.0,
        11_300.0,
        "damper characterisation (thesis 5.2.3): the damper between the table and a 10 t frame that barely moves",
    ),
];

impl Default for PlantConfig {
    /// The thesis test bed: 6.78 kg, 11 300 N/m.
    fn default() -> Self {
        Self { mass_kg: 6.78, stiffness_n_per_m: 11_300.0 }
    }
}

impl PlantConfig {
    /// A named preset (see [`PLANT_PRESETS`]).
    pub fn preset(name: &str) -> Option<PlantConfig> {
        PLANT_PRESETS.iter().find(|p| p.0 == name).map(|p| PlantConfig { mass_kg: p.1, stiffness_n_per_m: p.2 })
    }

    /// Undamped natural frequency sqrt(k / m), rad/s.
    pub fn omega_n(&self) -> f64 {
        (self.stiffness_n_per_m / self.mass_kg).sqrt()
    }

    /// Undamped natural frequency, Hz.
    pub fn natural_freq_hz(&self) -> f64 {
        self.omega_n() / std::f64::consts::TAU
    }

    /// Viscous coefficient 2 zeta sqrt(k m) of damping ratio `zeta`, N s/m.
    pub fn damping_coeff(&self, zeta: f64) -> f64 {
        2.0 * zeta * (self.stiffness_n_per_m * self.mass_kg).sqrt()
    }

    /// Check the fields.
    pub fn validate(&self) -> Result<(), SimError> {
        positive("plant.mass_kg", self.mass_kg)?;
        positive("plant.stiffness_n_per_m", self.stiffness_n_per_m)
    }
}

/// The `[plant]` table as written: an optional `preset` whose values explicit fields override.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlantConfigToml {
    preset: Option<String>,
    mass_kg: Option<f64>,
    stiffness_n_per_m: Option<f64>,
}

impl TryFrom<PlantConfigToml> for PlantConfig {
    type Error = SimError;

    fn try_from(t: PlantConfigToml) -> Result<Self, SimError> {
        let base = match &t.preset {
            None => PlantConfig::default(),
            Some(name) => PlantConfig::preset(name).ok_or_else(|| {
                let names: Vec<&str> = PLANT_PRESETS.iter().map(|p| p.0).collect();
                SimError::param("plant.preset", name, format!("must be one of {}", names.join(", ")))
            })?,
        };
        Ok(PlantConfig {
            mass_kg: t.mass_kg.unwrap_or(base.mass_kg),
            stiffness_n_per_m: t.stiffness_n_per_m.unwrap_or(base.stiffness_n_per_m),
        })
    }
}

/// Receives the physical accelerations at every sub-step end: the sensors' bandwidth poles
/// s += k (a - s), one for the base and one for the mass.
pub(crate) trait SubstepSink {
    /// False for a sink that ignores its input: the plant then skips computing it.
    const ACTIVE: bool;
    /// Base and absolute mass acceleration at the end of a sub-step, m/s^2.
    fn push(&mut self, a_base: f64, a_mass: f64);
    /// Pole gains (base, mass).
    fn gains(&self) -> (f64, f64);
    /// Pole states (base, mass).
    fn state(&self) -> (f64, f64);
    /// Overwrite the pole states.
    fn set_state(&mut self, base: f64, mass: f64);
}

/// The sink of the ideal-sensor path.
pub(crate) struct NoSink;

impl SubstepSink for NoSink {
    const ACTIVE: bool = false;
    #[inline]
    fn push(&mut self, _a_base: f64, _a_mass: f64) {}
    #[inline]
    fn gains(&self) -> (f64, f64) {
        (0.0, 0.0)
    }
    #[inline]
    fn state(&self) -> (f64, f64) {
        (0.0, 0.0)
    }
    #[inline]
    fn set_state(&mut self, _base: f64, _mass: f64) {}
}

/// The bed's state and constants.
#[derive(Debug, Clone)]
pub(crate) struct Plant {
    /// Relative displacement x_r, m.
    pub(crate) x: f64,
    /// Relative velocity x_r', m/s.
    pub(crate) v: f64,
    k: f64,
    inv_m: f64,
    h: f64,
    n_sub: usize,
    /// The ideal damper's integration machinery.
    linear: LinearCache,
}

impl Plant {
    /// A bed at (x0, v0) with `n_sub` sub-steps of `h` seconds per control period. Allocates.
    pub(crate) fn new(cfg: &PlantConfig, x0: f64, v0: f64, h: f64, n_sub: usize) -> Self {
        let w2 = cfg.stiffness_n_per_m / cfg.mass_kg;
        Self {
            x: x0,
            v: v0,
            k: cfg.stiffness_n_per_m,
            inv_m: 1.0 / cfg.mass_kg,
            h,
            n_sub,
            linear: LinearCache::new(Bed { w2, wn: w2.sqrt(), h, n: n_sub }),
        }
    }

    /// Absolute mass acceleration for a damper force `f` (N) at the present state, m/s^2.
    #[inline]
    pub(crate) fn a_mass(&self, f: f64) -> f64 {
        -(self.k * self.x + f) * self.inv_m
    }

    /// One control period with the ideal damper, sub-step by sub-step. `acc` holds y'' at the 2N+1
    /// evaluation points.
    #[inline]
    pub(crate) fn advance_linear<S: SubstepSink>(&mut self, d: &mut IdealDamper, acc: &[f64], sink: &mut S) {
        (self.x, self.v) = self.linear.advance((self.x, self.v), d, acc, sink);
    }

    /// One control period with the ideal damper through a whole-period map, for an excitation on its
    /// fast path (`key`: drive and segment, `anchor`: (s0, c0)). False, with nothing changed, when no
    /// map applies yet: run [`Plant::advance_linear`] instead. `scratch` holds at least 2N+1 values.
    #[inline]
    pub(crate) fn advance_map<S: SubstepSink>(
        &mut self,
        d: &mut IdealDamper,
        key: (u64, usize),
        anchor: (f64, f64),
        drive: &BaseDrive,
        scratch: &mut [f64],
        sink: &mut S,
    ) -> bool {
        match self.linear.advance_map((self.x, self.v), d, key, anchor, drive, scratch, sink) {
            Some((x, v)) => {
                (self.x, self.v) = (x, v);
                true
            }
            None => false,
        }
    }

    /// One control period with a nonlinear damper, plain stage-by-stage RK4: the reference the fast
    /// integrators are tested against.
    #[cfg(test)]
    pub(crate) fn advance_nonlinear<D: NonlinearForce, S: SubstepSink>(
        &mut self,
        d: &mut D,
        acc: &[f64],
        sink: &mut S,
    ) {
        let n = self.n_sub;
        let Some(acc) = acc.get(..2 * n + 1) else { return };
        let (k, inv_m, h) = (self.k, self.inv_m, self.h);
        let hh = 0.5 * h;
        let (mut x, mut v) = (self.x, self.v);
        for i in 0..n {
            let (a0, am, a1) = (acc[2 * i], acc[2 * i + 1], acc[2 * i + 2]);
            d.begin_substep();
            let k1 = -(k * x + d.force::<0>(x, v)) * inv_m - a0;
            let (x2, v2) = (x + hh * v, v + hh * k1);
            let k2 = -(k * x2 + d.force::<1>(x2, v2)) * inv_m - am;
            let (x3, v3) = (x + hh * v2, v + hh * k2);
            let k3 = -(k * x3 + d.force::<1>(x3, v3)) * inv_m - am;
            let (x4, v4) = (x + h * v3, v + h * k3);
            let k4 = -(k * x4 + d.force::<2>(x4, v4)) * inv_m - a1;
            let xn = x + h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4);
            let vn = v + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            d.end_substep(x, v, xn, vn);
            (x, v) = (xn, vn);
            if S::ACTIVE {
                sink.push(a1, -(k * x + d.force_now(x, v)) * inv_m);
            }
        }
        self.x = x;
        self.v = v;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_derived_figures() {
        let p = PlantConfig::default();
        assert!((p.natural_freq_hz() - 6.50).abs() < 0.01);
        assert!((PlantConfig::preset("test-bed-effective").unwrap().natural_freq_hz() - 6.3).abs() < 0.01);
        assert!((PlantConfig::preset("table1").unwrap().omega_n() - 57.6).abs() < 0.05);
        assert_eq!(PlantConfig::preset("heavy-vehicle").unwrap().mass_kg, 2000.0);
        assert!(PlantConfig::preset("nope").is_none());
        assert!((p.damping_coeff(1.0) - 2.0 * (11_300.0f64 * 6.78).sqrt()).abs() < 1e-9);
    }
}

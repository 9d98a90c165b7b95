//! The simulated rig: a 1-DOF base-excited bed with a controllable damper, behind [`hal::Rig`].
//!
//! # The model
//! - **Plant** ([`plant`]): sprung mass m on a spring k over a shaker table whose motion y(t) is
//!   prescribed ([`Excitation`]): m x'' + F + k x_r = 0, x_r = x - y (thesis eq. 1-1 to 1-4), integrated in
//!   relative coordinates with classic RK4 at a fixed sub-step (`physics_step_ns`, default 50 us = 10 per
//!   500 us control period).
//! - **Damper** ([`DamperConfig`]): the thesis's ideal switched viscous damper (with an optional
//!   first-order lag on zeta), an algebraic MR model, or Spencer's modified Bouc-Wen model; the MR models
//!   sit behind a current driver and a field lag.
//! - **Sensors** ([`SensorsConfig`]): accelerometers on base and mass, a string pot on x_r and an
//!   optional load cell, through a 14-bit DAQ, converted back with the nominal calibration; or the exact
//!   truth with [`SensorsConfig::ideal`].
//!
//! # The cycle
//! [`hal::Rig::read`] samples the sensors at the current time t = k period_ns. [`hal::Rig::write`]
//! holds the commanded current for one period (zero-order hold) and advances the plant by exactly one
//! period. [`SimRig::truth`] is the exact state at the current time, i.e. at the instant the next (or
//! last, if no write came since) sample is taken.
//!
//! A non-finite or negative commanded current is applied as 0 A (the daemon clamps anyway; the sim must
//! not poison its state). [`hal::Command::shaker`] is ignored: the shaker-drive output of the HAL comes
//! later; the base motion is the configured excitation, switchable with [`SimRig::set_excitation`].
//!
//! # Determinism and speed
//! Same config and seed give the same bits (on one platform): the only randomness is the sensor noise,
//! `Xoshiro256PlusPlus::seed_from_u64(seed)` through a ziggurat, drawn in a fixed order. `read` and
//! `write` never allocate or panic. The ideal-damper path calls no transcendental function per RK4
//! stage: sine base motion is one table-based sin/cos per period rotated by precomputed phasors
//! ([`excitation`]), lags use precomputed decay factors, one RK4 sub-step is an affine map, and on a
//! constant-frequency sine the whole period's sub-steps are applied as one precomputed map ([`plant`]).
//! The MR and Bouc-Wen models run RK4 stage by stage, which is latency-bound (each stage waits on the
//! last), so their integrators are reassociated to keep little arithmetic between one stage's force
//! and the next stage's state; the MR law's tanh is a table-driven polynomial (`fast_tanh`, error
//! below 6e-14) that stages clear of its saturation skip. `write` keeps the damper force at the new
//! state, so `read` and [`SimRig::truth`] evaluate no force law; `read` converts each sensor with one
//! normal draw (sensor and DAQ noise combined) and a few precomputed multiply-adds.
//! `cargo run -p sim-hal --release --example plant_speed` measures simulated seconds per wall second.
//!
//! # The 2-DOF quarter car
//! [`QuarterCarRig`] ([`quarter_car`], plant in [`plant::quarter_car`]) is the thesis's quarter car
//! (eq. 1-5 to 1-7) with the same dampers, driver, sensors and excitation (the road under the tyre),
//! integrated by plain stage-by-stage RK4 at the same sub-step; `docs/quarter-car.md` has the model,
//! the `quarter-car-table17` preset and the study of thesis 6.2
//! (`cargo run -p sim-hal --release --example quarter_car_study`).

#![warn(missing_docs)]

pub mod config;
pub mod damper;
pub mod driver;
pub mod error;
pub mod excitation;
mod fast_tanh;
pub mod faults;
mod noise;
pub mod plant;
pub mod quarter_car;
pub mod sensors;

#[cfg(test)]
mod tests;

use hal::{Command, HalError, Rig, Sample, Signal};

pub use config::{SimConfig, SimModel};
pub use damper::{BoucWenConfig, DamperConfig, IdealDamperConfig, MrDamperConfig};
pub use driver::DriverConfig;
pub use error::SimError;
pub use excitation::{BaseMotion, Excitation};
use faults::Faults;
pub use faults::{FaultConfig, FaultKind, FaultSignal, FaultTransition, RandomFaults};
pub use plant::{PlantConfig, QuarterCarConfig, QuarterCarResponse};
pub use quarter_car::{QuarterCarRig, QuarterCarSimConfig, QuarterCarTruth};
pub use sensors::{AccelerometerConfig, DaqConfig, LoadCellConfig, SensorsConfig, StringPotConfig};

use damper::Damper;
use excitation::BaseDrive;
use plant::{NoSink, Plant};
use sensors::{Physical, Sensors};

/// The exact state of the simulated bed at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Time, s.
    pub t_s: f64,
    /// Base displacement y, m.
    pub y: f64,
    /// Base velocity y', m/s.
    pub v_base: f64,
    /// Base acceleration y'', m/s^2.
    pub a_base: f64,
    /// Relative displacement x_r = x - y, m.
    pub x_rel: f64,
    /// Relative velocity x_r', m/s.
    pub v_rel: f64,
    /// Absolute mass acceleration x'', m/s^2.
    pub a_mass: f64,
    /// Damper force, N (> 0 opposes positive x_r').
    pub force: f64,
    /// Current out of the driver (ideal damper: the applied command), A.
    pub current: f64,
    /// Effective damping ratio (ideal damper); NaN for the MR models.
    pub zeta: f64,
}

/// An excitation made ready by [`SimRig::prepare_excitation`] for an allocation-free switch.
#[derive(Debug, Clone)]
pub struct PreparedExcitation {
    drive: BaseDrive,
    base: BaseMotion,
    excitation: Excitation,
}

impl PreparedExcitation {
    /// Validate `e` for the control period and build its drive at the physics step: all a prepared
    /// excitation depends on is this timing (the bed and the quarter car share it).
    pub fn new(e: Excitation, period_ns: u64, physics_step_ns: u64) -> Result<PreparedExcitation, SimError> {
        e.validate(period_ns)?;
        Ok(PreparedExcitation {
            drive: BaseDrive::new(&e, period_ns, physics_step_ns),
            base: e.motion(0.0),
            excitation: e,
        })
    }

    /// The excitation it holds.
    pub fn excitation(&self) -> &Excitation {
        &self.excitation
    }
}

fn check_drive(l: &DriveLimit, e: &Excitation) -> Result<(), SimError> {
    if e.peak_m() > l.max_m {
        return Err(SimError::param("excitation.amplitude_m", e.peak_m(), &l.why));
    }
    Ok(())
}

/// The simulated rig.
#[derive(Debug, Clone)]
pub struct SimRig {
    cfg: SimConfig,
    plant: Plant,
    damper: Damper,
    drive: BaseDrive,
    sensors: Sensors,
    /// y'' at the 2N+1 RK4 evaluation points of the period being integrated.
    acc: Vec<f64>,
    /// Base motion at the current time.
    base: BaseMotion,
    /// Damper force at the current state, N (kept by `write`, so `read` and `truth` evaluate no law).
    force: f64,
    time_ns: u64,
    /// When the current excitation started, ns.
    exc_t0_ns: u64,
    /// Bumped by every `set_excitation`, so cached plant maps of an old drive are never reused.
    drive_gen: u64,
    /// The fault schedule.
    faults: Faults,
    /// Largest |y| an excitation may ask for, when the rig drives a channel of limited range.
    drive_limit: Option<DriveLimit>,
}

/// The range of the channel a generated excitation is sent through (a CAN signal for the shaker
/// setpoint): [`SimRig::prepare_excitation`] refuses an excitation whose peak does not fit.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveLimit {
    /// Largest |y| the channel carries, m.
    pub max_m: f64,
    /// What carries it and the fix, for the error ("the shaker drive signal X carries only ...").
    pub why: String,
}

impl SimRig {
    /// Validate `cfg` and build the rig at t = 0 with the damper at 0 A.
    pub fn new(cfg: &SimConfig) -> Result<SimRig, SimError> {
        cfg.validate()?;
        if cfg.model != SimModel::Bed {
            return Err(SimError::param(
                "model",
                cfg.model.name(),
                "SimRig is the 1-DOF bed: this tool runs model = \"bed\" only (the quarter car is \
                 QuarterCarRig, built from SimConfig::quarter_car_config)",
            ));
        }
        let n_sub = cfg.substeps() as usize;
        let h = cfg.physics_step_ns as f64 * 1e-9;
        let plant = Plant::new(&cfg.plant, cfg.initial_x_rel_m, cfg.initial_v_rel_mps, h, n_sub);
        let mut damper = Damper::new(&cfg.damper, cfg.plant.mass_kg, cfg.plant.omega_n(), h);
        damper.set_command(0.0);
        let base = cfg.excitation.motion(0.0);
        let force = damper.force_now(plant.x, plant.v);
        let initial = Physical { a_base: base.a, a_mass: plant.a_mass(force), x_rel: plant.x, force };
        let sensors = Sensors::new(&cfg.sensors, cfg.seed, cfg.period_ns as f64 * 1e-9, h, initial);
        Ok(SimRig {
            cfg: cfg.clone(),
            plant,
            damper,
            drive: BaseDrive::new(&cfg.excitation, cfg.period_ns, cfg.physics_step_ns),
            sensors,
            acc: vec![0.0; 2 * n_sub + 1],
            base,
            force,
            time_ns: 0,
            exc_t0_ns: 0,
            drive_gen: 0,
            faults: Faults::new(&faults::schedule(&cfg.faults, cfg.random_faults.as_ref()), cfg.period_ns),
            drive_limit: None,
        })
    }

    /// Refuse, from now on, to prepare excitations whose peak exceeds `limit` (and check the running one).
    pub fn with_drive_limit(mut self, limit: DriveLimit) -> Result<SimRig, SimError> {
        check_drive(&limit, &self.cfg.excitation)?;
        self.drive_limit = Some(limit);
        Ok(self)
    }

    /// The exact state at the current time (the time of the last or next sample).
    pub fn truth(&self) -> Truth {
        let (x, v) = (self.plant.x, self.plant.v);
        let force = self.force;
        Truth {
            t_s: self.time_ns as f64 * 1e-9,
            y: self.base.y,
            v_base: self.base.v,
            a_base: self.base.a,
            x_rel: x,
            v_rel: v,
            a_mass: self.plant.a_mass(force),
            force,
            current: self.damper.current(),
            zeta: self.damper.zeta(),
        }
    }

    /// Switch to excitation `e` now, keeping the time; the new excitation's clock starts at 0 now. If
    /// its y or y' at t = 0 differ from the old ones the base jumps: x_r is kept (the spring and the
    /// displacement sensor see no jump) and so is the mass's absolute velocity x' = x_r' + y' (a mass
    /// cannot change speed in no time), so a jump in table velocity appears in x_r' as an impact
    /// would. Allocates: call it between cycles, not inside one (or use [`SimRig::swap_excitation`]).
    pub fn set_excitation(&mut self, e: Excitation) -> Result<(), SimError> {
        e.validate(self.cfg.period_ns)?;
        self.drive = BaseDrive::new(&e, self.cfg.period_ns, self.cfg.physics_step_ns);
        let base = e.motion(0.0);
        self.keep_mass_velocity(base);
        self.exc_t0_ns = self.time_ns;
        self.drive_gen += 1;
        self.cfg.excitation = e;
        Ok(())
    }

    /// Build everything [`SimRig::swap_excitation`] needs for `e` ahead of time (this allocates; the
    /// swap does not), so a real-time runner can switch excitations at a cycle boundary.
    pub fn prepare_excitation(&self, e: Excitation) -> Result<PreparedExcitation, SimError> {
        if let Some(l) = &self.drive_limit {
            check_drive(l, &e)?;
        }
        PreparedExcitation::new(e, self.cfg.period_ns, self.cfg.physics_step_ns)
    }

    /// Switch to a prepared excitation now, as [`SimRig::set_excitation`] does, without allocating or
    /// freeing: `p` receives the excitation that was running (its clock is lost; do not swap it back in
    /// expecting it to continue).
    pub fn swap_excitation(&mut self, p: &mut PreparedExcitation) {
        std::mem::swap(&mut self.drive, &mut p.drive);
        std::mem::swap(&mut self.cfg.excitation, &mut p.excitation);
        p.base = self.base;
        let base = self.drive.excitation().motion(0.0);
        self.keep_mass_velocity(base);
        self.exc_t0_ns = self.time_ns;
        self.drive_gen += 1;
    }

    /// The base becomes `base` now: keep x_r and the mass's absolute velocity, re-evaluate the force.
    fn keep_mass_velocity(&mut self, base: BaseMotion) {
        self.plant.v += self.base.v - base.v;
        self.base = base;
        self.force = self.damper.force_now(self.plant.x, self.plant.v);
    }

    /// The next fault start or end of the fault schedule, oldest first (the runner logs them).
    pub fn take_fault_transition(&mut self) -> Option<FaultTransition> {
        self.faults.take_transition()
    }

    /// Current time, ns since start.
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// Time on the current excitation's clock, s.
    pub fn excitation_time_s(&self) -> f64 {
        self.time_ns.wrapping_sub(self.exc_t0_ns) as f64 * 1e-9
    }

    /// Step of a running stepped sine (see [`Excitation::current_step`]).
    pub fn current_step(&self) -> Option<usize> {
        self.drive.excitation().current_step(self.excitation_time_s())
    }

    /// The damper's effective current now (after driver and field lag), A; for the ideal damper the
    /// current equivalent of its lagged zeta.
    pub fn effective_current(&self) -> f64 {
        self.damper.effective_current()
    }

    /// The configuration the rig runs (with the excitation last set).
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
}

impl Rig for SimRig {
    /// Sample every sensor at the current time.
    #[inline]
    fn read(&mut self) -> Result<Sample, HalError> {
        let force = self.force;
        let phys = Physical { a_base: self.base.a, a_mass: self.plant.a_mass(force), x_rel: self.plant.x, force };
        let mut sig = self.sensors.read(phys);
        if !self.faults.is_empty() && self.faults.on_read(self.time_ns / self.cfg.period_ns, &mut sig) {
            return Err(HalError::Injected("read error (sim fault schedule)"));
        }
        let [a_base, a_mass, x_rel, force] = sig;
        Ok(Sample { t_ns: self.time_ns, a_base, a_mass, x_rel, force, a_unsprung: Signal::missing(), frame: None })
    }

    /// Hold `cmd.current` for one period and advance the plant by exactly `period_ns`.
    #[inline]
    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        // A failed write leaves the damper on its previous command; the plant runs on regardless.
        let failed = !self.faults.is_empty() && self.faults.write_fails(self.time_ns / self.cfg.period_ns);
        if !failed {
            let i = if cmd.current.is_finite() && cmd.current > 0.0 { cmd.current } else { 0.0 };
            self.damper.set_command(i);
        }
        let result = if failed { Err(HalError::Injected("write error (sim fault schedule)")) } else { Ok(()) };
        let t0 = self.time_ns.wrapping_sub(self.exc_t0_ns);
        self.time_ns = self.time_ns.wrapping_add(self.cfg.period_ns);
        let plant = &mut self.plant;
        // Fast path: ideal damper on a constant-frequency sine (or at rest), through period maps.
        if let Damper::Ideal(d) = &mut self.damper {
            if let Some(a) = self.drive.anchor(t0) {
                let key = (self.drive_gen, a.seg);
                let anchor = (a.s0, a.c0);
                let done = if self.sensors.ideal {
                    plant.advance_map(d, key, anchor, &self.drive, &mut self.acc, &mut NoSink)
                } else {
                    plant.advance_map(d, key, anchor, &self.drive, &mut self.acc, &mut self.sensors.poles)
                };
                if done {
                    self.base = a.end;
                    self.force = d.force(plant.v);
                    return result;
                }
            }
        }
        self.base = self.drive.fill(t0, &mut self.acc);
        let acc = &self.acc;
        let poles = &mut self.sensors.poles;
        self.force = match (&mut self.damper, self.sensors.ideal) {
            (Damper::Ideal(d), true) => {
                plant.advance_linear(d, acc, &mut NoSink);
                d.force(plant.v)
            }
            (Damper::Ideal(d), false) => {
                plant.advance_linear(d, acc, poles);
                d.force(plant.v)
            }
            (Damper::Mr(d), true) => plant.advance_mr(d, acc, &mut NoSink),
            (Damper::Mr(d), false) => plant.advance_mr(d, acc, poles),
            (Damper::BoucWen(d), true) => plant.advance_bouc_wen(d, acc, &mut NoSink),
            (Damper::BoucWen(d), false) => plant.advance_bouc_wen(d, acc, poles),
        };
        result
    }

    fn period_ns(&self) -> u64 {
        self.cfg.period_ns
    }
}

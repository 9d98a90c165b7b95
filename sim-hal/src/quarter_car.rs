//! The simulated 2-DOF quarter car behind [`hal::Rig`]: the plant of [`plant::quarter_car`] with the
//! bed's damper models, current driver, sensors and excitation (the excitation is the road
//! displacement y(t) under the tyre).
//!
//! # What a sample measures
//! The damper sits between the two masses. [`hal::Sample`] carries an accelerometer on each mass and
//! one under the tyre:
//! - `a_base`: the road's absolute acceleration y'' (an accelerometer on the road simulator's plate,
//!   where the bed's base accelerometer sits on the shaker table),
//! - `a_unsprung`: the unsprung mass's absolute acceleration x_w'' (the accelerometer on the axle: the
//!   damper's lower end),
//! - `a_mass`: the sprung mass's absolute acceleration x_b'',
//! - `x_rel`: the stroke x_b - x_w (the displacement sensor across the damper),
//! - `force`: the damper force (load cell, if enabled).
//!
//! The daemon's estimator takes the damper's lower end from `a_unsprung` when a sample has it, so
//! the laws read x_w' where the 1-DOF laws read y' (skyhook eq. 1-18, groundhook eq. 1-20). Both the
//! road and the axle accelerometer are of the `sensors.base_accel` type; the axle's runs through the
//! bandwidth pole at the sub-step rate, the road's is read at the sample instant (its noise is drawn
//! after the other four channels).
//!
//! # The cycle
//! As [`crate::SimRig`]: `read` samples at t = k period, `write` holds the command for one period and
//! advances the plant by exactly one period, `truth` is the exact state at the current time. Same
//! config and seed give the same bits. `read`, `write` and [`QuarterCarRig::swap_excitation`] never
//! allocate or panic. Faults are not modelled here (the daemon refuses `[[sim.faults]]` on the car).
//!
//! [`plant::quarter_car`]: crate::plant::quarter_car

use hal::{Command, HalError, Rig, Sample};

use serde::{Deserialize, Serialize};

use crate::damper::{Damper, DamperConfig};
use crate::error::{finite, SimError};
use crate::excitation::{BaseDrive, BaseMotion, Excitation};
use crate::plant::quarter_car::{IdealStages, MrStages, QuarterCar, QuarterCarConfig};
use crate::plant::NoSink;
use crate::sensors::{Physical, Sensors, SensorsConfig};
use crate::{PreparedExcitation, SimConfig, Truth};

/// Everything [`QuarterCarRig::new`] needs. `Default` is the Table 17 car with the ideal damper at
/// zeta_max 0.447 (C_max = 12 000 N s/m, the thesis's 6.2.2 value), ideal sensors and a 0.1 m, 1 Hz
/// road sine (6.2.1's amplitude), at 2 kHz with 10 sub-steps per period.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuarterCarSimConfig {
    /// The car (`[plant]`, accepts `preset = "quarter-car-table17"`).
    pub plant: QuarterCarConfig,
    /// The damper between the masses (`[damper]`, `model = "ideal" | "mr" | "bouc-wen"`). The ideal
    /// damper's zeta_max is the thesis's c / (2 m_b w_b) ([`QuarterCarConfig::damping_ratio`]).
    pub damper: DamperConfig,
    /// Sensors and DAQ (`base_accel` is the accelerometer on the unsprung mass).
    pub sensors: SensorsConfig,
    /// Road displacement under the tyre (`[excitation]`, `kind = "..."`).
    pub excitation: Excitation,
    /// Control period, ns (500 000 = 2 kHz).
    pub period_ns: u64,
    /// Physics sub-step, ns; must divide `period_ns` into 10 to 100 000 sub-steps.
    pub physics_step_ns: u64,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Initial stroke x_b - x_w from static equilibrium, m.
    pub initial_stroke_m: f64,
    /// Initial stroke velocity, m/s.
    pub initial_stroke_velocity_mps: f64,
    /// Initial tyre deflection x_w - y from static equilibrium, m.
    pub initial_tyre_deflection_m: f64,
    /// Initial tyre deflection rate, m/s.
    pub initial_tyre_deflection_velocity_mps: f64,
}

impl Default for QuarterCarSimConfig {
    fn default() -> Self {
        let plant = QuarterCarConfig::default();
        let zeta_max = plant.damping_ratio(12_000.0);
        Self {
            plant,
            damper: DamperConfig::Ideal(crate::IdealDamperConfig { zeta_max, ..Default::default() }),
            sensors: SensorsConfig::ideal(),
            excitation: Excitation::Sine { amplitude_m: 0.1, freq_hz: 1.0 },
            period_ns: 500_000,
            physics_step_ns: 50_000,
            seed: 1,
            initial_stroke_m: 0.0,
            initial_stroke_velocity_mps: 0.0,
            initial_tyre_deflection_m: 0.0,
            initial_tyre_deflection_velocity_mps: 0.0,
        }
    }
}

impl QuarterCarSimConfig {
    /// Check every field; the first problem found is returned, naming its parameter.
    pub fn validate(&self) -> Result<(), SimError> {
        // Timing, damper, sensors and excitation obey the bed's rules: check them through a bed
        // config with the same sections, so the messages name the same keys.
        let bed = SimConfig {
            damper: self.damper.clone(),
            sensors: self.sensors.clone(),
            excitation: self.excitation.clone(),
            period_ns: self.period_ns,
            physics_step_ns: self.physics_step_ns,
            seed: self.seed,
            ..SimConfig::default()
        };
        bed.validate()?;
        self.plant.validate()?;
        finite("initial_stroke_m", self.initial_stroke_m)?;
        finite("initial_stroke_velocity_mps", self.initial_stroke_velocity_mps)?;
        finite("initial_tyre_deflection_m", self.initial_tyre_deflection_m)?;
        finite("initial_tyre_deflection_velocity_mps", self.initial_tyre_deflection_velocity_mps)
    }

    /// Physics sub-steps per control period (valid configs only).
    pub fn substeps(&self) -> u64 {
        self.period_ns / self.physics_step_ns.max(1)
    }
}

/// The exact state of the simulated quarter car at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct QuarterCarTruth {
    /// Time, s.
    pub t_s: f64,
    /// Road displacement y, m.
    pub y: f64,
    /// Road velocity y', m/s.
    pub v_road: f64,
    /// Road acceleration y'', m/s^2.
    pub a_road: f64,
    /// Stroke x_b - x_w (relative displacement across the damper), m.
    pub stroke: f64,
    /// Stroke velocity x_b' - x_w', m/s.
    pub v_stroke: f64,
    /// Tyre deflection x_w - y, m.
    pub tyre_deflection: f64,
    /// Sprung mass absolute displacement x_b, m.
    pub x_sprung: f64,
    /// Sprung mass absolute velocity x_b', m/s.
    pub v_sprung: f64,
    /// Sprung mass absolute acceleration x_b'', m/s^2.
    pub a_sprung: f64,
    /// Unsprung mass absolute displacement x_w, m.
    pub x_unsprung: f64,
    /// Unsprung mass absolute velocity x_w', m/s.
    pub v_unsprung: f64,
    /// Unsprung mass absolute acceleration x_w'', m/s^2.
    pub a_unsprung: f64,
    /// Damper force, N (> 0 opposes a positive stroke velocity).
    pub force: f64,
    /// Current out of the driver (ideal damper: the applied command), A.
    pub current: f64,
    /// Effective damping ratio c / (2 m_b w_b) (ideal damper); NaN for the MR models.
    pub zeta: f64,
}

/// The simulated quarter car.
#[derive(Debug, Clone)]
pub struct QuarterCarRig {
    cfg: QuarterCarSimConfig,
    car: QuarterCar,
    damper: Damper,
    drive: BaseDrive,
    sensors: Sensors,
    /// y'' at the 2N+1 RK4 evaluation points of the period being integrated.
    acc: Vec<f64>,
    /// Road motion at the current time.
    road: BaseMotion,
    /// Damper force at the current state, N.
    force: f64,
    time_ns: u64,
    /// When the current excitation started, ns.
    exc_t0_ns: u64,
}

impl QuarterCarRig {
    /// Validate `cfg` and build the car at t = 0 with the damper at 0 A.
    pub fn new(cfg: &QuarterCarSimConfig) -> Result<QuarterCarRig, SimError> {
        cfg.validate()?;
        let n_sub = cfg.substeps() as usize;
        let h = cfg.physics_step_ns as f64 * 1e-9;
        let car = QuarterCar::new(
            &cfg.plant,
            (cfg.initial_stroke_m, cfg.initial_stroke_velocity_mps),
            (cfg.initial_tyre_deflection_m, cfg.initial_tyre_deflection_velocity_mps),
            h,
            n_sub,
        );
        // The ideal damper's zeta is referred to the sprung mass and w_b, as the thesis's is.
        let mut damper = Damper::new(&cfg.damper, cfg.plant.sprung_mass_kg, cfg.plant.omega_b(), h);
        damper.set_command(0.0);
        let road = cfg.excitation.motion(0.0);
        let force = damper.force_now(car.r, car.vr);
        let (a_sprung, a_unsprung) = car.accels(car.r, car.q, car.vq, force);
        let initial = Physical { a_base: a_unsprung, a_mass: a_sprung, x_rel: car.r, force };
        let sensors = Sensors::new(&cfg.sensors, cfg.seed, cfg.period_ns as f64 * 1e-9, h, initial);
        Ok(QuarterCarRig {
            cfg: cfg.clone(),
            car,
            damper,
            drive: BaseDrive::new(&cfg.excitation, cfg.period_ns, cfg.physics_step_ns),
            sensors,
            acc: vec![0.0; 2 * n_sub + 1],
            road,
            force,
            time_ns: 0,
            exc_t0_ns: 0,
        })
    }

    /// The exact state at the current time (the time of the last or next sample).
    pub fn truth(&self) -> QuarterCarTruth {
        let c = &self.car;
        let (a_sprung, a_unsprung) = c.accels(c.r, c.q, c.vq, self.force);
        let (x_unsprung, v_unsprung) = (c.q + self.road.y, c.vq + self.road.v);
        QuarterCarTruth {
            t_s: self.time_ns as f64 * 1e-9,
            y: self.road.y,
            v_road: self.road.v,
            a_road: self.road.a,
            stroke: c.r,
            v_stroke: c.vr,
            tyre_deflection: c.q,
            x_sprung: c.r + x_unsprung,
            v_sprung: c.vr + v_unsprung,
            a_sprung,
            x_unsprung,
            v_unsprung,
            a_unsprung,
            force: self.force,
            current: self.damper.current(),
            zeta: self.damper.zeta(),
        }
    }

    /// The exact state in the bed's terms, taking the damper's lower end (the unsprung mass) for the
    /// base: `y`, `v_base`, `a_base` are x_w, x_w', x_w''; `x_rel`, `v_rel` the stroke and its rate;
    /// `a_mass` x_b''. What the 1-DOF laws' "true states" are on the car (x_b' = v_rel + v_base).
    pub fn bed_truth(&self) -> Truth {
        let t = self.truth();
        Truth {
            t_s: t.t_s,
            y: t.x_unsprung,
            v_base: t.v_unsprung,
            a_base: t.a_unsprung,
            x_rel: t.stroke,
            v_rel: t.v_stroke,
            a_mass: t.a_sprung,
            force: t.force,
            current: t.current,
            zeta: t.zeta,
        }
    }

    /// Build everything [`QuarterCarRig::swap_excitation`] needs for `e` ahead of time (this
    /// allocates; the swap does not), as [`crate::SimRig::prepare_excitation`] does: a prepared
    /// excitation depends only on the timing, so one prepared by a `SimRig` of the same `period_ns`
    /// and `physics_step_ns` serves too.
    pub fn prepare_excitation(&self, e: Excitation) -> Result<PreparedExcitation, SimError> {
        PreparedExcitation::new(e, self.cfg.period_ns, self.cfg.physics_step_ns)
    }

    /// Switch the road to a prepared excitation now, keeping the time; its clock starts at 0 now.
    /// Like the bed (which keeps x_r and the mass's absolute velocity), the springs see no jump
    /// (stroke and tyre deflection are kept) and neither mass changes speed (x_w' kept, so a jump in
    /// road velocity shows in the tyre deflection rate). `p` receives the old excitation. Allocates
    /// nothing.
    pub fn swap_excitation(&mut self, p: &mut PreparedExcitation) {
        std::mem::swap(&mut self.drive, &mut p.drive);
        std::mem::swap(&mut self.cfg.excitation, &mut p.excitation);
        p.base = self.road;
        let road = self.drive.excitation().motion(0.0);
        self.car.vq += self.road.v - road.v;
        self.road = road;
        self.force = self.damper.force_now(self.car.r, self.car.vr);
        self.exc_t0_ns = self.time_ns;
    }

    /// Time on the current excitation's clock, s.
    pub fn excitation_time_s(&self) -> f64 {
        self.time_ns.wrapping_sub(self.exc_t0_ns) as f64 * 1e-9
    }

    /// Current time, ns since start.
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// The damper's effective current now (after driver and field lag), A; for the ideal damper the
    /// current equivalent of its lagged zeta.
    pub fn effective_current(&self) -> f64 {
        self.damper.effective_current()
    }

    /// The configuration the rig runs.
    pub fn config(&self) -> &QuarterCarSimConfig {
        &self.cfg
    }
}

impl Rig for QuarterCarRig {
    /// Sample every sensor at the current time (see the module docs for what each signal measures).
    #[inline]
    fn read(&mut self) -> Result<Sample, HalError> {
        let c = &self.car;
        let (a_sprung, a_unsprung) = c.accels(c.r, c.q, c.vq, self.force);
        // The sensor chain's first accelerometer (with the sub-step bandwidth pole) is the axle's.
        let phys = Physical { a_base: a_unsprung, a_mass: a_sprung, x_rel: c.r, force: self.force };
        let [a_unsprung, a_mass, x_rel, force] = self.sensors.read(phys);
        let a_base = self.sensors.read_extra_accel(self.road.a);
        Ok(Sample { t_ns: self.time_ns, a_base, a_mass, x_rel, force, a_unsprung, frame: None })
    }

    /// Hold `cmd.current` for one period and advance the car by exactly `period_ns`.
    #[inline]
    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        let i = if cmd.current.is_finite() && cmd.current > 0.0 { cmd.current } else { 0.0 };
        self.damper.set_command(i);
        let t0 = self.time_ns.wrapping_sub(self.exc_t0_ns);
        self.time_ns = self.time_ns.wrapping_add(self.cfg.period_ns);
        self.road = self.drive.fill(t0, &mut self.acc);
        let (car, acc, mb) = (&mut self.car, &self.acc, self.cfg.plant.sprung_mass_kg);
        let poles = &mut self.sensors.poles;
        self.force = match (&mut self.damper, self.sensors.ideal) {
            (Damper::Ideal(d), true) => car.advance(&mut IdealStages::new(d, mb), acc, &mut NoSink),
            (Damper::Ideal(d), false) => car.advance(&mut IdealStages::new(d, mb), acc, poles),
            (Damper::Mr(d), true) => car.advance(&mut MrStages::new(d), acc, &mut NoSink),
            (Damper::Mr(d), false) => car.advance(&mut MrStages::new(d), acc, poles),
            (Damper::BoucWen(d), true) => car.advance(d, acc, &mut NoSink),
            (Damper::BoucWen(d), false) => car.advance(d, acc, poles),
        };
        Ok(())
    }

    fn period_ns(&self) -> u64 {
        self.cfg.period_ns
    }
}

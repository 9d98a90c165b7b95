//! The configured rig behind [`hal::Rig`]: an enum over the backends (the simulated bed or quarter
//! car, comedi, CAN), the sim-only stall hook of the overrun tests, and [`Backend::skip`] for missed
//! deadlines.

use controllers::estimator::truth_states;
use controllers::States;
use hal::{Command, HalError, Rig, Sample};
use sim_hal::{
    Excitation, FaultTransition, PreparedExcitation, QuarterCarRig, SensorsConfig, SimConfig, SimError, SimModel,
    SimRig, Truth,
};

use crate::config::{BackendKind, ConfigError, DaemonConfig, StallConfig};
use crate::cycle::SignSource;
use crate::events::EventKind;

/// The rig the daemon drives.
pub enum Backend {
    /// The simulated test bed or quarter car (`[sim] model`).
    Sim(Box<SimBackend>),
    /// A comedi DAQ (`[comedi]`).
    Comedi(Box<crate::comedi_backend::ComediBackend>),
    /// SocketCAN nodes described by a DBC file (`[can]`, docs/can.md).
    Can(Box<crate::can::CanBackend>),
}

impl std::fmt::Debug for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.kind())
    }
}

impl Backend {
    /// Build the backend `cfg` describes (no hardware is touched: a real backend opens its devices in
    /// [`Backend::open`]).
    pub fn new(cfg: &DaemonConfig) -> Result<Backend, ConfigError> {
        if cfg.backend.kind != BackendKind::Sim && cfg.cycle.signs == SignSource::Truth {
            return Err(ConfigError::field(
                "cycle.signs",
                "truth",
                "needs the sim backend: a real rig has no true states; use \"estimator\"",
            ));
        }
        match cfg.backend.kind {
            BackendKind::Sim => {
                let rig = SimPlant::new(&cfg.sim).map_err(|e| match e {
                    sim_hal::SimError::Param { param, value, allowed } => {
                        ConfigError::Field { field: format!("sim.{param}"), value, allowed }
                    }
                })?;
                Ok(Backend::Sim(Box::new(SimBackend::new(rig, &cfg.test.stalls, cfg.cycle.signs))))
            }
            BackendKind::Comedi => {
                let spec = cfg.comedi.to_spec(&cfg.cycle.limits)?;
                Ok(Backend::Comedi(Box::new(crate::comedi_backend::ComediBackend::new(spec))))
            }
            BackendKind::Can => Ok(Backend::Can(Box::new(crate::can::CanBackend::new(cfg)?))),
        }
    }

    /// Open devices (nothing for the sim; the comedi DAQ is opened, checked against the config and
    /// given the fail-safe current). Called by the runner, never by `check-config`.
    pub fn open(&mut self) -> anyhow::Result<()> {
        match self {
            Backend::Sim(_) => Ok(()),
            Backend::Comedi(c) => Ok(c.open()?),
            Backend::Can(c) => Ok(c.open()?),
        }
    }

    /// The backend's name as in config.
    pub fn kind(&self) -> &'static str {
        match self {
            Backend::Sim(_) => "sim",
            Backend::Comedi(_) => "comedi",
            Backend::Can(_) => "can",
        }
    }

    /// True when the world is simulated (time advances only through `write` and `skip`).
    pub fn is_simulated(&self) -> bool {
        matches!(self, Backend::Sim(_))
    }

    /// The runner skipped `periods` deadlines. A simulated rig advances its plant by as many periods
    /// holding the last command, so simulated time stays on the deadline grid; a real rig does nothing
    /// (the world moved on by itself).
    #[inline]
    pub fn skip(&mut self, periods: u64) {
        match self {
            Backend::Sim(s) => s.skip(periods),
            // The world moved on by itself; only the sample the last write took is now old.
            Backend::Comedi(c) => c.skip(),
            // The nodes sample on the next SYNC by themselves.
            Backend::Can(_) => {}
        }
    }

    /// The plant's true states at the last sample, for `cycle.signs = "truth"` (sim only; `None` else).
    #[inline]
    pub fn truth_states(&self, t_ns: u64) -> Option<States> {
        match self {
            Backend::Sim(s) if s.signs == SignSource::Truth => {
                // On the quarter car the truth's base is the unsprung mass: x_b' = stroke rate + x_w'.
                let t = s.rig.truth();
                Some(truth_states(t_ns, t.x_rel, t.v_rel, t.v_rel + t.v_base, t.v_base).with_a_mass(t.a_mass))
            }
            Backend::Sim(_) | Backend::Comedi(_) | Backend::Can(_) => None,
        }
    }

    /// Make excitation `e` ready for an allocation-free switch at a cycle boundary. A simulated rig
    /// prepares its base (road) drive; a real rig will generate `e` as its shaker drive output.
    pub fn prepare_excitation(&self, e: &Excitation) -> Result<PreparedExcitation, SimError> {
        match self {
            Backend::Sim(s) => s.rig.prepare_excitation(e.clone()),
            Backend::Can(c) => c.prepare_excitation(e),
            Backend::Comedi(_) => Err(SimError::Param {
                param: "excitation".into(),
                value: format!("{e:?}"),
                allowed: "the comedi backend has no excitation generator: its shaker drive (comedi.shaker) \
                          follows hal::Command::shaker; run experiments with excitations on the sim backend"
                    .into(),
            }),
        }
    }

    /// What prepares excitations, for the control thread, which builds a plan off the RT thread while
    /// the backend runs: a copy of the sim rig (or of the CAN backend's drive generator) and the
    /// excitation running now (what a plan started from the socket returns to). None for comedi,
    /// whose shaker drive has no generator. For the quarter car the copy is a bed of the car's timing:
    /// a prepared excitation depends on nothing else.
    pub fn excitation_preparer(&self) -> Option<(SimRig, Excitation)> {
        match self {
            Backend::Sim(s) => Some(s.rig.preparer()),
            Backend::Can(c) => c.drive_excitation().map(|e| (c.drive_generator().clone(), e.clone())),
            Backend::Comedi(_) => None,
        }
    }

    /// Switch to a prepared excitation now (`p` receives the old one). Allocates nothing.
    #[inline]
    pub fn switch_excitation(&mut self, p: &mut PreparedExcitation) {
        match self {
            Backend::Sim(s) => s.rig.swap_excitation(p),
            // prepare_excitation refuses, so no schedule holds a prepared excitation for it.
            Backend::Comedi(_) => {}
            Backend::Can(c) => c.switch_excitation(p),
        }
    }

    /// The next event of the backend itself, for the log: a start or end of an injected fault (sim
    /// fault schedule), or the CAN interface opened again after it vanished.
    #[inline]
    pub fn take_fault_event(&mut self) -> Option<EventKind> {
        match self {
            Backend::Sim(s) => s.rig.take_fault_transition().map(|t| EventKind::Fault {
                index: t.index as u32,
                kind: t.kind.name(),
                signal: t.signal.name(),
                start: t.start,
            }),
            Backend::Can(c) => c.take_reopened(),
            Backend::Comedi(_) => None,
        }
    }

    /// The simulated time, ns (sim only).
    pub fn sim_time_ns(&self) -> Option<u64> {
        match self {
            Backend::Sim(s) => Some(s.rig.time_ns()),
            Backend::Comedi(_) | Backend::Can(_) => None,
        }
    }

    /// The CAN backend's frame and error counts (`None` for the other backends).
    pub fn can_counters(&self) -> Option<hal::can::CanCounters> {
        match self {
            Backend::Can(c) => Some(c.rig().counters()),
            Backend::Sim(_) | Backend::Comedi(_) => None,
        }
    }

    /// The last command written (the fail-safe current before the first write), A.
    pub fn last_command_a(&self) -> f64 {
        match self {
            Backend::Sim(s) => s.last.current,
            Backend::Comedi(c) => c.last_command_a(),
            Backend::Can(c) => c.last().current,
        }
    }
}

impl Rig for Backend {
    #[inline]
    fn read(&mut self) -> Result<Sample, HalError> {
        match self {
            Backend::Sim(s) => s.read(),
            Backend::Comedi(c) => c.read(),
            Backend::Can(c) => c.read(),
        }
    }

    #[inline]
    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        match self {
            Backend::Sim(s) => s.write(cmd),
            Backend::Comedi(c) => c.write(cmd),
            Backend::Can(c) => c.write(cmd),
        }
    }

    fn period_ns(&self) -> u64 {
        match self {
            Backend::Sim(s) => s.rig.period_ns(),
            Backend::Comedi(c) => c.spec().period_ns,
            Backend::Can(c) => c.period_ns(),
        }
    }
}

/// The simulated plant `[sim] model` selects.
// The bed stays inline: it is the RT path's common case, and only one plant exists per run.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum SimPlant {
    /// The 1-DOF test bed.
    Bed(SimRig),
    /// The 2-DOF quarter car, and a bed of its timing that prepares its excitations for the control
    /// thread (whose plan builder takes a [`SimRig`]).
    QuarterCar(Box<QuarterCarRig>, Box<SimRig>),
}

impl SimPlant {
    /// Validate `cfg` and build the plant its `model` names.
    pub fn new(cfg: &SimConfig) -> Result<SimPlant, SimError> {
        match cfg.model {
            SimModel::Bed => Ok(SimPlant::Bed(SimRig::new(cfg)?)),
            SimModel::QuarterCar => {
                // The car-specific checks (faults refused, plant keys) name `sim.*` keys.
                cfg.validate()?;
                let car = QuarterCarRig::new(&cfg.quarter_car_config())?;
                let timing = SimConfig {
                    period_ns: cfg.period_ns,
                    physics_step_ns: cfg.physics_step_ns,
                    excitation: cfg.excitation.clone(),
                    sensors: SensorsConfig::ideal(),
                    ..SimConfig::default()
                };
                Ok(SimPlant::QuarterCar(Box::new(car), Box::new(SimRig::new(&timing)?)))
            }
        }
    }

    /// The exact state at the current time, in the bed's terms (the car's "base" is the unsprung
    /// mass, see [`QuarterCarRig::bed_truth`]).
    pub fn truth(&self) -> Truth {
        match self {
            SimPlant::Bed(r) => r.truth(),
            SimPlant::QuarterCar(c, _) => c.bed_truth(),
        }
    }

    /// The quarter car, when that is the plant.
    pub fn quarter_car(&self) -> Option<&QuarterCarRig> {
        match self {
            SimPlant::Bed(_) => None,
            SimPlant::QuarterCar(c, _) => Some(c),
        }
    }

    /// The excitation (base or road motion) running now.
    pub fn excitation(&self) -> &Excitation {
        match self {
            SimPlant::Bed(r) => &r.config().excitation,
            SimPlant::QuarterCar(c, _) => &c.config().excitation,
        }
    }

    /// Current time, ns since start.
    pub fn time_ns(&self) -> u64 {
        match self {
            SimPlant::Bed(r) => r.time_ns(),
            SimPlant::QuarterCar(c, _) => c.time_ns(),
        }
    }

    /// Make `e` ready for [`SimPlant::swap_excitation`] (allocates).
    pub fn prepare_excitation(&self, e: Excitation) -> Result<PreparedExcitation, SimError> {
        match self {
            SimPlant::Bed(r) => r.prepare_excitation(e),
            SimPlant::QuarterCar(c, _) => c.prepare_excitation(e),
        }
    }

    /// Switch to a prepared excitation now (`p` receives the old one). Allocates nothing.
    #[inline]
    pub fn swap_excitation(&mut self, p: &mut PreparedExcitation) {
        match self {
            SimPlant::Bed(r) => r.swap_excitation(p),
            SimPlant::QuarterCar(c, _) => c.swap_excitation(p),
        }
    }

    /// Switch to excitation `e` now (allocates: between cycles only).
    pub fn set_excitation(&mut self, e: Excitation) -> Result<(), SimError> {
        match self {
            SimPlant::Bed(r) => r.set_excitation(e),
            SimPlant::QuarterCar(c, _) => {
                let mut p = c.prepare_excitation(e)?;
                c.swap_excitation(&mut p);
                Ok(())
            }
        }
    }

    /// What prepares excitations off the RT thread, and the excitation running now.
    pub fn preparer(&self) -> (SimRig, Excitation) {
        match self {
            SimPlant::Bed(r) => (r.clone(), r.config().excitation.clone()),
            SimPlant::QuarterCar(c, timing) => ((**timing).clone(), c.config().excitation.clone()),
        }
    }

    /// The next fault start or end (the quarter car has no fault schedule).
    #[inline]
    pub fn take_fault_transition(&mut self) -> Option<FaultTransition> {
        match self {
            SimPlant::Bed(r) => r.take_fault_transition(),
            SimPlant::QuarterCar(..) => None,
        }
    }
}

impl Rig for SimPlant {
    #[inline]
    fn read(&mut self) -> Result<Sample, HalError> {
        match self {
            SimPlant::Bed(r) => r.read(),
            SimPlant::QuarterCar(c, _) => c.read(),
        }
    }

    #[inline]
    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        match self {
            SimPlant::Bed(r) => r.write(cmd),
            SimPlant::QuarterCar(c, _) => c.write(cmd),
        }
    }

    fn period_ns(&self) -> u64 {
        match self {
            SimPlant::Bed(r) => r.period_ns(),
            SimPlant::QuarterCar(c, _) => c.period_ns(),
        }
    }
}

/// The simulated rig with the `[test] stalls` hook and the last command held for [`Backend::skip`].
pub struct SimBackend {
    rig: SimPlant,
    last: Command,
    /// Periods the plant has advanced: equal to the deadline index k of the next read.
    periods: u64,
    stalls: Vec<StallConfig>,
    next_stall: usize,
    signs: SignSource,
    stalls_fired: u64,
}

impl SimBackend {
    fn new(rig: SimPlant, stalls: &[StallConfig], signs: SignSource) -> SimBackend {
        let mut stalls = stalls.to_vec();
        stalls.sort_by_key(|s| s.at_cycle);
        SimBackend { rig, last: Command::default(), periods: 0, stalls, next_stall: 0, signs, stalls_fired: 0 }
    }

    /// The simulated rig.
    pub fn rig(&self) -> &SimPlant {
        &self.rig
    }

    /// Stalls that have fired so far.
    pub fn stalls_fired(&self) -> u64 {
        self.stalls_fired
    }

    #[inline]
    fn read(&mut self) -> Result<Sample, HalError> {
        // Stalls whose cycle was skipped by an earlier overrun never fire.
        while self.next_stall < self.stalls.len() && self.stalls[self.next_stall].at_cycle < self.periods {
            self.next_stall += 1;
        }
        if let Some(s) = self.stalls.get(self.next_stall) {
            if s.at_cycle == self.periods {
                self.next_stall += 1;
                self.stalls_fired += 1;
                crate::rt::clock::sleep_ns(s.periods.saturating_mul(self.rig.period_ns()));
            }
        }
        self.rig.read()
    }

    #[inline]
    fn write(&mut self, cmd: &Command) -> Result<(), HalError> {
        self.last = *cmd;
        self.periods += 1;
        self.rig.write(cmd)
    }

    #[inline]
    fn skip(&mut self, periods: u64) {
        let hold = self.last;
        for _ in 0..periods {
            // The sim cannot fail a write.
            let _ = self.rig.write(&hold);
        }
        self.periods += periods;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skip_keeps_sim_time_on_the_grid() {
        let cfg = DaemonConfig::default();
        let mut b = Backend::new(&cfg).unwrap();
        let t = b.period_ns();
        b.read().unwrap();
        b.write(&Command { current: 0.2, shaker: None }).unwrap();
        b.skip(3);
        assert_eq!(b.sim_time_ns(), Some(4 * t));
        assert_eq!(b.read().unwrap().t_ns, 4 * t);
        assert_eq!(b.last_command_a(), 0.2);
        let Backend::Sim(s) = &b else { panic!("a sim backend") };
        assert!((s.rig().truth().current - 0.2).abs() < 0.2, "the held command drives the damper");
    }

    #[test]
    fn stalls_fire_at_their_cycle_only() {
        let mut cfg = DaemonConfig::default();
        cfg.sim.period_ns = 1_000_000;
        cfg.sim.physics_step_ns = 100_000;
        cfg.test.stalls = vec![StallConfig { at_cycle: 2, periods: 1 }, StallConfig { at_cycle: 4, periods: 1 }];
        let mut b = Backend::new(&cfg).unwrap();
        let cmd = Command::default();
        let mut took = Vec::new();
        for k in 0..6 {
            let t = crate::rt::clock::now_ns();
            b.read().unwrap();
            took.push((k, crate::rt::clock::now_ns() - t));
            b.write(&cmd).unwrap();
            if k == 2 {
                b.skip(2); // skips cycles 3 and 4: the stall at 4 never fires
            }
        }
        let Backend::Sim(s) = &b else { panic!("a sim backend") };
        assert_eq!(s.stalls_fired(), 1);
        assert!(took[2].1 >= 1_000_000, "{took:?}");
    }

    /// The shipped quarter-car config with `extra` appended.
    fn car_config(extra: &str) -> Result<DaemonConfig, ConfigError> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/quarter-car.toml");
        let text = std::fs::read_to_string(&path).unwrap();
        let cfg = DaemonConfig::parse(&format!("{text}\n{extra}"), &path)?;
        cfg.validate().map(|()| cfg)
    }

    fn car_error(extra: &str) -> String {
        car_config(extra).expect_err("a bad quarter-car config").to_string()
    }

    #[test]
    fn quarter_car_config_errors_name_the_key_and_the_fix() {
        let e = car_error("[[sim.faults]]\nat_s = 1.0\nkind = \"dropout\"\nsignal = \"a-mass\"\n");
        assert!(e.starts_with("sim.faults = [1 fault(s)]: fault injection is not implemented"), "{e}");
        assert!(e.contains("model = \"bed\""), "{e}");
        let e = car_error("[sim.random_faults]\nseed = 3\ncount = 2\nfrom_s = 1.0\nto_s = 2.0\nmax_duration_s = 0.1\n");
        assert!(e.starts_with("sim.random_faults = "), "{e}");
        let e = car_error("[sim.plant]\nmass_kg = 10.0\n");
        assert!(
            e.starts_with("sim.plant = [sim.plant]: is the 1-DOF bed's plant") && e.contains("[sim.quarter_car]"),
            "{e}"
        );
        let text = std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/quarter-car.toml"),
        )
        .unwrap();
        let bad = |from: &str, to: &str| {
            assert!(text.contains(from));
            let t = text.replace(from, to);
            DaemonConfig::parse(&t, std::path::Path::new("car.toml"))
                .and_then(|c| c.validate())
                .unwrap_err()
                .to_string()
        };
        let e =
            bad("preset = \"quarter-car-table17\"", "preset = \"quarter-car-table17\"\ntyre_stiffness_n_per_m = -1.0");
        assert!(e.starts_with("sim.quarter_car.tyre_stiffness_n_per_m = -1: must be finite and > 0"), "{e}");
        let e = bad("preset = \"quarter-car-table17\"", "preset = \"quarter-car-table17\"\nwheel_kg = 30.0");
        assert!(e.starts_with("car.toml:") && e.contains("wheel_kg"), "{e}");
        let e = bad("model = \"quarter-car\"", "model = \"half-car\"");
        assert!(e.contains("half-car") && e.contains("quarter-car") && e.contains("bed"), "{e}");
    }

    #[test]
    fn quarter_car_backend_reads_every_accelerometer_and_switches_roads() {
        let cfg = car_config("").unwrap();
        let mut b = Backend::new(&cfg).unwrap();
        let Backend::Sim(s) = &b else { panic!("a sim backend") };
        assert!(s.rig().quarter_car().is_some());
        let (generator, running) = b.excitation_preparer().expect("the car prepares excitations");
        assert_eq!(running, cfg.sim.excitation);
        let mut p = generator.prepare_excitation(Excitation::Sine { amplitude_m: 0.05, freq_hz: 3.0 }).unwrap();
        let cmd = Command { current: 1.0, shaker: None };
        for _ in 0..400 {
            b.read().unwrap();
            b.write(&cmd).unwrap();
        }
        b.switch_excitation(&mut p);
        b.skip(3);
        assert_eq!(b.sim_time_ns(), Some(403 * 500_000));
        let sample = b.read().unwrap();
        let Backend::Sim(s) = &b else { panic!("a sim backend") };
        let car = s.rig().quarter_car().unwrap().truth();
        assert_eq!(sample.a_unsprung, hal::Signal::fresh(car.a_unsprung));
        assert_eq!(sample.a_base, hal::Signal::fresh(car.a_road));
        assert_eq!(sample.a_mass, hal::Signal::fresh(car.a_sprung));
        assert_eq!(sample.x_rel, hal::Signal::fresh(car.stroke));
        assert!(matches!(s.rig().excitation(), Excitation::Sine { freq_hz, .. } if *freq_hz == 3.0));
        // Truth states read the unsprung mass as the base: x_b' = stroke rate + x_w'.
        let Backend::Sim(s) = &mut b else { panic!("a sim backend") };
        s.signs = SignSource::Truth;
        let t = b.truth_states(sample.t_ns).unwrap();
        assert_eq!((t.v_base, t.v_mass), (car.v_unsprung, car.v_stroke + car.v_unsprung));
        assert!(b.take_fault_event().is_none());
    }
}

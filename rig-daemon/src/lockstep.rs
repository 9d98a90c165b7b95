//! The lockstep runner: the control cycle against the simulated rig (bed or quarter car) with no
//! sleeping. The rig advances
//! exactly one period per cycle, so runs are deterministic from the seed and thousands of times faster
//! than real time.

use controllers::estimator::truth_states;
use controllers::ParamError;
use hal::Rig;
use sim_hal::{SimConfig, SimError, Truth};

use crate::backend::SimPlant;
use crate::cycle::{Cycle, CycleConfig, CycleOutput, SignSource};
use crate::record::Record;

/// Errors building a lockstep run.
#[derive(Debug, thiserror::Error)]
pub enum LockstepError {
    /// A cycle parameter is out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// A simulation parameter is out of range.
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// A simulated rig and a cycle, stepped together.
pub struct Lockstep {
    rig: SimPlant,
    cycle: Cycle,
    signs: SignSource,
    k: u64,
}

/// One lockstep cycle, as handed to the observer.
pub struct Step<'a> {
    /// What the cycle decided and its record.
    pub record: &'a Record,
    /// The cycle's full output.
    pub out: &'a CycleOutput,
    /// The plant's true state at the sampling instant (the quarter car's in the bed's terms:
    /// [`sim_hal::QuarterCarRig::bed_truth`]).
    pub truth: &'a Truth,
}

impl Lockstep {
    /// Build the rig and the cycle.
    pub fn new(sim: &SimConfig, cycle: &CycleConfig) -> Result<Lockstep, LockstepError> {
        let rig = SimPlant::new(sim)?;
        let period_s = rig.period_ns() as f64 * 1e-9;
        Ok(Lockstep { rig, cycle: Cycle::new(cycle, period_s)?, signs: cycle.signs, k: 0 })
    }

    /// The simulated rig (for switching excitation or reading truth).
    pub fn rig_mut(&mut self) -> &mut SimPlant {
        &mut self.rig
    }

    /// The cycle (for switching law).
    pub fn cycle_mut(&mut self) -> &mut Cycle {
        &mut self.cycle
    }

    /// Cycles run so far.
    pub fn cycles(&self) -> u64 {
        self.k
    }

    /// Run `n` cycles, calling `observe` after each.
    #[inline]
    pub fn run(&mut self, n: u64, mut observe: impl FnMut(&Step)) {
        let law_id = self.cycle.law().kind().id();
        for _ in 0..n {
            let sample = self.rig.read().ok();
            let truth = self.rig.truth();
            let t_states = match self.signs {
                SignSource::Truth => {
                    let t_ns = sample.map_or(0, |s| s.t_ns);
                    let s = truth_states(t_ns, truth.x_rel, truth.v_rel, truth.v_rel + truth.v_base, truth.v_base);
                    Some(s.with_a_mass(truth.a_mass))
                }
                SignSource::Estimator => None,
            };
            let out = self.cycle.step(sample.as_ref(), t_states.as_ref(), None);
            let record = Record::new(self.k, sample.as_ref(), law_id, &out, None);
            // The sim rig cannot fail a write; a fault schedule would report through read().
            let _ = self.rig.write(&hal::Command { current: out.current_a, shaker: None });
            observe(&Step { record: &record, out: &out, truth: &truth });
            self.k += 1;
        }
    }
}

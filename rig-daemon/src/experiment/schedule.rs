//! A plan compiled for one run: each step's start cycle and everything it switches in, built before
//! the first cycle so that switching at a cycle boundary allocates nothing (the RT thread calls it).

use controllers::current_map::CurrentMap;
use controllers::{Law, LawKind};
use sim_hal::{Excitation, PreparedExcitation, SimError};

use super::spec::PlanSpec;
use crate::backend::Backend;
use crate::cycle::Cycle;
use crate::events::{Event, EventKind, LogMsg};
use crate::safety::LimitsConfig;

/// Why a plan cannot run with this config.
#[derive(Debug, thiserror::Error)]
#[error("experiment plan, step {index} (\"{label}\"): {message}")]
pub struct ScheduleError {
    /// Step index.
    pub index: usize,
    /// Step label.
    pub label: String,
    /// What is wrong and what to change.
    pub message: String,
}

/// What the rig returns to when a plan started from the control socket ends or is stopped: the
/// law in force before it, the config's current map and excitation (prepared, so the switch back
/// allocates nothing either).
pub struct Home {
    law: Law,
    map: CurrentMap,
    excitation: Option<PreparedExcitation>,
}

impl Home {
    /// Build the home state (off the RT thread).
    pub fn new(law: Law, map: CurrentMap, excitation: Option<PreparedExcitation>) -> Home {
        Home { law, map, excitation }
    }
}

/// What prepares an excitation for an allocation-free switch (the backend, or a copy of its generator).
pub type Prepare<'a> = dyn Fn(&Excitation) -> Result<PreparedExcitation, SimError> + 'a;

/// The compiled plan.
pub struct Schedule {
    /// Cycle of the plan's time zero (0 for a plan that starts the run; the cycle it was taken in for
    /// one started from the control socket).
    base: u64,
    starts: Vec<u64>,
    end: u64,
    home: Option<Home>,
    laws: Vec<Law>,
    maps: Vec<CurrentMap>,
    excitations: Vec<Option<PreparedExcitation>>,
    next: usize,
}

/// What applying a step changed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Applied {
    /// The step index.
    pub index: usize,
    /// The law, if it differs from the one before.
    pub law_changed: Option<LawKind>,
}

/// The cycle at which something `s` seconds after the start happens: the first at or after it.
pub fn cycle_at(s: f64, period_ns: u64) -> u64 {
    let ns = (s * 1e9).round().max(0.0) as u64;
    ns.div_ceil(period_ns.max(1))
}

impl Schedule {
    /// Compile `plan` for a run at `period_ns` under `limits`. With a backend, every excitation is
    /// prepared on it (and checked against its control rate); without (replay), excitations are skipped.
    pub fn new(
        plan: &PlanSpec,
        period_ns: u64,
        limits: &LimitsConfig,
        backend: Option<&Backend>,
    ) -> Result<Schedule, ScheduleError> {
        match backend {
            Some(b) => Self::with_preparer(plan, period_ns, limits, Some(&|e: &Excitation| b.prepare_excitation(e))),
            None => Self::with_preparer(plan, period_ns, limits, None),
        }
    }

    /// [`Schedule::new`] with what prepares the excitations given as a function (the control thread
    /// holds a copy of the backend's generator, not the backend).
    pub fn with_preparer(
        plan: &PlanSpec,
        period_ns: u64,
        limits: &LimitsConfig,
        prepare: Option<&Prepare<'_>>,
    ) -> Result<Schedule, ScheduleError> {
        let n = plan.steps.len();
        let mut s = Schedule {
            base: 0,
            home: None,
            starts: Vec::with_capacity(n),
            end: cycle_at(plan.duration_s(), period_ns),
            laws: Vec::with_capacity(n),
            maps: Vec::with_capacity(n),
            excitations: Vec::with_capacity(n),
            next: 0,
        };
        for step in &plan.steps {
            let err = |message: String| ScheduleError { index: step.index, label: step.label.clone(), message };
            s.starts.push(cycle_at(step.start_s, period_ns));
            s.laws.push(Law::new(step.law).map_err(|e| err(e.to_string()))?);
            let map = CurrentMap::new(&step.current_map).map_err(|e| err(e.to_string()))?;
            if map.i_max() > limits.i_max_a * (1.0 + 1e-12) {
                return Err(err(format!(
                    "its current map reaches {} A, above limits.i_max_a = {} A of the config; lower the plan's \
                     i_max_a or raise the limit",
                    map.i_max(),
                    limits.i_max_a
                )));
            }
            s.maps.push(map);
            let prepared = match (&step.excitation, prepare) {
                (Some(e), Some(p)) => Some(p(e).map_err(|e| err(e.to_string()))?),
                _ => None,
            };
            s.excitations.push(prepared);
        }
        Ok(s)
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.starts.len()
    }

    /// True for a plan without steps.
    pub fn is_empty(&self) -> bool {
        self.starts.is_empty()
    }

    /// Cycle at which the plan ends.
    pub fn end_cycle(&self) -> u64 {
        self.base + self.end
    }

    /// Start cycle of step `i`.
    pub fn start_cycle(&self, i: usize) -> u64 {
        self.base + self.starts[i]
    }

    /// Start the plan's clock at cycle `k` (a plan started while the loop runs). Before any step.
    #[inline]
    pub fn start_at(&mut self, k: u64) {
        self.base = k;
    }

    /// Give the plan a state to return to when it ends or is stopped ([`Schedule::go_home`]).
    pub fn with_home(mut self, home: Home) -> Schedule {
        self.home = Some(home);
        self
    }

    /// True once every step was applied and the plan's time is up at cycle `k`.
    #[inline]
    pub fn finished(&self, k: u64) -> bool {
        self.next == self.starts.len() && k >= self.end_cycle()
    }

    /// Switch back to the home state, if the plan has one (swaps only, no allocation); the law now in
    /// force if it changed.
    #[inline]
    pub fn go_home(&mut self, cycle: &mut Cycle, backend: &mut Backend) -> Option<LawKind> {
        let home = self.home.as_mut()?;
        let changed = (cycle.law().kind() != home.law.kind()).then_some(*home.law.kind());
        cycle.set_law(home.law);
        cycle.swap_current_map(&mut home.map);
        if let Some(p) = home.excitation.as_mut() {
            backend.switch_excitation(p);
        }
        self.home = None;
        changed
    }

    /// The next step to apply before cycle `k`, if one is due. Call until `None`: a deadline skip can
    /// pass several starts at once, and each is applied (and logged) in order.
    #[inline]
    pub fn due(&self, k: u64) -> Option<usize> {
        (self.next < self.starts.len() && self.base + self.starts[self.next] <= k).then_some(self.next)
    }

    /// Steps applied so far.
    pub fn applied(&self) -> usize {
        self.next
    }

    /// Apply every step due before cycle `k` (sample time `t_ns`) in order, handing what to log to
    /// `emit`: a `Step` message per step and, when the law changes, a `Params` message and a
    /// `LawChanged` event. Returns the law now in force if any step changed it. The runners' one way
    /// of switching steps; allocates nothing.
    #[inline]
    pub fn apply_due(
        &mut self,
        k: u64,
        t_ns: u64,
        cycle: &mut Cycle,
        backend: &mut Backend,
        emit: &mut impl FnMut(LogMsg),
    ) -> Option<LawKind> {
        let mut changed = None;
        while let Some(i) = self.due(k) {
            let applied = self.apply(i, cycle, Some(&mut *backend));
            emit(LogMsg::Step { index: i as u32, cycle: k, t_ns });
            if let Some(law) = applied.law_changed {
                emit(LogMsg::Params { cycle: k, t_ns, law });
                emit(LogMsg::Event(Event { cycle: k, t_ns, kind: EventKind::LawChanged(law) }));
                changed = Some(law);
            }
        }
        changed
    }

    /// Apply step `i` (the one [`Schedule::due`] returned): law and current map into the cycle, the
    /// excitation into the backend. Swaps only: allocates and frees nothing.
    #[inline]
    pub fn apply(&mut self, i: usize, cycle: &mut Cycle, backend: Option<&mut Backend>) -> Applied {
        let law = self.laws[i];
        let law_changed = (cycle.law().kind() != law.kind()).then_some(*law.kind());
        cycle.set_law(law);
        cycle.swap_current_map(&mut self.maps[i]);
        if let (Some(p), Some(b)) = (self.excitations[i].as_mut(), backend) {
            b.switch_excitation(p);
        }
        self.next = self.next.max(i + 1);
        Applied { index: i, law_changed }
    }
}

//! Basic per-step statistics, accumulated record by record.

use hal::SignalStatus;

use super::report::BasicStats;
use crate::record::Record;

/// Streaming accumulator of [`BasicStats`].
#[derive(Debug, Clone, Default)]
pub struct StatsAcc {
    n: u64,
    missing: u64,
    first_t_ns: Option<u64>,
    last_t_ns: u64,
    last_cycle: Option<u64>,
    not_fresh: [u64; 4],
    has_force: bool,
    read_failures: u64,
    i_sum: f64,
    i_min: f64,
    i_max: f64,
    fail_safe: u64,
    x: Moments,
    a: Moments,
    f: Moments,
}

#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: u64,
    sum: f64,
    sum2: f64,
    max_abs: f64,
}

impl Moments {
    fn push(&mut self, v: f64) {
        self.n += 1;
        self.sum += v;
        self.sum2 += v * v;
        self.max_abs = self.max_abs.max(v.abs());
    }
    fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.sum / self.n as f64
        }
    }
    fn rms(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum2 / self.n as f64).sqrt()
        }
    }
}

/// True when the signal's value can be used.
pub(crate) fn fresh(s: SignalStatus, v: f64) -> bool {
    s == SignalStatus::Fresh && v.is_finite()
}

impl StatsAcc {
    /// Add one record.
    pub fn push(&mut self, r: &Record) {
        if let Some(c) = self.last_cycle {
            self.missing += r.cycle.saturating_sub(c).saturating_sub(1);
        }
        self.last_cycle = Some(r.cycle);
        self.first_t_ns.get_or_insert(r.t_ns);
        self.last_t_ns = r.t_ns;
        if self.n == 0 {
            (self.i_min, self.i_max) = (r.current_a, r.current_a);
        }
        self.n += 1;
        let values = [r.a_base, r.a_mass, r.x_rel, r.force];
        self.has_force |= r.status[3] != SignalStatus::Missing;
        for (k, (&s, &v)) in r.status.iter().zip(values.iter()).enumerate() {
            self.not_fresh[k] += !fresh(s, v) as u64;
        }
        self.read_failures += r.read_failed as u64;
        self.i_sum += r.current_a;
        self.i_min = self.i_min.min(r.current_a);
        self.i_max = self.i_max.max(r.current_a);
        self.fail_safe += r.fail_safe.is_some() as u64;
        if fresh(r.status[2], r.x_rel) {
            self.x.push(r.x_rel);
        }
        if fresh(r.status[1], r.a_mass) {
            self.a.push(r.a_mass);
        }
        if fresh(r.status[3], r.force) {
            self.f.push(r.force);
        }
    }

    /// Records so far.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// True before the first record.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// True when some record had a force signal (status other than missing).
    pub fn has_force(&self) -> bool {
        self.has_force
    }

    /// The statistics; `period_s` is the control period.
    pub fn finish(&self, period_s: f64) -> BasicStats {
        let n = self.n.max(1) as f64;
        let mut not_fresh = self.not_fresh;
        if !self.has_force {
            not_fresh[3] = 0;
        }
        BasicStats {
            records: self.n,
            missing_cycles: self.missing,
            duration_s: match self.first_t_ns {
                Some(t0) => self.last_t_ns.saturating_sub(t0) as f64 * 1e-9 + period_s,
                None => 0.0,
            },
            not_fresh,
            read_failures: self.read_failures,
            mean_current_a: self.i_sum / n,
            min_current_a: self.i_min,
            max_current_a: self.i_max,
            fail_safe_share: self.fail_safe as f64 / n,
            x_rel_mean_m: self.x.mean(),
            x_rel_rms_m: self.x.rms(),
            x_rel_max_abs_m: self.x.max_abs,
            a_mass_rms_mps2: self.a.rms(),
            a_mass_max_abs_mps2: self.a.max_abs,
            force_mean_n: (self.f.n > 0).then(|| self.f.mean()),
        }
    }
}

//! A fixed-size latency histogram: no allocation after construction, O(1) record, so the RT thread can
//! keep one per measured quantity and the logger another from what it receives.
//!
//! Buckets are log-linear (HDR-style): 64 linear sub-buckets per power of two, i.e. at most 1.6 %
//! relative error on any percentile, from 0 to 2^40 ns (18 minutes). Values below zero (a clock that
//! woke early) count in bucket 0 and in `below_zero`.

/// Linear sub-buckets per power of two (2^SUB_BITS).
const SUB_BITS: u32 = 6;
const SUB: usize = 1 << SUB_BITS;
/// Powers of two covered above the first linear range.
const OCTAVES: usize = 40 - SUB_BITS as usize + 1;
/// Number of buckets.
pub const BUCKETS: usize = SUB * (OCTAVES + 1);

/// Counts of nanosecond values.
#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u64; BUCKETS]>,
    total: u64,
    below_zero: u64,
    max: i64,
    min: i64,
    sum: i128,
}

impl std::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Histogram").field("total", &self.total).field("min", &self.min).field("max", &self.max).finish()
    }
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

fn index(v: u64) -> usize {
    if v < SUB as u64 {
        return v as usize;
    }
    let msb = 63 - v.leading_zeros(); // >= SUB_BITS
    let octave = (msb - SUB_BITS + 1) as usize;
    let sub = ((v >> (msb - SUB_BITS)) as usize) & (SUB - 1);
    (octave * SUB + sub).min(BUCKETS - 1)
}

/// Lower edge of bucket `i`.
fn lower(i: usize) -> u64 {
    if i < SUB {
        return i as u64;
    }
    let (octave, sub) = (i / SUB, i % SUB);
    ((SUB + sub) as u64) << (octave - 1)
}

impl Histogram {
    /// An empty histogram (allocates its buckets once, here).
    pub fn new() -> Self {
        Self { counts: Box::new([0; BUCKETS]), total: 0, below_zero: 0, max: i64::MIN, min: i64::MAX, sum: 0 }
    }

    /// Count one value, ns.
    #[inline]
    pub fn record(&mut self, v: i64) {
        let i = if v < 0 {
            self.below_zero += 1;
            0
        } else {
            index(v as u64)
        };
        self.counts[i] += 1;
        self.total += 1;
        self.max = self.max.max(v);
        self.min = self.min.min(v);
        self.sum += v as i128;
    }

    /// Add every count of `other`.
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.total += other.total;
        self.below_zero += other.below_zero;
        self.max = self.max.max(other.max);
        self.min = self.min.min(other.min);
        self.sum += other.sum;
    }

    /// Values counted.
    pub fn count(&self) -> u64 {
        self.total
    }

    /// Values below zero.
    pub fn below_zero(&self) -> u64 {
        self.below_zero
    }

    /// Largest value, or 0 when empty.
    pub fn max(&self) -> i64 {
        if self.total == 0 {
            0
        } else {
            self.max
        }
    }

    /// Smallest value, or 0 when empty.
    pub fn min(&self) -> i64 {
        if self.total == 0 {
            0
        } else {
            self.min
        }
    }

    /// Mean, or 0 when empty.
    pub fn mean(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            self.sum as f64 / self.total as f64
        }
    }

    /// The value at quantile `q` in [0, 1] (the lower edge of its bucket, clamped to [min, max]).
    pub fn quantile(&self, q: f64) -> i64 {
        if self.total == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.total as f64).ceil() as u64).max(1);
        if rank >= self.total {
            return self.max;
        }
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                if i == 0 && self.below_zero >= rank {
                    return self.min;
                }
                return (lower(i) as i64).clamp(self.min, self.max);
            }
        }
        self.max
    }

    /// Non-empty buckets as (lower edge ns, count), for logs and plots.
    pub fn buckets(&self) -> impl Iterator<Item = (u64, u64)> + '_ {
        self.counts.iter().enumerate().filter(|(_, &c)| c > 0).map(|(i, &c)| (lower(i), c))
    }

    /// A one-line summary: p50, p99, p99.9, max in microseconds.
    pub fn summary_us(&self) -> String {
        format!(
            "p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us ({} samples)",
            self.quantile(0.5) as f64 / 1e3,
            self.quantile(0.99) as f64 / 1e3,
            self.quantile(0.999) as f64 / 1e3,
            self.max() as f64 / 1e3,
            self.total
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_monotone_and_tight() {
        let mut prev = 0;
        for v in (0..5_000_000u64).step_by(997) {
            let i = index(v);
            assert!(i >= prev, "index not monotone at {v}");
            prev = i;
            let lo = lower(i);
            assert!(lo <= v, "lower edge {lo} above {v}");
            assert!((v - lo) as f64 <= (v as f64 / SUB as f64).max(1.0), "bucket of {v} too wide: {lo}");
        }
    }

    #[test]
    fn quantiles_of_a_uniform_ramp() {
        let mut h = Histogram::new();
        for v in 1..=100_000i64 {
            h.record(v);
        }
        for (q, want) in [(0.5, 50_000.0), (0.99, 99_000.0), (0.999, 99_900.0)] {
            let got = h.quantile(q) as f64;
            assert!((got - want).abs() / want < 0.02, "q {q}: {got} vs {want}");
        }
        assert_eq!(h.max(), 100_000);
        assert_eq!(h.min(), 1);
        assert!((h.mean() - 50_000.5).abs() < 1e-6);
    }

    #[test]
    fn negative_and_huge_values() {
        let mut h = Histogram::new();
        h.record(-5);
        h.record(i64::MAX);
        assert_eq!(h.below_zero(), 1);
        assert_eq!(h.quantile(0.0), -5);
        assert_eq!(h.quantile(1.0), i64::MAX);
        let mut g = Histogram::new();
        g.merge(&h);
        assert_eq!(g.count(), 2);
        assert!(Histogram::new().summary_us().contains("0 samples"));
    }
}

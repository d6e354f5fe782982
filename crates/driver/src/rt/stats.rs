//! Latency samples in preallocated storage and their percentiles.

use serde::{Deserialize, Serialize};

/// Percentiles of a set of samples (ns), as every report prints them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile.
    pub p999: f64,
    /// Largest sample.
    pub max: f64,
    /// Number of samples.
    pub count: u64,
}

/// A fixed-capacity sample store: `record` never allocates; once full, new
/// samples are counted in `overflowed` and dropped.
#[derive(Debug, Clone)]
pub struct LatencySamples {
    values: Vec<i64>,
    overflowed: u64,
}

impl LatencySamples {
    /// Room for `capacity` samples, allocated now.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            values: Vec::with_capacity(capacity),
            overflowed: 0,
        }
    }

    /// Records one sample (ns) without allocating.
    pub fn record(&mut self, value_ns: i64) {
        if self.values.len() < self.values.capacity() {
            self.values.push(value_ns);
        } else {
            self.overflowed += 1;
        }
    }

    /// Samples dropped because the store was full.
    pub fn overflowed(&self) -> u64 {
        self.overflowed
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// True when no sample is held.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The samples held, in recording order.
    pub fn values(&self) -> &[i64] {
        &self.values
    }

    /// Percentiles (nearest-rank) of the samples held; all zero when empty.
    pub fn percentiles(&self) -> Percentiles {
        Percentiles::of(&self.values)
    }
}

impl Percentiles {
    /// Nearest-rank percentiles of `values`.
    pub fn of(values: &[i64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut sorted = values.to_vec();
        sorted.sort_unstable();
        let n = sorted.len();
        let at = |p: f64| sorted[((p * n as f64).ceil() as usize).clamp(1, n) - 1] as f64;
        Self {
            p50: at(0.50),
            p90: at(0.90),
            p99: at(0.99),
            p999: at(0.999),
            max: sorted[n - 1] as f64,
            count: n as u64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<i64> = (1..=1000).collect();
        let p = Percentiles::of(&v);
        assert_eq!(
            (p.p50, p.p90, p.p99, p.p999, p.max),
            (500.0, 900.0, 990.0, 999.0, 1000.0)
        );
        assert_eq!(p.count, 1000);
        assert_eq!(Percentiles::of(&[]).count, 0);
    }

    #[test]
    fn full_store_counts_instead_of_growing() {
        let mut s = LatencySamples::with_capacity(2);
        for v in 0..5 {
            s.record(v);
        }
        assert_eq!((s.len(), s.overflowed()), (2, 3));
    }
}

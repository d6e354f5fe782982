//! Latency statistics: an HDR histogram allocated once, recorded into without
//! allocating, and the percentiles every report prints.
//!
//! The percentiles come from `hdrhistogram` (3 significant digits: exact below
//! 2048 ns, within 0.1 % above) instead of sorting a copy of every sample:
//! a daemon's statistics then cover every cycle of a run of any length in a
//! fixed ~220 KB, where a sample store had a capacity and dropped the rest.

use hdrhistogram::Histogram;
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
    /// Largest sample (exact).
    pub max: f64,
    /// Number of samples.
    pub count: u64,
}

/// Largest value a [`LatencyHistogram`] resolves: 100 s in ns; larger
/// samples are recorded as this value and counted in
/// [`LatencyHistogram::saturated`].
pub const HIGHEST_TRACKABLE_NS: u64 = 100_000_000_000;

/// Significant decimal digits the histogram keeps.
pub const SIGNIFICANT_DIGITS: u8 = 3;

/// Latencies (ns) in an HDR histogram with a fixed range, 0 to
/// [`HIGHEST_TRACKABLE_NS`]: [`Self::new`] allocates, [`Self::record`] never does.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    histogram: Histogram<u64>,
    max_ns: i64,
    saturated: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram; its whole range is allocated now.
    pub fn new() -> Self {
        let histogram = Histogram::new_with_bounds(1, HIGHEST_TRACKABLE_NS, SIGNIFICANT_DIGITS)
            .expect("1 <= 2 * 1 <= 100 s and 3 digits are valid HDR histogram bounds");
        Self {
            histogram,
            max_ns: 0,
            saturated: 0,
        }
    }

    /// Records one sample (ns) without allocating. A negative sample counts
    /// as 0 ns, one above [`HIGHEST_TRACKABLE_NS`] as that value (counted in
    /// [`Self::saturated`]); the exact maximum is kept either way.
    pub fn record(&mut self, value_ns: i64) {
        let value = u64::try_from(value_ns).unwrap_or(0);
        if value > HIGHEST_TRACKABLE_NS {
            self.saturated += 1;
        }
        self.histogram.saturating_record(value);
        self.max_ns = self.max_ns.max(value_ns);
    }

    /// Samples recorded.
    pub fn len(&self) -> u64 {
        self.histogram.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.histogram.is_empty()
    }

    /// Samples above [`HIGHEST_TRACKABLE_NS`], recorded as that value.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// The percentiles (the highest value equivalent to the nearest-rank
    /// sample, capped at the maximum) and the exact maximum; all zero when
    /// empty.
    pub fn percentiles(&self) -> Percentiles {
        if self.is_empty() {
            return Percentiles::default();
        }
        // The highest value equivalent to a sample can lie above the exact
        // maximum: cap there, so p50 <= ... <= p999 <= max always holds.
        let max = self.max_ns as f64;
        let at = |q: f64| (self.histogram.value_at_quantile(q) as f64).min(max);
        Percentiles {
            p50: at(0.50),
            p90: at(0.90),
            p99: at(0.99),
            p999: at(0.999),
            max,
            count: self.len(),
        }
    }

    /// Counts in buckets `width_ns` wide, as (lower edge (ns), count), only
    /// the buckets that hold samples, ascending; the last bucket is the one
    /// that holds the maximum (there is no overflow bucket). Each histogram
    /// cell's count goes to the bucket of the cell's lowest value, so above
    /// 2048 ns, where a cell is wider than 1 ns (0.1 % of its value), a
    /// sample may land one bucket low. `width_ns` of 0 is taken as 1.
    pub fn buckets(&self, width_ns: u64) -> Vec<(u64, u64)> {
        let width = width_ns.max(1);
        let mut out: Vec<(u64, u64)> = Vec::new();
        for cell in self.histogram.iter_recorded() {
            let lowest = self.histogram.lowest_equivalent(cell.value_iterated_to());
            let edge = (lowest / width) * width;
            let n = cell.count_at_value();
            match out.last_mut() {
                Some(last) if last.0 == edge => last.1 += n,
                _ => out.push((edge, n)),
            }
        }
        out
    }
}

/// A fixed-capacity store of raw samples, for figures that need their order
/// (e.g. `samples_loop_rtt.csv`): `record` never allocates; once full, new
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

    /// The samples held, in a histogram (allocates; outside any cycle).
    pub fn histogram(&self) -> LatencyHistogram {
        LatencyHistogram::of(&self.values)
    }

    /// Percentiles of the samples held; all zero when empty.
    pub fn percentiles(&self) -> Percentiles {
        self.histogram().percentiles()
    }
}

impl LatencyHistogram {
    /// A histogram of `values` (ns).
    pub fn of(values: &[i64]) -> Self {
        let mut h = Self::new();
        values.iter().for_each(|&v| h.record(v));
        h
    }
}

impl Percentiles {
    /// Percentiles of `values` (ns), through a [`LatencyHistogram`].
    pub fn of(values: &[i64]) -> Self {
        LatencyHistogram::of(values).percentiles()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_exact_below_2048_ns() {
        let v: Vec<i64> = (1..=1000).collect();
        let p = Percentiles::of(&v);
        assert_eq!(
            (p.p50, p.p90, p.p99, p.p999, p.max),
            (500.0, 900.0, 990.0, 999.0, 1000.0)
        );
        assert_eq!(p.count, 1000);
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
    }

    #[test]
    fn percentiles_are_within_a_thousandth_above() {
        // 1 µs .. 10 ms in 1 µs steps: nearest rank of q is q * 10 ms.
        let v: Vec<i64> = (1..=10_000).map(|i| i * 1000).collect();
        let p = Percentiles::of(&v);
        for (got, exact) in [
            (p.p50, 5.0e6),
            (p.p90, 9.0e6),
            (p.p99, 9.9e6),
            (p.p999, 9.99e6),
        ] {
            assert!(
                got >= exact && got <= exact * 1.001,
                "{got} is not within 0.1 % above {exact}"
            );
        }
        assert_eq!(p.max, 1.0e7, "the maximum is exact");
        // A maximum inside an HDR cell: no percentile above it.
        let p = Percentiles::of(&[527_247]);
        assert_eq!((p.p50, p.p999, p.max), (527_247.0, 527_247.0, 527_247.0));
    }

    #[test]
    fn out_of_range_samples_are_clamped_and_counted() {
        let mut h = LatencyHistogram::new();
        h.record(-5);
        h.record(200_000_000_000);
        assert_eq!((h.len(), h.saturated()), (2, 1));
        let p = h.percentiles();
        assert_eq!(p.p50, 0.0, "a negative sample counts as 0 ns");
        assert_eq!(p.max, 200_000_000_000.0, "the exact maximum is kept");
    }

    #[test]
    fn buckets_cover_every_sample_without_an_overflow_bucket() {
        let h = LatencyHistogram::of(&[0, 999, 1000, 2500, 10_000_000]);
        let b = h.buckets(1000);
        assert_eq!(&b[..3], &[(0, 2), (1000, 1), (2000, 1)]);
        assert_eq!(b.len(), 4);
        let (edge, n) = b[3];
        assert_eq!(n, 1);
        assert!(
            (9_990_000..=10_000_000).contains(&edge),
            "the 10 ms sample lands in its own bucket, at {edge}"
        );
        assert_eq!(b.iter().map(|x| x.1).sum::<u64>(), 5);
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

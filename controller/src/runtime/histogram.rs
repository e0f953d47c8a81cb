//! A fixed-size, allocation-free histogram of durations in nanoseconds (wake lateness,
//! compute time), with percentiles.
//!
//! Bins, HDR-like (log-linear): every value below 128 ns has a bin of its own; above,
//! each power of two is split into 64 equal bins, so a bin is at most 1/64 (1.6 %) of
//! its lower bound wide: 2 ns wide at 128 ns, 256 ns at 20 µs, 32 µs at 2 ms. The
//! bins reach 2^43 ns (about 2.4 h); larger values land in the last bin (counted in
//! [`Histogram::saturated`]). Minimum, maximum and mean are kept exactly.
//!
//! Why this shape and not 1 µs bins: the same type holds wake lateness (tens of µs,
//! with a tail beyond milliseconds) and controller compute time (hundreds of ns), and
//! both need a constant relative resolution. Why fixed: the array lives inside the
//! struct (19 KiB), so recording is a few integer operations and an increment, never an
//! allocation, and a histogram on the loop's stack costs nothing to set up.
//!
//! Percentiles: the value of rank ⌈q·n⌉ (the smallest recorded value with at least a
//! fraction q of all values at or below it), reported as the midpoint of its bin and
//! clamped to the exact [min, max]. Values below 128 ns are therefore exact.

use core::fmt;

/// Bits of sub-bin resolution per power of two: 2^6 = 64 bins per octave.
const SUB_BITS: u32 = 6;
const SUB: usize = 1 << SUB_BITS;
/// Values below this have one bin each.
const EXACT: u64 = 2 * SUB as u64;
/// First power of two beyond the exact range (2^7 = 128).
const FIRST_OCTAVE: u32 = SUB_BITS + 1;
/// Values at or above 2^LAST_OCTAVE saturate into the last bin.
const LAST_OCTAVE: u32 = 43;
/// Number of bins.
pub const BINS: usize = EXACT as usize + (LAST_OCTAVE - FIRST_OCTAVE) as usize * SUB;

/// Bin of a value.
fn bin_of(v: u64) -> usize {
    if v < EXACT {
        return v as usize;
    }
    let m = 63 - v.leading_zeros(); // floor(log2 v) ≥ FIRST_OCTAVE
    if m >= LAST_OCTAVE {
        return BINS - 1;
    }
    let shift = m - SUB_BITS;
    let sub = (v >> shift) as usize - SUB;
    EXACT as usize + (m - FIRST_OCTAVE) as usize * SUB + sub
}

/// Lower bound and width of a bin.
fn bin_range(i: usize) -> (u64, u64) {
    if i < EXACT as usize {
        return (i as u64, 1);
    }
    let k = i - EXACT as usize;
    let m = FIRST_OCTAVE + (k / SUB) as u32;
    let shift = m - SUB_BITS;
    (((SUB + k % SUB) as u64) << shift, 1 << shift)
}

/// The percentiles a loop report prints, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Percentiles {
    pub count: u64,
    pub min: u64,
    pub mean: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

/// Durations in ns; see the module documentation for the bins.
#[derive(Clone)]
pub struct Histogram {
    counts: [u64; BINS],
    count: u64,
    sum: u128,
    min: u64,
    max: u64,
    saturated: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram::new()
    }
}

impl fmt::Debug for Histogram {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Histogram")
            .field("summary", &self.percentiles())
            .field("saturated", &self.saturated)
            .finish()
    }
}

impl Histogram {
    pub const fn new() -> Histogram {
        Histogram {
            counts: [0; BINS],
            count: 0,
            sum: 0,
            min: u64::MAX,
            max: 0,
            saturated: 0,
        }
    }

    /// Record one value, ns. Constant time, no allocation.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        let i = bin_of(ns);
        self.counts[i] += 1;
        self.count += 1;
        self.sum += u128::from(ns);
        self.min = self.min.min(ns);
        self.max = self.max.max(ns);
        if ns >> LAST_OCTAVE != 0 {
            self.saturated += 1;
        }
    }

    /// Forget everything recorded.
    pub fn clear(&mut self) {
        *self = Histogram::new();
    }

    /// Add another histogram's counts to this one.
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.count += other.count;
        self.sum += other.sum;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.saturated += other.saturated;
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Smallest recorded value (exact).
    pub fn min(&self) -> Option<u64> {
        (self.count > 0).then_some(self.min)
    }

    /// Largest recorded value (exact).
    pub fn max(&self) -> Option<u64> {
        (self.count > 0).then_some(self.max)
    }

    /// Mean of the recorded values (exact up to the final rounding down).
    pub fn mean(&self) -> Option<u64> {
        (self.count > 0).then(|| (self.sum / u128::from(self.count)) as u64)
    }

    /// Values beyond the last bin (≥ 2^43 ns).
    pub fn saturated(&self) -> u64 {
        self.saturated
    }

    /// Rank (1-based) of quantile `ppm` (parts per million) among `count` values.
    fn rank(&self, ppm: u32) -> u64 {
        let r = (u128::from(ppm.min(1_000_000)) * u128::from(self.count)).div_ceil(1_000_000);
        (r as u64).clamp(1, self.count)
    }

    /// The bin holding the value of quantile `ppm`.
    fn bin_at(&self, ppm: u32) -> Option<usize> {
        if self.count == 0 {
            return None;
        }
        let rank = self.rank(ppm);
        let mut seen = 0;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                return Some(i);
            }
        }
        Some(BINS - 1)
    }

    /// Value of the quantile `ppm` (parts per million: 990_000 is p99), ns: the midpoint
    /// of its bin, clamped to [min, max]. `None` when empty.
    pub fn quantile_ppm(&self, ppm: u32) -> Option<u64> {
        let i = self.bin_at(ppm)?;
        let (lo, width) = bin_range(i);
        Some((lo + (width - 1) / 2).clamp(self.min, self.max))
    }

    /// Value of the `p`-th percentile (`p` in percent, 99.9 for p99.9), ns.
    pub fn percentile(&self, p: f64) -> Option<u64> {
        self.quantile_ppm(percent_to_ppm(p))
    }

    /// The bin `[lo, hi)` that holds the `p`-th percentile: the true value lies in it.
    pub fn percentile_bounds(&self, p: f64) -> Option<(u64, u64)> {
        let i = self.bin_at(percent_to_ppm(p))?;
        let (lo, width) = bin_range(i);
        Some((lo, lo.saturating_add(width)))
    }

    /// p50, p90, p99, p99.9, min, mean, max; all zero when empty.
    pub fn percentiles(&self) -> Percentiles {
        if self.count == 0 {
            return Percentiles::default();
        }
        let q = |ppm| self.quantile_ppm(ppm).unwrap_or(0);
        Percentiles {
            count: self.count,
            min: self.min,
            mean: self.mean().unwrap_or(0),
            p50: q(500_000),
            p90: q(900_000),
            p99: q(990_000),
            p999: q(999_000),
            max: self.max,
        }
    }

    /// Non-empty bins as (lower bound ns, bin width ns, count), in increasing order.
    pub fn bins(&self) -> impl Iterator<Item = (u64, u64, u64)> + '_ {
        self.counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| {
                let (lo, w) = bin_range(i);
                (lo, w, c)
            })
    }
}

fn percent_to_ppm(p: f64) -> u32 {
    if p.is_nan() {
        return 500_000;
    }
    (p.clamp(0.0, 100.0) * 10_000.0).round() as u32
}

impl Percentiles {
    /// One line in µs: `n=… min … p50 … p90 … p99 … p99.9 … max … mean …`.
    pub fn line_us(&self) -> String {
        let us = |ns: u64| ns as f64 / 1000.0;
        format!(
            "n={} min {:.2} p50 {:.2} p90 {:.2} p99 {:.2} p99.9 {:.2} max {:.2} mean {:.2} µs",
            self.count,
            us(self.min),
            us(self.p50),
            us(self.p90),
            us(self.p99),
            us(self.p999),
            us(self.max),
            us(self.mean)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_cover_values_with_bounded_width() {
        let check = |v: u64| {
            let i = bin_of(v);
            let (lo, w) = bin_range(i);
            assert!(lo <= v && v < lo + w, "{v} in bin {i} [{lo}, {})", lo + w);
            assert!(w == 1 || w * 64 <= lo, "bin width {w} at {lo}");
            i
        };
        let mut last = 0;
        for v in 0..5000u64 {
            let i = check(v);
            assert!(i == last || i == last + 1, "bins are contiguous at {v}");
            last = i;
        }
        for e in 12..LAST_OCTAVE {
            let b = 1u64 << e;
            for v in [b - 1, b, b + 1, b + b / 3, 2 * b - 1] {
                check(v);
            }
        }
        assert_eq!(bin_of(u64::MAX), BINS - 1);
        assert_eq!(
            bin_range(BINS - 1).0 + bin_range(BINS - 1).1,
            1 << LAST_OCTAVE
        );
    }
}

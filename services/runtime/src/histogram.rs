//! Quantiles of durations in O(1) memory: round-trip latencies of a run,
//! per-step compute times. One type for every figure the launcher, `sim` and
//! the bench report, so a p99 means the same thing everywhere.

/// A histogram of durations in fixed buckets (`resolution_ns` wide; beyond
/// the last bucket samples are counted in it, and the exact maximum is kept).
#[derive(Debug, Clone)]
pub struct Histogram {
    buckets: Vec<u32>,
    resolution_ns: u64,
    count: u64,
    max_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    const BUCKETS: usize = 100_000;

    /// 1 µs buckets up to 100 ms: round-trip latencies.
    pub fn new() -> Self {
        Self::with_resolution(1000)
    }

    /// 100,000 buckets of `resolution_ns` (e.g. 10 ns for per-step compute,
    /// up to 1 ms).
    pub fn with_resolution(resolution_ns: u64) -> Self {
        Self { buckets: vec![0; Self::BUCKETS], resolution_ns: resolution_ns.max(1), count: 0, max_ns: 0 }
    }

    pub fn add(&mut self, ns: u64) {
        let i = ((ns / self.resolution_ns) as usize).min(Self::BUCKETS - 1);
        self.buckets[i] += 1;
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
    }

    /// Samples added.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest sample, µs.
    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1000.0
    }

    /// The q-quantile in ns: the upper edge of its bucket (the maximum if it
    /// lies beyond the last); None if empty.
    pub fn quantile_ns(&self, q: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &n) in self.buckets.iter().enumerate().take(Self::BUCKETS - 1) {
            seen += n as u64;
            if seen >= rank {
                return Some((i as u64 + 1) * self.resolution_ns);
            }
        }
        Some(self.max_ns)
    }

    /// The q-quantile in µs (see [`Histogram::quantile_ns`]).
    pub fn quantile_us(&self, q: f64) -> Option<f64> {
        self.quantile_ns(q).map(|ns| ns as f64 / 1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles() {
        let mut h = Histogram::new();
        for us in 1..=100u64 {
            h.add(us * 1000 - 500);
        }
        assert_eq!(h.quantile_us(0.5), Some(50.0));
        assert_eq!(h.quantile_us(0.99), Some(99.0));
        assert_eq!(h.quantile_us(1.0), Some(100.0));
        assert!(Histogram::new().quantile_us(0.5).is_none());
    }

    #[test]
    fn fine_resolution_and_overflow() {
        let mut h = Histogram::with_resolution(10);
        h.add(415);
        assert_eq!(h.quantile_ns(0.5), Some(420));
        h.add(5_000_000); // beyond 1 ms: the exact maximum
        assert_eq!(h.quantile_ns(1.0), Some(5_000_000));
        assert_eq!(h.count(), 2);
    }
}

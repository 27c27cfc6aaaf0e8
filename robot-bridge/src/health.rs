//! Loop health: allocation-free latency histograms and counters, summarized once a second.

pub use contract::{HealthReport, Percentiles};

/// Bucket upper bounds in microseconds: 1 us steps to 20 us, then about 12 % steps to 1 s.
const BUCKETS: usize = 128;

fn bound(i: usize) -> f64 {
    if i < 20 {
        (i + 1) as f64
    } else {
        20.0 * 1.12f64.powi((i - 19) as i32)
    }
}

/// A histogram of durations with fixed buckets; recording never allocates.
#[derive(Debug, Clone)]
pub struct Histogram {
    counts: [u64; BUCKETS],
    count: u64,
    max_us: f64,
    sum_us: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            counts: [0; BUCKETS],
            count: 0,
            max_us: 0.0,
            sum_us: 0.0,
        }
    }
}

impl Histogram {
    /// Records one duration in microseconds.
    pub fn record(&mut self, us: f64) {
        let us = if us.is_finite() { us.max(0.0) } else { 1e9 };
        let mut i = if us < 20.0 {
            us.floor() as usize
        } else {
            19 + ((us / 20.0).ln() / 1.12f64.ln()).ceil() as usize
        };
        while i + 1 < BUCKETS && us > bound(i) {
            i += 1;
        }
        self.counts[i.min(BUCKETS - 1)] += 1;
        self.count += 1;
        self.sum_us += us;
        self.max_us = self.max_us.max(us);
    }

    fn quantile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let target = (q * self.count as f64).ceil().max(1.0) as u64;
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= target {
                return bound(i).min(self.max_us);
            }
        }
        self.max_us
    }

    /// The percentiles so far.
    pub fn percentiles(&self) -> Percentiles {
        Percentiles {
            count: self.count,
            p50_us: self.quantile(0.5),
            p99_us: self.quantile(0.99),
            p999_us: self.quantile(0.999),
            max_us: self.max_us,
            mean_us: if self.count == 0 {
                0.0
            } else {
                self.sum_us / self.count as f64
            },
        }
    }

    /// Forgets everything.
    pub fn reset(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_known_data() {
        let mut h = Histogram::default();
        for i in 1..=1000 {
            h.record(i as f64 * 0.01); // 0.01 .. 10 us
        }
        let p = h.percentiles();
        assert_eq!(p.count, 1000);
        assert!((p.p50_us - 5.0).abs() <= 1.0, "{p:?}");
        assert!(p.p99_us <= 10.0 && p.p99_us >= 9.0, "{p:?}");
        assert_eq!(p.max_us, 10.0);
        h.record(5000.0);
        assert!(h.percentiles().max_us == 5000.0);
        h.reset();
        assert_eq!(h.percentiles().count, 0);
    }

    #[test]
    fn buckets_grow_monotonically() {
        for i in 1..BUCKETS {
            assert!(bound(i) > bound(i - 1));
        }
        assert!(bound(BUCKETS - 1) > 1e6, "covers a second");
    }
}

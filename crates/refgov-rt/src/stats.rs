//! Order statistics of the per-cycle timings (computed after the run, allocation allowed).

/// min, median, p99, p99.9 and max of a sample (nearest-rank percentiles), in its unit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stats {
    /// Number of values.
    pub count: usize,
    /// Smallest value.
    pub min: f64,
    /// Median (nearest rank).
    pub median: f64,
    /// 99th percentile (nearest rank).
    pub p99: f64,
    /// 99.9th percentile (nearest rank).
    pub p999: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

/// The nearest-rank percentile `p` (0..=100) of sorted data: the smallest value with at least
/// p % of the data at or below it.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    // The small shave keeps 0.999 * 1000 (= 999.0000000000001 in floating point) at rank 999.
    let rank = ((p / 100.0) * sorted.len() as f64 - 1e-9).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

impl Stats {
    /// Statistics of the values (NaN fields for an empty sample).
    pub fn of(values: impl IntoIterator<Item = f64>) -> Self {
        let mut v: Vec<f64> = values.into_iter().collect();
        v.sort_by(f64::total_cmp);
        if v.is_empty() {
            return Self {
                count: 0,
                min: f64::NAN,
                median: f64::NAN,
                p99: f64::NAN,
                p999: f64::NAN,
                max: f64::NAN,
                mean: f64::NAN,
            };
        }
        Self {
            count: v.len(),
            min: v[0],
            median: percentile(&v, 50.0),
            p99: percentile(&v, 99.0),
            p999: percentile(&v, 99.9),
            max: v[v.len() - 1],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let s = Stats::of((1..=1000).map(f64::from));
        assert_eq!(s.min, 1.0);
        assert_eq!(s.median, 500.0);
        assert_eq!(s.p99, 990.0);
        assert_eq!(s.p999, 999.0);
        assert_eq!(s.max, 1000.0);
        assert_eq!(s.count, 1000);
        assert!((s.mean - 500.5).abs() < 1e-12);
    }

    #[test]
    fn one_value_and_empty() {
        let s = Stats::of([3.0]);
        assert_eq!((s.min, s.median, s.p999, s.max), (3.0, 3.0, 3.0, 3.0));
        assert!(Stats::of([]).median.is_nan());
    }
}

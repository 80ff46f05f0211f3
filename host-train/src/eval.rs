//! Localisation errors: mean, median, 75th and 90th percentile, per trace
//! and overall.

use serde::Serialize;

/// Error statistics, metres.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Errors {
    /// Number of predictions.
    pub n: usize,
    /// Mean error.
    pub mean: f64,
    /// Median error.
    pub median: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 90th percentile.
    pub p90: f64,
}

impl Errors {
    /// Statistics of the distances between `pred` and `truth`.
    pub fn of(pred: &[[f32; 2]], truth: &[[f32; 2]]) -> Self {
        let d: Vec<f64> = pred
            .iter()
            .zip(truth)
            .map(|(p, t)| ((p[0] - t[0]) as f64).hypot((p[1] - t[1]) as f64))
            .collect();
        Self::of_distances(&d)
    }

    /// Statistics of error distances.
    pub fn of_distances(d: &[f64]) -> Self {
        Errors {
            n: d.len(),
            mean: d.iter().sum::<f64>() / d.len().max(1) as f64,
            median: percentile(d, 50.0),
            p75: percentile(d, 75.0),
            p90: percentile(d, 90.0),
        }
    }
}

/// The `p`-th percentile (0-100, linear interpolation) of `v`.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let x = p / 100.0 * (s.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (x - lo as f64)
}

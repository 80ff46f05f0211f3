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

/// How far a walk went before its estimate came within `radius` metres of
/// the truth and stayed there: the ground-truth path length, metres, up to
/// the first of the estimates (in order) after which every error is within
/// `radius`; `None` when the last is not. `truth` and `pred` pair up; points
/// without truth (NaN) are skipped.
pub fn metres_to_converge(truth: &[[f32; 2]], pred: &[[f32; 2]], radius: f64) -> Option<f64> {
    let pts: Vec<([f32; 2], [f32; 2])> = truth
        .iter()
        .zip(pred)
        .filter(|(t, _)| !t[0].is_nan())
        .map(|(t, p)| (*t, *p))
        .collect();
    let err = |(t, p): &([f32; 2], [f32; 2])| f64::from((p[0] - t[0]).hypot(p[1] - t[1]));
    let mut first = pts.len();
    while first > 0 && err(&pts[first - 1]) <= radius {
        first -= 1;
    }
    if first == pts.len() {
        return None;
    }
    Some(
        pts.windows(2)
            .take(first)
            .map(|w| f64::from((w[1].0[0] - w[0].0[0]).hypot(w[1].0[1] - w[0].0[1])))
            .sum(),
    )
}

#[cfg(test)]
mod convergence_tests {
    use super::metres_to_converge;

    #[test]
    fn counts_the_truths_path_until_the_errors_stay_small() {
        let truth: Vec<[f32; 2]> = (0..6).map(|i| [i as f32, 0.0]).collect();
        // Wrong, right, wrong again, then right to the end: from index 3.
        let pred = [
            [9.0, 0.0],
            [1.0, 0.0],
            [9.0, 0.0],
            [3.0, 1.0],
            [4.0, 0.0],
            [5.5, 0.0],
        ];
        assert_eq!(metres_to_converge(&truth, &pred, 2.0), Some(3.0));
        assert_eq!(metres_to_converge(&truth, &truth, 2.0), Some(0.0));
        let mut lost = truth.clone();
        lost[5] = [50.0, 0.0];
        assert_eq!(metres_to_converge(&truth, &lost, 2.0), None);
    }
}

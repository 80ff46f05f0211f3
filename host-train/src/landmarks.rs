//! The AMID baseline's landmarks: places where the field magnitude has a
//! local minimum or maximum along the training paths, grouped by a
//! distance-based hierarchical clustering, weak ones dropped.
//!
//! - extrema: `|m|` (independent of the device's orientation), smoothed over
//!   0.5 s, that is the largest or smallest within +-1 s;
//! - weak: within `min_deviation` standard deviations of the trace's mean
//!   magnitude (dropped);
//! - clustering: agglomerative, merging the two closest clusters (centroid
//!   distance) while they are closer than `merge_m`; a landmark is a
//!   cluster's centroid.

use crate::import::OwnedTrace;

/// Landmark finding parameters.
#[derive(Debug, Clone, Copy)]
pub struct Params {
    /// Deviation from the trace's mean |m|, in standard deviations, below
    /// which an extremum is dropped.
    pub min_deviation: f64,
    /// Clusters closer than this (metres) are merged.
    pub merge_m: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            min_deviation: 0.5,
            merge_m: 3.0,
        }
    }
}

/// The landmarks of `traces`, positions in metres.
pub fn find(traces: &[OwnedTrace], p: Params) -> Vec<[f32; 2]> {
    let mut points: Vec<[f64; 2]> = Vec::new();
    for t in traces {
        let rate = t.sample_rate_hz as usize;
        let (half_smooth, half_window) = ((rate / 4).max(1), rate.max(1));
        let mag: Vec<f64> = t
            .samples
            .iter()
            .map(|s| {
                s.mag
                    .iter()
                    .map(|v| (*v as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        let n = mag.len();
        if n < 2 * half_window + 1 {
            continue;
        }
        let smooth: Vec<f64> = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(half_smooth), (i + half_smooth + 1).min(n));
                mag[a..b].iter().sum::<f64>() / (b - a) as f64
            })
            .collect();
        let mean = smooth.iter().sum::<f64>() / n as f64;
        let sd = (smooth.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        for i in half_window..n - half_window {
            let v = smooth[i];
            let around = &smooth[i - half_window..=i + half_window];
            let is_max = around.iter().all(|&w| w <= v);
            let is_min = around.iter().all(|&w| w >= v);
            if (is_max || is_min) && (v - mean).abs() >= p.min_deviation * sd {
                if let Some(pos) = t.samples[i].position {
                    points.push([pos[0] as f64, pos[1] as f64]);
                }
            }
        }
    }
    // Agglomerative clustering on centroids.
    let mut clusters: Vec<([f64; 2], usize)> = points.into_iter().map(|p| (p, 1)).collect();
    loop {
        let mut best: Option<(f64, usize, usize)> = None;
        for i in 0..clusters.len() {
            for j in i + 1..clusters.len() {
                let d = (clusters[i].0[0] - clusters[j].0[0])
                    .hypot(clusters[i].0[1] - clusters[j].0[1]);
                if d < p.merge_m && best.is_none_or(|b| d < b.0) {
                    best = Some((d, i, j));
                }
            }
        }
        let Some((_, i, j)) = best else { break };
        let (a, b) = (clusters[i], clusters[j]);
        let n = (a.1 + b.1) as f64;
        clusters[i] = (
            [
                (a.0[0] * a.1 as f64 + b.0[0] * b.1 as f64) / n,
                (a.0[1] * a.1 as f64 + b.0[1] * b.1 as f64) / n,
            ],
            a.1 + b.1,
        );
        clusters.swap_remove(j);
    }
    let mut out: Vec<[f32; 2]> = clusters
        .into_iter()
        .map(|(c, _)| [c[0] as f32, c[1] as f32])
        .collect();
    out.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    out
}

/// The index of the landmark nearest to `p`.
pub fn nearest(landmarks: &[[f32; 2]], p: [f32; 2]) -> usize {
    let mut best = (f32::INFINITY, 0);
    for (i, l) in landmarks.iter().enumerate() {
        let d = (l[0] - p[0]).hypot(l[1] - p[1]);
        if d < best.0 {
            best = (d, i);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::import::resample::Stream;
    use magloc_shared::format::trace::{Frame, MagUnit, Sample};

    /// A walk along x at 1 m/s, 50 Hz, whose |m| peaks at x = 10 and dips
    /// at x = 30 (gaussian bumps of 10 uT over 45 uT), with a small ripple.
    fn walk() -> OwnedTrace {
        let samples = (0..2500)
            .map(|k| {
                let x = k as f32 / 50.0;
                let bump = |c: f32| (-(x - c).powi(2) / 2.0).exp();
                let m = 45.0 + 10.0 * bump(10.0) - 10.0 * bump(30.0) + 0.2 * (x * 3.0).sin();
                Sample {
                    t: x,
                    mag: [0.0, 0.0, m],
                    position: Some([x, 0.0]),
                    ..Default::default()
                }
            })
            .collect();
        OwnedTrace {
            source: "test".into(),
            recording: "walk".into(),
            device: String::new(),
            sample_rate_hz: 50.0,
            t0: 0.0,
            frame: Frame::World,
            mag_unit: MagUnit::MicroTesla,
            has_imu: false,
            has_orientation: false,
            has_position: true,
            has_pressure: false,
            origin: None,
            floor: None,
            samples,
            reference_points: Stream::default(),
        }
    }

    #[test]
    fn finds_the_strong_extrema_and_drops_the_ripple() {
        let l = find(&[walk(), walk()], Params::default());
        assert_eq!(l.len(), 2, "{l:?}");
        assert!(
            (l[0][0] - 10.0).abs() < 0.3 && (l[1][0] - 30.0).abs() < 0.3,
            "{l:?}"
        );
        assert_eq!(nearest(&l, [12.0, 1.0]), 0);
        assert_eq!(nearest(&l, [25.0, 0.0]), 1);
    }
}

//! Human-readable summaries.

use crate::import::OwnedTrace;

/// A few lines about a trace: header, span, rates, ranges.
pub fn trace_summary(t: &OwnedTrace) -> String {
    let n = t.samples.len();
    let dur = n as f64 / t.sample_rate_hz as f64;
    let with_pos = t.samples.iter().filter(|s| s.position.is_some()).count();
    let bad = t.unphysical();
    let norms: Vec<f64> = t
        .samples
        .iter()
        .filter(|s| t.field_physical(s))
        .map(|s| (s.mag.iter().map(|v| (*v as f64).powi(2)).sum::<f64>()).sqrt())
        .collect();
    let mean_norm = if norms.is_empty() {
        f64::NAN
    } else {
        norms.iter().sum::<f64>() / norms.len() as f64
    };
    let mut out = format!(
        "{} ({}, {}): {} samples at {} Hz ({:.1} s from t0 = {:.3}), frame {:?}, field {:?} (mean |m| {:.2})",
        t.recording, t.source, t.device, n, t.sample_rate_hz, dur, t.t0, t.frame, t.mag_unit, mean_norm
    );
    out.push_str(&format!(
        "\n  imu: {}, orientation: {}, positions: {} of {} samples",
        t.has_imu, t.has_orientation, with_pos, n
    ));
    if let Some(o) = t.origin {
        out.push_str(&format!(", origin {:.8},{:.8}", o.lat, o.lon));
    }
    if let Some(f) = t.floor {
        out.push_str(&format!(", floor {f}"));
    }
    let hpa: Vec<f32> = t.samples.iter().filter_map(|s| s.pressure).collect();
    if !hpa.is_empty() {
        let (lo, hi) = hpa
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &p| {
                (l.min(p), h.max(p))
            });
        out.push_str(&format!(
            "\n  pressure: {} of {n} samples, {lo:.3} to {hi:.3} hPa",
            hpa.len()
        ));
    }
    // The floors a sample, in the order walked, with their seconds.
    let mut floors: Vec<(i16, usize)> = Vec::new();
    for f in t.samples.iter().filter_map(|s| s.floor) {
        match floors.last_mut() {
            Some((g, k)) if *g == f => *k += 1,
            _ => floors.push((f, 1)),
        }
    }
    if floors.len() > 1 {
        let rate = f64::from(t.sample_rate_hz);
        let walked: Vec<String> = floors
            .iter()
            .map(|(f, k)| format!("{f} ({:.0} s)", *k as f64 / rate))
            .collect();
        out.push_str(&format!("\n  floors walked: {}", walked.join(", ")));
    }
    if bad.any() {
        out.push_str(&format!(
            "\n  unphysical readings (not a number, infinite, or outside magloc_shared::limits), which the board drops: {bad} (the mean |m| is over the rest)"
        ));
    }
    out
}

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
    if bad.any() {
        out.push_str(&format!(
            "\n  unphysical readings (not a number, infinite, or outside magloc_shared::limits), which the board drops: {bad} (the mean |m| is over the rest)"
        ));
    }
    out
}

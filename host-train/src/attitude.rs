//! Attitude on traces: the shared Mahony filter run over a recording, the
//! field rotated into the world frame, and the comparison with the phone's
//! own orientation (`magloc attitude`).

use magloc_shared::format::trace::Frame;
use magloc_shared::pipeline::attitude::{quat, tilt_and_heading_difference, Mahony, MahonyConfig};

use crate::import::OwnedTrace;

/// Runs the filter over `trace`; returns each sample's device-to-world
/// quaternion `[w, x, y, z]`. A world-frame trace gives the identity.
pub fn orientations(trace: &OwnedTrace, config: MahonyConfig, use_mag: bool) -> Vec<[f32; 4]> {
    let mut f = Mahony::new(config);
    let dt = 1.0 / trace.sample_rate_hz;
    let mut last_t = None;
    trace
        .samples
        .iter()
        .map(|s| {
            if trace.frame == Frame::World || !trace.has_imu {
                return [1.0, 0.0, 0.0, 0.0];
            }
            let step = last_t.map_or(dt, |t: f32| (s.t - t).max(1e-4));
            last_t = Some(s.t);
            if !f.is_initialised() {
                // The first reading sets tilt and heading from gravity and the field.
                f.update(s.gyro, s.acc, Some(s.mag), step);
            } else {
                f.update(s.gyro, s.acc, use_mag.then_some(s.mag), step);
            }
            let q = f.orientation();
            [q.w, q.i, q.j, q.k]
        })
        .collect()
}

/// The attitude of every sample as the board's pipeline follows it
/// (`magloc_shared::pipeline::locator`): the Mahony filter with the field
/// at every reading, each reading one period of the trace's rate after the
/// last (the board's clock), not its recorded time. What a filter that must
/// give the board's positions bit for bit runs on.
pub fn orientations_as_board(trace: &OwnedTrace, config: MahonyConfig) -> Vec<[f32; 4]> {
    if trace.frame == Frame::World || !trace.has_imu {
        return vec![[1.0, 0.0, 0.0, 0.0]; trace.samples.len()];
    }
    let mut f = Mahony::new(config);
    let dt = 1.0 / trace.sample_rate_hz;
    trace
        .samples
        .iter()
        .map(|s| {
            f.update(s.gyro, s.acc, Some(s.mag), dt);
            let q = f.orientation();
            [q.w, q.i, q.j, q.k]
        })
        .collect()
}

/// The field of every sample in the world frame (x east, y north, z up).
pub fn world_field(trace: &OwnedTrace, config: MahonyConfig) -> Vec<[f32; 3]> {
    let qs = orientations(trace, config, config.kp_mag > 0.0);
    trace
        .samples
        .iter()
        .zip(qs)
        .map(|(s, q)| magloc_shared::pipeline::attitude::rotate(quat(q), s.mag))
        .collect()
}

/// Tilt and heading differences against the trace's own orientation, degrees.
#[derive(Debug, Clone, Default)]
pub struct Comparison {
    /// Tilt differences.
    pub tilt: Vec<f64>,
    /// Absolute heading differences.
    pub heading: Vec<f64>,
}

impl Comparison {
    /// Compares the filter with the recorded orientation, skipping the first
    /// `settle` seconds.
    pub fn of(trace: &OwnedTrace, config: MahonyConfig, use_mag: bool, settle: f32) -> Self {
        let qs = orientations(trace, config, use_mag);
        let mut c = Comparison::default();
        for (s, q) in trace.samples.iter().zip(qs) {
            let Some(phone) = s.orientation else { continue };
            if s.t < settle {
                continue;
            }
            let (tilt, heading) = tilt_and_heading_difference(quat(q), quat(phone));
            c.tilt.push(tilt.to_degrees() as f64);
            c.heading.push(heading.abs().to_degrees() as f64);
        }
        c
    }

    /// Appends another comparison.
    pub fn extend(&mut self, other: Comparison) {
        self.tilt.extend(other.tilt);
        self.heading.extend(other.heading);
    }
}

/// `trace` with its device turned half a turn about its up axis, the axis
/// from this attitude filter (the code the localisers use):
/// [`OwnedTrace::turned_round`].
pub fn turned_round(trace: &OwnedTrace) -> OwnedTrace {
    trace.turned_round(&orientations(trace, MahonyConfig::default(), true))
}

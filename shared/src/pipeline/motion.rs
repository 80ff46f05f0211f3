//! Motion cues from the IMU for the recurrent model: where the device points
//! and how hard it is moving, over the last step between two windows.
//!
//! A pedestrian's phone points roughly where they walk, and the bounce of
//! their steps shows in the accelerometer; with these the GRU can carry its
//! position forward between magnetic fixes, as pedestrian dead reckoning
//! does. Computed here so that the board has exactly the same cues.

use crate::pipeline::attitude::{quat, G};
use nalgebra::Vector3;

/// Values per cue vector.
pub const CUES: usize = 4;

/// Cues of one step: `[sin h, cos h, dh, s]`, with `h` the mean heading of
/// the device's y axis over the step (radians from north, clockwise, as a
/// compass), `dh` the heading change from the step's first to its last
/// sample (radians, wrapped to (-pi, pi]), and `s` the standard deviation of
/// the specific force's magnitude over the step, in g (about 0 when still,
/// 0.1-0.3 when walking).
///
/// `orientation` and `acc` are the step's samples (device to world
/// quaternions `[w, x, y, z]`, accelerometer in m/s^2), oldest first, paired
/// up; an empty step gives zeros. The same as pushing them one by one into a
/// [`CueAccumulator`], which the board does.
pub fn cues(orientation: &[[f32; 4]], acc: &[[f32; 3]]) -> [f32; CUES] {
    let mut a = CueAccumulator::new();
    for (q, f) in orientation.iter().zip(acc) {
        a.push(*q, *f);
    }
    a.finish()
}

/// [`cues`], one sample at a time, in constant memory.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CueAccumulator {
    sin: f32,
    cos: f32,
    first: f32,
    last: f32,
    sum: f32,
    sq: f32,
    n: u32,
}

impl CueAccumulator {
    /// Nothing seen.
    pub const fn new() -> Self {
        CueAccumulator {
            sin: 0.0,
            cos: 0.0,
            first: 0.0,
            last: 0.0,
            sum: 0.0,
            sq: 0.0,
            n: 0,
        }
    }

    /// Adds one sample: the device-to-world quaternion `[w, x, y, z]` and the
    /// accelerometer reading in m/s^2.
    pub fn push(&mut self, orientation: [f32; 4], acc: [f32; 3]) {
        let y = quat(orientation) * Vector3::y();
        let h = libm::atan2f(y.x, y.y);
        self.sin += libm::sinf(h);
        self.cos += libm::cosf(h);
        if self.n == 0 {
            self.first = h;
        }
        self.last = h;
        let g = libm::sqrtf(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]) / G;
        self.sum += g;
        self.sq += g * g;
        self.n += 1;
    }

    /// The cues of what was pushed (zeros when nothing was).
    pub fn finish(&self) -> [f32; CUES] {
        if self.n == 0 {
            return [0.0; CUES];
        }
        let norm = libm::sqrtf(self.sin * self.sin + self.cos * self.cos);
        let (sin_h, cos_h) = if norm > 1e-6 {
            (self.sin / norm, self.cos / norm)
        } else {
            (0.0, 1.0)
        };
        let pi = core::f32::consts::PI;
        let mut dh = self.last - self.first;
        if dh > pi {
            dh -= 2.0 * pi;
        } else if dh <= -pi {
            dh += 2.0 * pi;
        }
        let n = self.n as f32;
        let mean = self.sum / n;
        let var = (self.sq / n - mean * mean).max(0.0);
        [sin_h, cos_h, dh, libm::sqrtf(var)]
    }

    /// Forgets what was pushed.
    pub fn clear(&mut self) {
        *self = CueAccumulator::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn q_of_yaw(compass: f32) -> [f32; 4] {
        // Device y axis at compass heading `compass` (clockwise from north):
        // a rotation about up by -compass.
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -compass);
        [q.w, q.i, q.j, q.k]
    }

    #[test]
    fn heading_change_and_stillness() {
        let o: std::vec::Vec<[f32; 4]> = (0..50).map(|k| q_of_yaw(0.5 + 0.01 * k as f32)).collect();
        let a = [[0.0, 0.0, G]; 50];
        let c = cues(&o, &a);
        assert!((c[2] - 0.49).abs() < 1e-4, "{c:?}");
        let mean = 0.5 + 0.245;
        assert!((c[0] - libm::sinf(mean)).abs() < 1e-3 && (c[1] - libm::cosf(mean)).abs() < 1e-3);
        assert!(c[3].abs() < 1e-6);
        assert_eq!(cues(&[], &[]), [0.0; CUES]);
    }

    #[test]
    fn east_is_ninety_degrees() {
        let c = cues(&[q_of_yaw(core::f32::consts::FRAC_PI_2)], &[[0.0, 0.0, G]]);
        assert!((c[0] - 1.0).abs() < 1e-5 && c[1].abs() < 1e-5, "{c:?}");
    }
}

//! Motion cues from the IMU for the recurrent model: where the device points
//! and how hard it is moving, over the last step between two windows.
//!
//! A pedestrian's phone points roughly where they walk, and the bounce of
//! their steps shows in the accelerometer; with these the GRU can carry its
//! position forward between magnetic fixes, as pedestrian dead reckoning
//! does. Computed here so that the board has exactly the same cues.

use crate::attitude::{quat, G};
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
/// quaternions `[w, x, y, z]`, accelerometer in m/s^2), oldest first; an
/// empty step gives zeros.
pub fn cues(orientation: &[[f32; 4]], acc: &[[f32; 3]]) -> [f32; CUES] {
    if orientation.is_empty() || acc.is_empty() {
        return [0.0; CUES];
    }
    let heading = |q: [f32; 4]| {
        let y = quat(q) * Vector3::y();
        libm::atan2f(y.x, y.y)
    };
    let (mut s, mut c) = (0.0f32, 0.0f32);
    for q in orientation {
        let h = heading(*q);
        s += libm::sinf(h);
        c += libm::cosf(h);
    }
    let n = libm::sqrtf(s * s + c * c);
    let (sin_h, cos_h) = if n > 1e-6 { (s / n, c / n) } else { (0.0, 1.0) };
    let mut dh = heading(orientation[orientation.len() - 1]) - heading(orientation[0]);
    let pi = core::f32::consts::PI;
    if dh > pi {
        dh -= 2.0 * pi;
    } else if dh <= -pi {
        dh += 2.0 * pi;
    }
    let mut mean = 0.0f32;
    for a in acc {
        mean += libm::sqrtf(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) / G;
    }
    mean /= acc.len() as f32;
    let mut var = 0.0f32;
    for a in acc {
        let d = libm::sqrtf(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) / G - mean;
        var += d * d;
    }
    [sin_h, cos_h, dh, libm::sqrtf(var / acc.len() as f32)]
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

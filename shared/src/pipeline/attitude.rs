//! Attitude from the IMU, and the magnetic field in the global frame.
//!
//! A Mahony filter (a nonlinear complementary filter on SO(3)): the gyroscope
//! is integrated, and the drift it accumulates is pulled back by the
//! direction of gravity (accelerometer) and, optionally, by the direction of
//! magnetic north (magnetometer), through a proportional and an integral
//! term. Why Mahony rather than Madgwick:
//!
//! - its integral term estimates the gyroscope bias, which phone gyroscopes
//!   have and basic Madgwick does not model;
//! - the magnetometer correction is applied about the vertical axis only, so
//!   indoor field anomalies (the very signal magloc localises with) can pull
//!   the heading but never tilt the attitude;
//! - it is cheap on a Cortex-M4F: one quaternion product, two cross products
//!   and one normalisation per update, no Jacobian.
//!
//! Frames: the device frame is Android's (x right, y up the screen, z out of
//! it); the world frame is Android's too, x east, y north, z up. The state
//! `q` rotates device vectors into the world: `v_world = q * v_device`.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Gains and limits of the filter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct MahonyConfig {
    /// Proportional gain on the gravity direction, rad/s per unit error.
    pub kp: f32,
    /// Integral gain (gyroscope bias), rad/s^2 per unit error.
    pub ki: f32,
    /// Proportional gain on the magnetic heading; 0 gives a 6-axis filter
    /// whose heading is set once at start-up and then follows the gyroscope.
    pub kp_mag: f32,
    /// Accelerometer readings whose norm is further than this fraction from
    /// 1 g are not used for correction (the walker is accelerating).
    pub acc_tolerance: f32,
}

impl Default for MahonyConfig {
    fn default() -> Self {
        MahonyConfig {
            kp: 1.0,
            ki: 0.02,
            kp_mag: 0.2,
            acc_tolerance: 0.3,
        }
    }
}

/// Standard gravity, m/s^2.
pub const G: f32 = 9.806_65;

/// The filter's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mahony {
    /// Device-to-world rotation.
    q: UnitQuaternion<f32>,
    /// Integral of the error: the estimated gyroscope bias, negated.
    integral: Vector3<f32>,
    initialised: bool,
    config: MahonyConfig,
}

impl Mahony {
    /// A filter that initialises itself from its first reading.
    pub fn new(config: MahonyConfig) -> Self {
        Mahony {
            q: UnitQuaternion::identity(),
            integral: Vector3::zeros(),
            initialised: false,
            config,
        }
    }

    /// The current device-to-world rotation.
    pub fn orientation(&self) -> UnitQuaternion<f32> {
        self.q
    }

    /// True once the first usable reading set the attitude.
    pub fn is_initialised(&self) -> bool {
        self.initialised
    }

    /// Forgets the state (after a sensor fault); the next reading re-initialises.
    pub fn reset(&mut self) {
        *self = Mahony::new(self.config);
    }

    /// Other gains from the next reading on, the attitude and the
    /// integral kept (a building's floor with gains of its own).
    pub fn set_config(&mut self, config: MahonyConfig) {
        self.config = config;
    }

    /// The attitude that puts `acc` up and the horizontal part of `mag`
    /// north (TRIAD); `None` when either is degenerate.
    pub fn from_gravity_and_field(acc: [f32; 3], mag: [f32; 3]) -> Option<UnitQuaternion<f32>> {
        let up = Vector3::from(acc).try_normalize(1e-6)?;
        let east = Vector3::from(mag).cross(&up).try_normalize(1e-6)?;
        let north = up.cross(&east);
        // Rows of device-to-world are the world axes expressed in the device frame.
        let m =
            nalgebra::Matrix3::from_rows(&[east.transpose(), north.transpose(), up.transpose()]);
        let r = nalgebra::Rotation3::from_matrix_unchecked(m);
        Some(UnitQuaternion::from_rotation_matrix(&r))
    }

    /// One step of `dt` seconds with gyroscope `gyro` (rad/s), accelerometer
    /// `acc` (m/s^2) and, if the filter uses it, magnetometer `mag`.
    ///
    /// Non-finite inputs are ignored (the step keeps the previous attitude);
    /// returns whether the reading was used.
    pub fn update(
        &mut self,
        gyro: [f32; 3],
        acc: [f32; 3],
        mag: Option<[f32; 3]>,
        dt: f32,
    ) -> bool {
        let finite = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
        if !(finite(&gyro) && finite(&acc) && dt.is_finite() && dt > 0.0)
            || mag.is_some_and(|m| !finite(&m))
        {
            return false;
        }
        if !self.initialised {
            let start = match mag {
                Some(m) => Self::from_gravity_and_field(acc, m),
                None => Self::from_gravity_and_field(acc, [0.0, 1.0, 0.0]),
            };
            return match start {
                Some(q) => {
                    self.q = q;
                    self.initialised = true;
                    true
                }
                None => false,
            };
        }
        let c = self.config;
        let r_inv = self.q.inverse();
        let mut error = Vector3::zeros();
        let a = Vector3::from(acc);
        let a_norm = a.norm();
        if (a_norm / G - 1.0).abs() <= c.acc_tolerance {
            let up_est = r_inv * Vector3::z();
            error += (a / a_norm).cross(&up_est) * c.kp;
            self.integral += (a / a_norm).cross(&up_est) * (c.ki * dt);
        }
        if let (Some(m), true) = (mag, c.kp_mag > 0.0) {
            let m_world = self.q * Vector3::from(m);
            let h = Vector3::new(m_world.x, m_world.y, 0.0);
            if let Some(h) = h.try_normalize(1e-6) {
                let north_meas = r_inv * h;
                let north_est = r_inv * Vector3::y();
                let e = north_meas.cross(&north_est);
                error += e * c.kp_mag;
                // The bias about the vertical is seen only through the heading.
                self.integral += e * (c.ki * dt);
            }
        }
        let omega = Vector3::from(gyro) + error + self.integral;
        let angle = omega.norm() * dt;
        let dq = if angle > 0.0 {
            let axis = omega / omega.norm();
            let (s, co) = (libm::sinf(angle / 2.0), libm::cosf(angle / 2.0));
            UnitQuaternion::new_unchecked(Quaternion::new(co, axis.x * s, axis.y * s, axis.z * s))
        } else {
            UnitQuaternion::identity()
        };
        self.q = UnitQuaternion::new_normalize((self.q * dq).into_inner());
        true
    }

    /// `v` (device frame) in the world frame.
    pub fn to_world(&self, v: [f32; 3]) -> [f32; 3] {
        rotate(self.q, v)
    }
}

/// Rotates `v` by `q`.
pub fn rotate(q: UnitQuaternion<f32>, v: [f32; 3]) -> [f32; 3] {
    let w = q * Vector3::from(v);
    [w.x, w.y, w.z]
}

/// A unit quaternion from `[w, x, y, z]` (normalised).
pub fn quat(wxyz: [f32; 4]) -> UnitQuaternion<f32> {
    UnitQuaternion::new_normalize(Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]))
}

/// Tilt difference (angle between the two attitudes' up directions in the
/// device frame) and heading difference (the rotation about the world's
/// vertical that takes `b` to `a`, wrapped to (-pi, pi]), radians.
pub fn tilt_and_heading_difference(a: UnitQuaternion<f32>, b: UnitQuaternion<f32>) -> (f32, f32) {
    let up_a = a.inverse() * Vector3::z();
    let up_b = b.inverse() * Vector3::z();
    let tilt = libm::acosf(up_a.dot(&up_b).clamp(-1.0, 1.0));
    let rel = a * b.inverse(); // world-frame rotation from b to a
    let qr = rel.into_inner();
    let mut heading = 2.0 * libm::atan2f(qr.k, qr.w);
    if heading > core::f32::consts::PI {
        heading -= 2.0 * core::f32::consts::PI;
    } else if heading <= -core::f32::consts::PI {
        heading += 2.0 * core::f32::consts::PI;
    }
    (tilt, heading)
}

#[cfg(test)]
mod tests {
    use super::*;

    const EARTH: [f32; 3] = [0.0, 20.0, -44.0]; // world frame, uT (northern hemisphere)

    fn device_readings(q: UnitQuaternion<f32>) -> ([f32; 3], [f32; 3]) {
        let inv = q.inverse();
        (rotate(inv, [0.0, 0.0, G]), rotate(inv, EARTH))
    }

    #[test]
    fn triad_recovers_a_known_attitude() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let (a, m) = device_readings(q);
        let est = Mahony::from_gravity_and_field(a, m).unwrap();
        assert!(est.angle_to(&q) < 1e-4, "{}", est.angle_to(&q));
    }

    #[test]
    fn integrates_a_constant_turn() {
        let mut f = Mahony::new(MahonyConfig {
            kp: 0.0,
            ki: 0.0,
            kp_mag: 0.0,
            ..Default::default()
        });
        let q0 = UnitQuaternion::identity();
        let (a, m) = device_readings(q0);
        f.update([0.0; 3], a, Some(m), 0.01);
        // 90 degrees about the device z axis (up, as the device lies flat) in 1 s.
        for _ in 0..100 {
            f.update([0.0, 0.0, core::f32::consts::FRAC_PI_2], a, None, 0.01);
        }
        let want =
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), core::f32::consts::FRAC_PI_2);
        assert!(f.orientation().angle_to(&want) < 1e-3);
    }

    #[test]
    fn converges_from_a_wrong_attitude_and_learns_the_gyro_bias() {
        let truth = UnitQuaternion::from_euler_angles(0.2, 0.1, 0.5);
        let (a, m) = device_readings(truth);
        let mut f = Mahony::new(MahonyConfig::default());
        // Start 30 degrees off in tilt and heading.
        let (a0, m0) = device_readings(truth * UnitQuaternion::from_euler_angles(0.5, 0.0, 0.5));
        f.update([0.0; 3], a0, Some(m0), 0.02);
        let bias = [0.01, -0.02, 0.015];
        for _ in 0..3000 {
            f.update(bias, a, Some(m), 0.02);
        }
        let (tilt, heading) = tilt_and_heading_difference(f.orientation(), truth);
        assert!(
            tilt.to_degrees() < 0.5 && heading.abs().to_degrees() < 1.0,
            "{tilt} {heading}"
        );
    }

    #[test]
    fn a_field_anomaly_turns_the_heading_but_not_the_tilt() {
        let truth = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3);
        let (a, _) = device_readings(truth);
        let mut f = Mahony::new(MahonyConfig::default());
        let (_, m) = device_readings(truth);
        f.update([0.0; 3], a, Some(m), 0.02);
        // A steel pillar adds a strong field with a large vertical component.
        let disturbed = rotate(truth.inverse(), [15.0, 5.0, -30.0]);
        let m_bad = [
            m[0] + disturbed[0],
            m[1] + disturbed[1],
            m[2] + disturbed[2],
        ];
        for _ in 0..500 {
            f.update([0.0; 3], a, Some(m_bad), 0.02);
        }
        let (tilt, _) = tilt_and_heading_difference(f.orientation(), truth);
        assert!(tilt.to_degrees() < 0.1, "tilt {}", tilt.to_degrees());
    }

    #[test]
    fn bad_readings_are_ignored() {
        let mut f = Mahony::new(MahonyConfig::default());
        assert!(!f.update([0.0; 3], [f32::NAN, 0.0, 9.8], None, 0.02));
        assert!(!f.is_initialised());
        assert!(f.update([0.0; 3], [0.0, 0.0, 9.8], None, 0.02));
        let q = f.orientation();
        assert!(!f.update([f32::INFINITY, 0.0, 0.0], [0.0, 0.0, 9.8], None, 0.02));
        assert_eq!(f.orientation(), q);
    }

    #[test]
    fn heading_difference_is_the_yaw_between_attitudes() {
        let a = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.5);
        let b = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -0.2) * a;
        let (tilt, heading) = tilt_and_heading_difference(a, b);
        assert!(
            tilt < 1e-5 && (heading - 0.2).abs() < 1e-5,
            "{tilt} {heading}"
        );
    }
}

//! Pedestrians and robots moving through a simulated building, and the
//! accelerometer, gyroscope and magnetometer readings that motion produces.
//!
//! Motion is generated at 4x the output rate and differentiated numerically:
//! the accelerometer reads the specific force `R^T (a + g z^)`, the gyroscope
//! the body rate from consecutive attitudes, the magnetometer `R^T B(p)`.
//! Every reading then gets the sensor's errors: a constant bias per trace,
//! white noise, and quantisation to the sensor's resolution.

use nalgebra::{Rotation3, Vector3};

use super::building::Building;
use super::rng::Rng;
use magloc_shared::format::trace::Sample;
use magloc_shared::pipeline::attitude::G;

/// A robot's own magnetic footprint: what its motors, wiring and frame do to
/// the reading. `m_read = scale * R_fp m + offset + motor * speed`.
#[derive(Debug, Clone, Copy, serde::Serialize, serde::Deserialize)]
pub struct Footprint {
    /// Small misalignment of the sensor, as a rotation vector (rad).
    pub rotation: [f64; 3],
    /// Scale of the sensor.
    pub scale: f64,
    /// Hard-iron offset of the robot, uT (device frame).
    pub offset: [f64; 3],
    /// Motor field per m/s of speed, uT (device frame).
    pub motor: [f64; 3],
}

impl Footprint {
    /// A random footprint.
    pub fn random(rng: &mut Rng) -> Self {
        Footprint {
            rotation: [0.0, 0.0, 0.0].map(|_: f64| rng.normal() * 0.08),
            scale: rng.range(0.9, 1.1),
            offset: [0.0; 3].map(|_: f64| rng.normal() * 4.0),
            motor: [0.0; 3].map(|_: f64| rng.normal() * 3.0),
        }
    }

    fn apply(&self, m: Vector3<f64>, speed: f64) -> Vector3<f64> {
        let r = Rotation3::new(Vector3::from(self.rotation));
        r * m * self.scale + Vector3::from(self.offset) + Vector3::from(self.motor) * speed
    }
}

/// Who carries the sensor.
#[derive(Debug, Clone, Copy)]
pub enum Carrier {
    /// A person holding a phone in front of them.
    Pedestrian,
    /// A wheeled robot with the sensor on board.
    Robot(Footprint),
}

/// Sensor errors.
#[derive(Debug, Clone, Copy)]
pub struct Noise {
    /// Accelerometer white noise, m/s^2.
    pub acc: f64,
    /// Accelerometer bias (per-trace constant, standard deviation), m/s^2.
    pub acc_bias: f64,
    /// Gyroscope white noise, rad/s.
    pub gyro: f64,
    /// Gyroscope bias (per-trace constant), rad/s.
    pub gyro_bias: f64,
    /// Magnetometer white noise, uT.
    pub mag: f64,
    /// Magnetometer resolution, uT.
    pub mag_lsb: f64,
    /// Accelerometer resolution, m/s^2.
    pub acc_lsb: f64,
    /// Gyroscope resolution, rad/s.
    pub gyro_lsb: f64,
    /// Barometer white noise, hPa.
    pub pressure: f64,
    /// The weather's pressure at sea level when a trace starts: uniform
    /// within this of 1013.25 hPa (traces are recorded on different days).
    pub weather_hpa: f64,
    /// The weather's drift within a trace (standard deviation of a
    /// constant rate), hPa an hour.
    pub weather_drift_hpa_h: f64,
}

impl Default for Noise {
    /// Roughly a phone's BMI160 + AK09911.
    fn default() -> Self {
        Noise {
            acc: 0.05,
            acc_bias: 0.05,
            gyro: 0.004,
            gyro_bias: 0.01,
            mag: 0.3,
            mag_lsb: 0.15,
            acc_lsb: 0.0024,
            gyro_lsb: 0.001,
            // The LPS22HB's 0.0075 hPa RMS with its low-pass filter on,
            // rounded up for a phone's barometer.
            pressure: 0.01,
            weather_hpa: 15.0,
            weather_drift_hpa_h: 1.0,
        }
    }
}

/// A random route: `legs` corridor segments from a random junction, never
/// turning straight back unless at a dead end.
pub fn route(b: &Building, rng: &mut Rng, legs: usize) -> Vec<[f64; 2]> {
    let mut at = rng.below(b.nodes.len());
    let mut prev = usize::MAX;
    let mut out = vec![b.nodes[at]];
    for _ in 0..legs {
        let next: Vec<usize> = b
            .edges
            .iter()
            .filter_map(|&(i, j)| {
                if i == at {
                    Some(j)
                } else if j == at {
                    Some(i)
                } else {
                    None
                }
            })
            .collect();
        let choices: Vec<usize> = next.iter().copied().filter(|&n| n != prev).collect();
        let pick = if choices.is_empty() {
            next[0]
        } else {
            choices[rng.below(choices.len())]
        };
        prev = at;
        at = pick;
        out.push(b.nodes[at]);
    }
    out
}

/// A route as a smooth curve: straight corridor segments joined by circular
/// arcs at the corners, so that position, heading and their rates are
/// continuous (a walker rounds a corner; a robot turns at a bounded rate).
#[derive(Debug, Clone)]
pub struct Curve {
    pieces: Vec<Piece>,
    cum: Vec<f64>,
}

#[derive(Debug, Clone, Copy)]
enum Piece {
    Line {
        a: [f64; 2],
        dir: [f64; 2],
        len: f64,
    },
    Arc {
        centre: [f64; 2],
        radius: f64,
        start: f64,
        sweep: f64,
    },
}

impl Piece {
    fn len(&self) -> f64 {
        match *self {
            Piece::Line { len, .. } => len,
            Piece::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }

    fn at(&self, s: f64) -> ([f64; 2], [f64; 2]) {
        match *self {
            Piece::Line { a, dir, .. } => ([a[0] + dir[0] * s, a[1] + dir[1] * s], dir),
            Piece::Arc {
                centre,
                radius,
                start,
                sweep,
            } => {
                let ang = start + sweep.signum() * s / radius;
                let p = [
                    centre[0] + radius * ang.cos(),
                    centre[1] + radius * ang.sin(),
                ];
                let sg = sweep.signum();
                (p, [-ang.sin() * sg, ang.cos() * sg])
            }
        }
    }
}

impl Curve {
    /// The curve through `nodes`, with corners rounded at `radius`.
    pub fn new(nodes: &[[f64; 2]], radius: f64) -> Self {
        let mut pts: Vec<[f64; 2]> = Vec::new();
        for &n in nodes {
            if pts.last() != Some(&n) {
                pts.push(n);
            }
        }
        let unit = |a: [f64; 2], b: [f64; 2]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = dx.hypot(dy).max(1e-12);
            ([dx / l, dy / l], l)
        };
        let mut pieces = Vec::new();
        let mut from = pts[0];
        for i in 1..pts.len() {
            let (u, _) = unit(pts[i - 1], pts[i]);
            if i + 1 < pts.len() {
                let (v, _) = unit(pts[i], pts[i + 1]);
                let cross = u[0] * v[1] - u[1] * v[0];
                let dot = (u[0] * v[0] + u[1] * v[1]).clamp(-1.0, 1.0);
                let theta = cross.atan2(dot);
                if theta.abs() > 1e-6 && theta.abs() < std::f64::consts::PI - 1e-3 {
                    let d = radius * (theta.abs() / 2.0).tan();
                    let p1 = [pts[i][0] - u[0] * d, pts[i][1] - u[1] * d];
                    let (dir, len) = unit(from, p1);
                    pieces.push(Piece::Line { a: from, dir, len });
                    // Centre on the inside of the turn.
                    let n = if theta > 0.0 {
                        [-u[1], u[0]]
                    } else {
                        [u[1], -u[0]]
                    };
                    let centre = [p1[0] + n[0] * radius, p1[1] + n[1] * radius];
                    let start = (p1[1] - centre[1]).atan2(p1[0] - centre[0]);
                    pieces.push(Piece::Arc {
                        centre,
                        radius,
                        start,
                        sweep: theta,
                    });
                    from = [pts[i][0] + v[0] * d, pts[i][1] + v[1] * d];
                    continue;
                }
            }
            let (dir, len) = unit(from, pts[i]);
            if len > 1e-9 {
                pieces.push(Piece::Line { a: from, dir, len });
            }
            from = pts[i];
        }
        let mut cum = vec![0.0];
        for p in &pieces {
            cum.push(cum.last().unwrap() + p.len());
        }
        Curve { pieces, cum }
    }

    /// Total length, metres.
    pub fn len(&self) -> f64 {
        *self.cum.last().unwrap()
    }

    /// True for a curve of no length.
    pub fn is_empty(&self) -> bool {
        self.len() <= 0.0
    }

    /// Point and unit direction at arclength `s` (clamped to the curve).
    pub fn at(&self, s: f64) -> ([f64; 2], [f64; 2]) {
        let s = s.clamp(0.0, self.len());
        let k = self
            .cum
            .partition_point(|&c| c <= s)
            .saturating_sub(1)
            .min(self.pieces.len() - 1);
        self.pieces[k].at(s - self.cum[k])
    }
}

/// One pass along `path`: samples at `rate` Hz with ground truth.
#[allow(clippy::too_many_arguments)]
pub fn traverse(
    b: &Building,
    path: &[[f64; 2]],
    carrier: Carrier,
    speed: f64,
    lateral: f64,
    rate: f64,
    noise: &Noise,
    rng: &mut Rng,
) -> Vec<Sample> {
    let (height, pedestrian, turn_radius) = match carrier {
        Carrier::Pedestrian => (1.2, true, 0.8),
        Carrier::Robot(_) => (0.3, false, 0.4),
    };
    let curve = Curve::new(path, turn_radius);
    let duration = curve.len() / speed;
    // The barometer draws from its own stream, taken from the walk's state
    // without drawing from it: the other sensors read as they did before
    // it existed.
    let mut baro_rng = Rng::from_state(rng.state() ^ 0xBA20_0E7E_5EED_0001);
    let weather = Weather {
        ground_hpa: 1013.25 + baro_rng.range(-noise.weather_hpa, noise.weather_hpa),
        drift_hpa_s: baro_rng.normal() * noise.weather_drift_hpa_h / 3600.0,
    };
    // Gait and holding: step frequency, and a phone pitch that changes now and then.
    let step_hz = speed / rng.range(0.65, 0.8);
    let phase = rng.range(0.0, std::f64::consts::TAU);
    let mut pitches = vec![(0.0, rng.range(15.0f64, 45.0).to_radians())];
    let mut t = rng.range(20.0, 60.0);
    while t < duration {
        pitches.push((t, rng.range(10.0f64, 60.0).to_radians()));
        t += rng.range(20.0, 60.0);
    }
    let pitch_at = |t: f64| {
        // Smooth 2 s transitions between holding pitches.
        let mut p = pitches[0].1;
        for w in pitches.windows(2) {
            let (t1, p1) = w[1];
            let x = ((t - t1) / 2.0).clamp(0.0, 1.0);
            p = if x > 0.0 {
                w[0].1 + (p1 - w[0].1) * x
            } else {
                p
            };
        }
        p
    };
    // Pose at time t: position (with bounce) and attitude (device to world).
    let pose = |t: f64| -> (Vector3<f64>, Rotation3<f64>) {
        let (p, f) = curve.at(speed * t);
        let normal = [-f[1], f[0]];
        let mut pos = Vector3::new(
            p[0] + normal[0] * lateral,
            p[1] + normal[1] * lateral,
            height,
        );
        let w = std::f64::consts::TAU * step_hz * t + phase;
        if pedestrian {
            pos.z += 0.03 * w.sin();
        }
        // Device axes in the world: x right, y forward, z up; then tilt.
        let right = Vector3::new(f[1], -f[0], 0.0);
        let fwd = Vector3::new(f[0], f[1], 0.0);
        let basis = Rotation3::from_basis_unchecked(&[right, fwd, Vector3::z()]);
        let r = if pedestrian {
            let pitch = pitch_at(t) + 2.0f64.to_radians() * w.sin();
            let roll = 3.0f64.to_radians() * (0.5 * w).sin();
            let yaw = 2.0f64.to_radians() * (0.5 * w + 1.0).sin();
            basis * Rotation3::from_euler_angles(pitch, roll, yaw)
        } else {
            basis
        };
        (pos, r)
    };
    let bias =
        |rng: &mut Rng, s: f64| Vector3::new(rng.normal() * s, rng.normal() * s, rng.normal() * s);
    let (acc_bias, gyro_bias) = (bias(rng, noise.acc_bias), bias(rng, noise.gyro_bias));
    let quant = |v: f64, lsb: f64| {
        if lsb > 0.0 {
            (v / lsb).round() * lsb
        } else {
            v
        }
    };
    let h = 0.25 / rate; // differentiation step
    let n = (duration * rate).floor() as usize;
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 / rate;
        let (p, r) = pose(t);
        let (pm, rm) = pose((t - h).max(0.0));
        let (pp, rp) = pose(t + h);
        let dt = t + h - (t - h).max(0.0);
        let accel = (pp - p * 2.0 + pm) / (h * h);
        let accel = if t < h { Vector3::zeros() } else { accel };
        let specific = r.inverse() * (accel + Vector3::new(0.0, 0.0, G as f64));
        let omega = (rm.inverse() * rp).scaled_axis() / dt;
        let field = Vector3::from(b.field([p.x, p.y, p.z]));
        let mut m = r.inverse() * field;
        if let Carrier::Robot(fp) = carrier {
            m = fp.apply(m, speed);
        }
        let acc = specific + acc_bias + bias(rng, noise.acc);
        let gyro = omega + gyro_bias + bias(rng, noise.gyro);
        let mag = m + bias(rng, noise.mag);
        let hpa = weather.at(t, p.z) + baro_rng.normal() * noise.pressure;
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
        out.push(Sample {
            t: t as f32,
            acc: [0, 1, 2].map(|i| quant(acc[i], noise.acc_lsb) as f32),
            gyro: [0, 1, 2].map(|i| quant(gyro[i], noise.gyro_lsb) as f32),
            mag: [0, 1, 2].map(|i| quant(mag[i], noise.mag_lsb) as f32),
            orientation: Some([q.w as f32, q.i as f32, q.j as f32, q.k as f32]),
            position: Some([p.x as f32, p.y as f32]),
            pressure: Some(quant(hpa, PRESSURE_LSB_HPA) as f32),
            floor: Some(0),
        });
    }
    out
}

/// The LPS22HB's resolution: 4096 counts an hPa.
const PRESSURE_LSB_HPA: f64 = 1.0 / 4096.0;

/// The air's scale height at 15 degrees C (`R T / (g M)`, the standard
/// atmosphere's sea-level temperature): pressure falls by `1/e` over it, so
/// 0.12 hPa a metre near the ground.
pub const SCALE_HEIGHT_M: f64 = 8434.5;

/// The weather of one trace: the pressure at the building's ground level
/// (height 0), changing at a constant rate.
#[derive(Debug, Clone, Copy)]
struct Weather {
    ground_hpa: f64,
    drift_hpa_s: f64,
}

impl Weather {
    /// The pressure at height `z` metres above ground level at time `t`.
    fn at(&self, t: f64, z: f64) -> f64 {
        (self.ground_hpa + self.drift_hpa_s * t) * (-z / SCALE_HEIGHT_M).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curve_rounds_corners_continuously() {
        let c = Curve::new(&[[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]], 1.0);
        // Two 90 degree corners: each replaces 2 m of polyline by a quarter circle.
        let want = 30.0 - 4.0 + 2.0 * std::f64::consts::FRAC_PI_2;
        assert!((c.len() - want).abs() < 1e-9, "{}", c.len());
        let mut prev = c.at(0.0);
        let n = 3000;
        for k in 1..=n {
            let s = c.len() * k as f64 / n as f64;
            let cur = c.at(s);
            let step = c.len() / n as f64;
            let dp = (cur.0[0] - prev.0[0]).hypot(cur.0[1] - prev.0[1]);
            assert!(
                dp <= step * 1.0001 && dp >= step * 0.99,
                "jump at s={s}: {dp}"
            );
            let dd = (cur.1[0] - prev.1[0]).hypot(cur.1[1] - prev.1[1]);
            assert!(dd < 0.02, "heading jump at s={s}");
            prev = cur;
        }
        assert!((c.at(c.len()).0[0]).abs() < 1e-9 && (c.at(c.len()).0[1] - 10.0).abs() < 1e-9);
    }
}

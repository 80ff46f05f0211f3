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
    let at = rng.below(b.nodes.len());
    route_from(b, rng, at, legs).0
}

/// [`route`] from junction `at`, with the junction it ends at and the one
/// before.
fn route_from(
    b: &Building,
    rng: &mut Rng,
    mut at: usize,
    legs: usize,
) -> (Vec<[f64; 2]>, usize, usize) {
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
    (out, at, prev)
}

/// The junction beside the lift shaft ([`Building::generate`]'s, off the
/// central junction) and the cabin's centre.
pub fn lift(b: &Building) -> (usize, [f64; 2]) {
    let c = b.nodes[4];
    (4, [c[0] + 2.8, c[1] + 2.8])
}

/// A route through floors: `legs` corridor segments on the first floor
/// (half of them, rounded down) and on the floor the lift takes the walker
/// to, joined by the shortest way to the lift's junction, into the cabin
/// and out. Floors `0..floors`; the ride's floor is another than `first`.
pub fn route_with_lift(
    b: &Building,
    rng: &mut Rng,
    legs: usize,
    first: usize,
    floors: usize,
) -> (Vec<[f64; 2]>, usize) {
    let start = rng.below(b.nodes.len());
    let (mut out, end, came_from) = route_from(b, rng, start, legs / 2);
    let (junction, cabin) = lift(b);
    out.extend(
        shortest_way(b, end, junction, came_from)
            .into_iter()
            .skip(1)
            .map(|n| b.nodes[n]),
    );
    out.push(cabin);
    out.push(b.nodes[junction]);
    let (rest, _, _) = route_from(b, rng, junction, legs - legs / 2);
    out.extend(rest.into_iter().skip(1));
    let to = (first + 1 + rng.below(floors.max(2) - 1)) % floors.max(2);
    (out, to)
}

/// The junctions of the shortest way from `from` to `to` along the
/// corridors that does not turn straight back to `behind` (the junction
/// the walker came from: a walker does not turn about mid-stride), breadth
/// first; both ends included.
fn shortest_way(b: &Building, from: usize, to: usize, behind: usize) -> Vec<usize> {
    let n = b.nodes.len();
    let mut prev = vec![usize::MAX; n];
    let mut queue = std::collections::VecDeque::from([from]);
    prev[from] = from;
    if behind < n && behind != from {
        // Reached only through another way.
        prev[behind] = usize::MAX - 1;
    }
    while let Some(at) = queue.pop_front() {
        if at == to {
            break;
        }
        for &(i, j) in &b.edges {
            let next = if i == at {
                j
            } else if j == at {
                i
            } else {
                continue;
            };
            if prev[next] == usize::MAX || (prev[next] == usize::MAX - 1 && at != from) {
                prev[next] = at;
                queue.push_back(next);
            }
        }
    }
    let mut way = vec![to];
    while *way.last().unwrap() != from {
        let p = prev[*way.last().unwrap()];
        if p >= usize::MAX - 1 {
            return vec![from];
        }
        way.push(p);
    }
    way.reverse();
    way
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

/// The floors a pass goes through: each floor's building (floor `f` its
/// ground at `f * height_m`), the floor it starts on, and its lift rides.
#[derive(Debug, Clone, Copy)]
pub struct Levels<'a> {
    /// The floors, from the ground floor (0) up.
    pub floors: &'a [Building],
    /// Floor to floor, metres.
    pub height_m: f64,
    /// The floor the pass starts on.
    pub first: usize,
    /// The rides, in the order of the route.
    pub rides: &'a [Ride],
}

impl<'a> Levels<'a> {
    /// The one floor of `b`: no ride.
    pub fn one(b: &'a Building) -> Self {
        Levels {
            floors: std::slice::from_ref(b),
            height_m: 0.0,
            first: 0,
            rides: &[],
        }
    }
}

/// A ride in a lift: the walker slows to a stop where the route comes
/// nearest `at` (the cabin; the route's next ride after the last), turns
/// round to face the door, rides to floor `to`, and walks out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ride {
    /// The cabin, metres.
    pub at: [f64; 2],
    /// The floor it goes to.
    pub to: usize,
}

/// Seconds to slow to a stop, and to walk off again (a constant
/// deceleration, 1.2 m/s^2 at 1.2 m/s).
const RAMP_S: f64 = 1.0;
/// Seconds standing in the cabin before the ride (turning round) and after.
const DWELL_S: f64 = 2.0;

/// A ride's seconds for `dz` metres: a cosine profile (the cabin's speed
/// peaks at about 1.05 m/s a 3.5 m floor) of at least 4 s.
fn ride_s(dz: f64) -> f64 {
    (1.5 * dz.abs()).max(4.0)
}

/// Where a pass is at a time: the arclength, the speed as a share of the
/// walking speed, the floor level's height and, in a lift, the ride.
#[derive(Debug, Clone, Copy)]
struct Where {
    s: f64,
    pace: f64,
    /// Metres above the ground floor's ground.
    level: f64,
    /// The floors whose fields blend (from, to, the share of `to`).
    blend: (usize, usize, f64),
    /// In the cabin: the ride, and seconds since the walker stopped.
    stopped: Option<(usize, f64)>,
}

/// The times of a pass with lift rides: between rides the walker walks
/// at `speed`, slowing to a stop before each and walking off after.
#[derive(Debug, Clone)]
struct Timeline {
    speed: f64,
    /// Per ride: when the walker starts slowing, stops, walks off, is back
    /// at speed; the floors before and after.
    stops: Vec<([f64; 4], usize, usize, f64)>,
    height_m: f64,
    first: usize,
    length: f64,
}

impl Timeline {
    /// The timeline of `levels`' rides, stopping at arclengths `at`.
    fn new(levels: &Levels<'_>, at: &[f64], length: f64, speed: f64) -> Self {
        let mut stops = Vec::new();
        let (mut t, mut s, mut floor) = (0.0, 0.0, levels.first);
        let ramp = speed * RAMP_S / 2.0;
        for (r, &s_ride) in levels.rides.iter().zip(at) {
            let s_slow = (s_ride - ramp).max(s);
            let t_slow = t + (s_slow - s) / speed;
            let t_stop = t_slow + RAMP_S;
            let dz = (r.to as f64 - floor as f64) * levels.height_m;
            let t_go = t_stop + 2.0 * DWELL_S + ride_s(dz);
            stops.push(([t_slow, t_stop, t_go, t_go + RAMP_S], floor, r.to, s_ride));
            t = t_go + RAMP_S;
            s = s_ride + ramp;
            floor = r.to;
        }
        Timeline {
            speed,
            stops,
            height_m: levels.height_m,
            first: levels.first,
            length,
        }
    }

    /// Seconds for the whole pass.
    fn duration(&self) -> f64 {
        let (t, s) = self.stops.last().map_or((0.0, 0.0), |(ts, _, _, s)| {
            (ts[3], s + self.speed * RAMP_S / 2.0)
        });
        t + (self.length - s).max(0.0) / self.speed
    }

    fn at(&self, t: f64) -> Where {
        let v = self.speed;
        let ramp = v * RAMP_S / 2.0;
        let (mut t0, mut s0, mut floor) = (0.0, 0.0, self.first);
        let level = |f: usize| f as f64 * self.height_m;
        for (k, &([slow, stop, go, back], from, to, s_ride)) in self.stops.iter().enumerate() {
            let walk = |t: f64| Where {
                s: s0 + v * (t - t0),
                pace: 1.0,
                level: level(from),
                blend: (from, from, 0.0),
                stopped: None,
            };
            if t < slow {
                return walk(t);
            }
            let s_slow = s0 + v * (slow - t0);
            if t < stop {
                let u = t - slow;
                return Where {
                    s: s_slow + v * u - v * u * u / (2.0 * RAMP_S),
                    pace: 1.0 - u / RAMP_S,
                    ..walk(t)
                };
            }
            if t < go {
                let u = t - stop;
                let ride = go - stop - 2.0 * DWELL_S;
                let a = ((u - DWELL_S) / ride).clamp(0.0, 1.0);
                let a = 0.5 - 0.5 * (std::f64::consts::PI * a).cos();
                return Where {
                    s: s_ride,
                    pace: 0.0,
                    level: level(from) + a * (level(to) - level(from)),
                    blend: (from, to, a),
                    stopped: Some((k, u)),
                };
            }
            if t < back {
                let u = t - go;
                return Where {
                    s: s_ride + v * u * u / (2.0 * RAMP_S),
                    pace: u / RAMP_S,
                    level: level(to),
                    blend: (to, to, 0.0),
                    stopped: None,
                };
            }
            (t0, s0, floor) = (back, s_ride + ramp, to);
        }
        Where {
            s: s0 + v * (t - t0),
            pace: 1.0,
            level: level(floor),
            blend: (floor, floor, 0.0),
            stopped: None,
        }
    }
}

/// One pass along `path`: samples at `rate` Hz with ground truth. Through
/// several floors the pass's lift rides ([`Levels::rides`]) raise or lower
/// the walker to another floor, whose building gives the field; a
/// sample's floor is the one nearer in height.
#[allow(clippy::too_many_arguments)]
pub fn traverse(
    levels: &Levels<'_>,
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
    // Each ride's arclength: where the route comes nearest its cabin, after
    // the ride before (a centimetre's scan).
    let mut ride_at = Vec::new();
    let mut from = 0.0;
    for r in levels.rides {
        let d = |s: f64| {
            let (p, _) = curve.at(s);
            (p[0] - r.at[0]).hypot(p[1] - r.at[1])
        };
        let n = ((curve.len() - from) / 0.01).ceil() as usize;
        let best = (0..=n)
            .map(|k| (from + k as f64 * 0.01).min(curve.len()))
            .min_by(|a, b| d(*a).total_cmp(&d(*b)))
            .unwrap_or(from);
        // At the piece's end, the turn's apex: walking there the heading is
        // the way in, walking off the way out.
        let apex = curve
            .cum
            .iter()
            .copied()
            .min_by(|a, b| (a - best).abs().total_cmp(&(b - best).abs()))
            .unwrap_or(best);
        ride_at.push(apex);
        from = apex;
    }
    let timeline = Timeline::new(levels, &ride_at, curve.len(), speed);
    let duration = timeline.duration();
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
    // Facing into the cabin when a ride stops the walker, facing out when
    // it walks off: the walker turns round while standing.
    let turns: Vec<([f64; 2], f64)> = ride_at
        .iter()
        .map(|&s| {
            let (_, a) = curve.at(s - 0.05);
            let (_, b) = curve.at(s + 0.05);
            let mut angle = (a[0] * b[1] - a[1] * b[0]).atan2(a[0] * b[0] + a[1] * b[1]);
            if angle.abs() > std::f64::consts::PI - 1e-6 {
                angle = std::f64::consts::PI;
            }
            (a, angle)
        })
        .collect();
    // Pose at time t: position (with bounce) and attitude (device to world).
    let pose = |t: f64| -> (Vector3<f64>, Rotation3<f64>) {
        let at = timeline.at(t);
        let (p, mut f) = curve.at(at.s);
        if let Some((k, u)) = at.stopped {
            let (a, angle) = turns[k];
            let x = (u / DWELL_S).clamp(0.0, 1.0);
            let th = angle * x * x * (3.0 - 2.0 * x);
            let (c, sn) = (th.cos(), th.sin());
            f = [a[0] * c - a[1] * sn, a[0] * sn + a[1] * c];
        }
        let normal = [-f[1], f[0]];
        let mut pos = Vector3::new(
            p[0] + normal[0] * lateral,
            p[1] + normal[1] * lateral,
            height + at.level,
        );
        let w = std::f64::consts::TAU * step_hz * t + phase;
        if pedestrian {
            pos.z += 0.03 * w.sin() * at.pace;
        }
        // Device axes in the world: x right, y forward, z up; then tilt.
        let right = Vector3::new(f[1], -f[0], 0.0);
        let fwd = Vector3::new(f[0], f[1], 0.0);
        let basis = Rotation3::from_basis_unchecked(&[right, fwd, Vector3::z()]);
        let r = if pedestrian {
            let pitch = pitch_at(t) + 2.0f64.to_radians() * w.sin() * at.pace;
            let roll = 3.0f64.to_radians() * (0.5 * w).sin() * at.pace;
            let yaw = 2.0f64.to_radians() * (0.5 * w + 1.0).sin() * at.pace;
            basis * Rotation3::from_euler_angles(pitch, roll, yaw)
        } else {
            basis
        };
        (pos, r)
    };
    // The field where the walker is: its floor's building, in the floor's
    // own heights; in a moving lift, the two floors' blended (`blend`,
    // [`Where::blend`]).
    let field_at = |(from, to, a): (usize, usize, f64), p: &Vector3<f64>| -> Vector3<f64> {
        let level = |f: usize| f as f64 * levels.height_m;
        let one = |f: usize| Vector3::from(levels.floors[f].field([p.x, p.y, p.z - level(f)]));
        if from == to {
            one(from)
        } else {
            one(from) * (1.0 - a) + one(to) * a
        }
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
        let blend = timeline.at(t).blend;
        let field = field_at(blend, &p);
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
            // The floor nearer in height.
            floor: Some(if blend.2 > 0.5 { blend.1 } else { blend.0 } as i16),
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

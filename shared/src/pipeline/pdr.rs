//! Pedestrian dead reckoning: steps from the accelerometer, their heading
//! from the attitude filter, in the map's frame.
//!
//! A step shows as a peak of the specific force's magnitude (the heel
//! strike). The magnitude is smoothed (a one-pole low-pass of `smooth_s`)
//! and compared with its slow mean (a low-pass of `mean_s`, about gravity;
//! it follows an accelerometer's scale error); a step is counted when the
//! smoothed magnitude has risen `rise` above the mean and fallen back below
//! it, at most one step per `min_step_s`. Its heading is
//! the circular mean of the device's forward axis (`y`, the top of a phone
//! held in front) over the readings since the previous step, turned into
//! the map's frame by the rotation fitted on the survey
//! ([`PdrParams::heading_offset`]). Its length is a constant fitted on the
//! survey (ground-truth distance over steps counted); each particle of
//! [`crate::pipeline::particles`] scales it and turns its heading by its own
//! amounts, so that one walker's gait and grip are followed.
//!
//! The field of the step (the mean world-frame `|m_h|, m_z` over its
//! readings) comes with it: it is what the floor map weighs.
//!
//! A phone waved in the hand also bounces the specific force: IPIN's
//! walkers turn theirs through a calibration figure for the first 30 s of
//! every recording, and the detector counted ten metres of steps there. A
//! walker turns about the vertical; a hand that handles the phone tilts
//! it. So a step whose device tilted faster than
//! [`PdrParams::max_tilt_rate`] on average (the angle its up direction, in
//! the device frame, swept over the step, per second) is no step: it is
//! counted as handling and its readings start the next step afresh. The
//! limit is fitted on the survey's walking steps (`magloc_train::floor`).
//!
//! The device need not face the way its carrier walks: a phone held the
//! other way round, a board mounted backwards, a walk played backwards.
//! The gait says which way is forward. Walking, the body speeds up along
//! its way while it rises and slows while it falls, so the acceleration
//! along the way walked goes with the rate of change of the vertical one:
//! over the device's forward axis (its `y` projected on the horizontal),
//! their correlation is positive when the device faces the way walked and
//! negative when it faces back (time's arrow turns it round: the vertical
//! acceleration's rate changes sign, the forward acceleration does not).
//! Over each [`FACING_STEPS`] walking steps the correlation `r` is one
//! piece of evidence, `facing_gain * (r - facing_mid)` (the
//! log-likelihood ratio of facing forward against back, fitted on the
//! survey, whose walkers faced the way they walked, as walked and played
//! backwards: [`PdrParams::facing_gain`]), in a
//! two-state filter whose facing may turn round with chance
//! [`FACING_SWITCH`] a group. A step's heading is turned half round while
//! the filter says the device faces back. A gain of 0 (a survey whose
//! gait does not say, every file before version 11) never turns it.

use serde::{Deserialize, Serialize};

use crate::pipeline::attitude::{quat, G};
use nalgebra::Vector3;

/// The step model, as fitted on the survey.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PdrParams {
    /// Time constant of the magnitude's low-pass, seconds.
    pub smooth_s: f32,
    /// Time constant of its slow mean, seconds.
    pub mean_s: f32,
    /// How far above the mean the smoothed magnitude must rise, m/s^2.
    pub rise: f32,
    /// The shortest time between two steps, seconds.
    pub min_step_s: f32,
    /// Metres a step.
    pub step_m: f32,
    /// Radians added to the device's compass heading to give the heading in
    /// the map's frame (the map's rotation to north, and the grip).
    pub heading_offset: f32,
    /// The fastest mean tilt rate of a walking step, rad/s; a step whose
    /// device tilted faster is handling, not walking. 0: no limit (every
    /// file before version 8). Not in the serde layout: the weight file
    /// carries it after the maps (`crate::format::weights`).
    #[serde(skip)]
    pub max_tilt_rate: f32,
    /// The log-likelihood ratio of facing the way walked against facing
    /// back, per unit of one group's gait correlation (module docs). 0:
    /// the heading is never turned round (every file before version 11).
    /// Not in the serde layout: the weight file carries it after the
    /// place map's `off_rel` (`crate::format::weights`).
    #[serde(skip)]
    pub facing_gain: f32,
    /// The correlation halfway between facing forward and back: a group's
    /// evidence is `facing_gain * (r - facing_mid)`. Stored after
    /// `facing_gain`.
    #[serde(skip)]
    pub facing_mid: f32,
}

/// Walking steps whose readings make one piece of the facing's evidence.
pub const FACING_STEPS: u8 = 4;

/// The chance that the device's facing turns round between two groups of
/// [`FACING_STEPS`] steps (about 2 s of walking): a hand that turns the
/// phone round now and then, not every few seconds.
pub const FACING_SWITCH: f32 = 1e-3;

/// The log-odds of facing the way walked at the start: 0.99 (`ln 99`).
/// Devices are carried facing forward; a walker who holds one back is
/// found from the gait within a few groups.
pub const FACING_START: f32 = 4.59512;

/// The largest [`PdrParams::facing_gain`] a file may hold.
pub const FACING_GAIN_MAX: f32 = 1000.0;

impl PdrParams {
    /// The defaults before fitting: 0.1 s smoothing, a 1 s mean, 0.4 m/s^2
    /// above it, 0.3 s between steps, 0.7 m a step, no rotation, no tilt
    /// limit.
    pub const DEFAULT: PdrParams = PdrParams {
        smooth_s: 0.1,
        mean_s: 1.0,
        rise: 0.4,
        min_step_s: 0.3,
        step_m: 0.7,
        heading_offset: 0.0,
        max_tilt_rate: 0.0,
        facing_gain: 0.0,
        facing_mid: 0.0,
    };

    /// The name of the first parameter out of range, if any.
    pub fn invalid(&self) -> Option<&'static str> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        if !(self.smooth_s.is_finite() && self.smooth_s >= 0.0) {
            Some("pdr.smooth_s")
        } else if !pos(self.mean_s) {
            Some("pdr.mean_s")
        } else if !pos(self.rise) {
            Some("pdr.rise")
        } else if !(self.min_step_s.is_finite() && self.min_step_s >= 0.0) {
            Some("pdr.min_step_s")
        } else if !(pos(self.step_m) && self.step_m < 5.0) {
            Some("pdr.step_m")
        } else if !self.heading_offset.is_finite() {
            Some("pdr.heading_offset")
        } else {
            self.invalid_stored_apart()
        }
    }

    /// The name of the first parameter the weight file stores apart from
    /// the serde layout (the tilt limit, the facing gain and midpoint) out
    /// of range, if any: checked even where there is no step model (a map
    /// without steps holds them as 0).
    pub fn invalid_stored_apart(&self) -> Option<&'static str> {
        if !(self.max_tilt_rate.is_finite() && self.max_tilt_rate >= 0.0) {
            Some("pdr.max_tilt_rate")
        } else if !(self.facing_gain.is_finite()
            && (0.0..=FACING_GAIN_MAX).contains(&self.facing_gain))
        {
            Some("pdr.facing_gain")
        } else if !(self.facing_mid.is_finite() && (-1.0..=1.0).contains(&self.facing_mid)) {
            Some("pdr.facing_mid")
        } else {
            None
        }
    }
}

/// One step: its heading in the map frame (radians, clockwise from the
/// map's `y` axis: `dx = L sin h, dy = L cos h`), its length before a
/// particle's scale, the mean heading-free field over it, and its duration.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct StepEvent {
    /// Heading in the map frame, radians.
    pub heading: f32,
    /// Metres.
    pub length: f32,
    /// Mean `|m_h|, m_z` of the world-frame field over the step.
    pub field: [f32; 2],
    /// Seconds since the previous step (or since the start).
    pub dt: f32,
    /// The device's mean tilt rate over the step, rad/s.
    pub tilt_rate: f32,
    /// The gait correlation of the group of [`FACING_STEPS`] steps this
    /// step ends (positive: the device faces the way walked), if it ends
    /// one.
    pub gait: Option<f32>,
    /// Whether the heading was turned half round (the facing filter says
    /// the device faces back).
    pub turned: bool,
}

/// The sums of a group's gait correlation: the forward acceleration `x`,
/// the vertical acceleration's change `d`, over the group's readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct GaitSums {
    n: f32,
    x: f32,
    d: f32,
    xx: f32,
    dd: f32,
    xd: f32,
}

impl GaitSums {
    const ZERO: GaitSums = GaitSums {
        n: 0.0,
        x: 0.0,
        d: 0.0,
        xx: 0.0,
        dd: 0.0,
        xd: 0.0,
    };

    fn add(&mut self, x: f32, d: f32) {
        self.n += 1.0;
        self.x += x;
        self.d += d;
        self.xx += x * x;
        self.dd += d * d;
        self.xd += x * d;
    }

    /// Their correlation, if both vary.
    fn correlation(&self) -> Option<f32> {
        if self.n < 3.0 {
            return None;
        }
        let cxx = self.xx - self.x * self.x / self.n;
        let cdd = self.dd - self.d * self.d / self.n;
        let cxd = self.xd - self.x * self.d / self.n;
        let v = cxx * cdd;
        (v > 1e-12 && v.is_finite()).then(|| (cxd / libm::sqrtf(v)).clamp(-1.0, 1.0))
    }
}

/// The facing filter's step: log-odds `l` of facing forward, after the
/// chance [`FACING_SWITCH`] of turning round, then the evidence `e`.
/// Computed on `-|l|`'s exponential, which cannot overflow.
fn facing_update(l: f32, e: f32) -> f32 {
    let q = FACING_SWITCH;
    let x = libm::expf(-libm::fabsf(l));
    let held = libm::logf(((1.0 - q) + q * x) / (q + (1.0 - q) * x));
    let held = if l >= 0.0 { held } else { -held };
    held + e
}

/// The step detector's state: a few words, updated per reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepDetector {
    smooth: f32,
    mean: f32,
    primed: bool,
    above: bool,
    since: f32,
    sin: f32,
    cos: f32,
    field: [f32; 2],
    n: u32,
    /// The device's up direction (device frame) at the last reading; zero
    /// before the first.
    up: [f32; 3],
    /// The angle it swept since the last step, radians (chords).
    tilt: f32,
    /// Steps refused as handling since the start.
    handled: u32,
    /// The vertical specific force of the last two readings (older
    /// first), and the forward one of the last.
    vertical: [f32; 2],
    forward: f32,
    /// Readings seen (up to 3: the central difference needs two before).
    seen: u8,
    /// The current group's sums and its walking steps.
    gait: GaitSums,
    group: u8,
    /// Log-odds that the device faces the way walked.
    facing: f32,
}

impl Default for StepDetector {
    fn default() -> Self {
        StepDetector::new()
    }
}

/// The compass heading of the device's `y` axis (radians, clockwise from
/// north) for a device-to-world quaternion `[w, x, y, z]`.
pub fn device_heading(orientation: [f32; 4]) -> f32 {
    let y = quat(orientation) * Vector3::y();
    libm::atan2f(y.x, y.y)
}

impl StepDetector {
    /// Nothing seen.
    pub const fn new() -> Self {
        StepDetector {
            smooth: 0.0,
            mean: 0.0,
            primed: false,
            above: false,
            since: 0.0,
            sin: 0.0,
            cos: 0.0,
            field: [0.0; 2],
            n: 0,
            up: [0.0; 3],
            tilt: 0.0,
            handled: 0,
            vertical: [0.0; 2],
            forward: 0.0,
            seen: 0,
            gait: GaitSums::ZERO,
            group: 0,
            facing: FACING_START,
        }
    }

    /// Whether the facing filter says the device faces against the way
    /// walked (steps' headings are turned half round).
    pub fn faces_back(&self) -> bool {
        self.facing < 0.0
    }

    /// Steps refused as handling (the device tilted faster than
    /// [`PdrParams::max_tilt_rate`]) since the start.
    pub fn handled(&self) -> u32 {
        self.handled
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        *self = StepDetector::new();
    }

    /// One reading: the specific force (m/s^2, device frame), the attitude
    /// (`[w, x, y, z]`, device to world), the world-frame field, the time
    /// since the previous reading. Returns the step it ends, if any.
    pub fn push(
        &mut self,
        p: &PdrParams,
        acc: [f32; 3],
        orientation: [f32; 4],
        world: [f32; 3],
        dt: f32,
    ) -> Option<StepEvent> {
        let a = libm::sqrtf(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]);
        if self.primed {
            let k = dt / (p.smooth_s + dt);
            self.smooth += k * (a - self.smooth);
            let k = dt / (p.mean_s + dt);
            self.mean += k * (a - self.mean);
        } else {
            self.smooth = a;
            self.mean = G;
            self.primed = true;
        }
        self.since += dt;
        // The world's up in the device frame: the rotation's third row.
        let [w, x, yq, z] = orientation;
        let up = [
            2.0 * (x * z - w * yq),
            2.0 * (yq * z + w * x),
            1.0 - 2.0 * (x * x + yq * yq),
        ];
        // (Zero before the first reading: `up` is a unit vector.)
        if self.up != [0.0; 3] {
            let d = [up[0] - self.up[0], up[1] - self.up[1], up[2] - self.up[2]];
            self.tilt += libm::sqrtf(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        }
        self.up = up;
        // The gait: the specific force along up, and along the device's
        // y axis projected on the horizontal (not normalised: the
        // correlation does not need it, and a phone held upright has no
        // such axis); the vertical's central difference goes with the
        // forward value of the reading before.
        let vertical = acc[0] * up[0] + acc[1] * up[1] + acc[2] * up[2];
        let forward = acc[1] - up[1] * vertical;
        if self.seen >= 2 {
            self.gait.add(self.forward, vertical - self.vertical[0]);
        } else {
            self.seen += 1;
        }
        self.vertical = [self.vertical[1], vertical];
        self.forward = forward;
        // The forward axis's horizontal direction, as a unit vector (its
        // mean is the circular mean of the headings, without a sine).
        let y = quat(orientation) * Vector3::y();
        let norm = libm::sqrtf(y.x * y.x + y.y * y.y);
        if norm > 1e-6 {
            self.sin += y.x / norm;
            self.cos += y.y / norm;
        }
        self.field[0] += libm::sqrtf(world[0] * world[0] + world[1] * world[1]);
        self.field[1] += world[2];
        self.n += 1;
        if self.smooth > self.mean + p.rise {
            self.above = true;
            return None;
        }
        if !(self.above && self.smooth < self.mean) {
            return None;
        }
        self.above = false;
        if self.since < p.min_step_s {
            return None;
        }
        let tilt_rate = self.tilt / self.since.max(1e-6);
        if p.max_tilt_rate > 0.0 && tilt_rate > p.max_tilt_rate {
            self.handled = self.handled.saturating_add(1);
            self.restart();
            // Handling is no gait: the group starts again.
            self.gait = GaitSums::ZERO;
            self.group = 0;
            return None;
        }
        self.group += 1;
        let mut gait = None;
        if self.group >= FACING_STEPS {
            gait = self.gait.correlation();
            if let Some(r) = gait {
                if p.facing_gain > 0.0 {
                    let e = p.facing_gain * (r - p.facing_mid);
                    self.facing = facing_update(self.facing, e);
                }
            }
            self.gait = GaitSums::ZERO;
            self.group = 0;
        }
        let n = self.n as f32;
        let turned = p.facing_gain > 0.0 && self.faces_back();
        let mut heading = libm::atan2f(self.sin, self.cos) + p.heading_offset;
        if turned {
            heading += core::f32::consts::PI;
        }
        heading = wrap(heading);
        let e = StepEvent {
            heading,
            length: p.step_m,
            field: [self.field[0] / n, self.field[1] / n],
            dt: self.since,
            tilt_rate,
            gait,
            turned,
        };
        self.restart();
        Some(e)
    }

    /// The next step's sums from nothing (the magnitude's filters and the
    /// last up direction kept).
    fn restart(&mut self) {
        self.since = 0.0;
        self.sin = 0.0;
        self.cos = 0.0;
        self.field = [0.0; 2];
        self.n = 0;
        self.tilt = 0.0;
    }
}

/// An angle wrapped to `(-pi, pi]`.
pub fn wrap(a: f32) -> f32 {
    let pi = core::f32::consts::PI;
    let mut a = a;
    if !a.is_finite() {
        return 0.0;
    }
    while a > pi {
        a -= 2.0 * pi;
    }
    while a <= -pi {
        a += 2.0 * pi;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    /// A walk at 2 steps a second: a bounce of 3 m/s^2 at 2 Hz, facing east.
    fn walk(seconds: f32, rate: f32) -> Vec<[f32; 3]> {
        let n = (seconds * rate) as usize;
        (0..n)
            .map(|i| {
                let t = i as f32 / rate;
                let b = 3.0 * libm::sinf(2.0 * core::f32::consts::PI * 2.0 * t);
                [0.0, 0.0, G + b]
            })
            .collect()
    }

    #[test]
    fn counts_the_steps_of_a_bounce() {
        let p = PdrParams::DEFAULT;
        let mut d = StepDetector::new();
        // East: the device's y axis turned -90 degrees about up.
        let s = libm::sinf(-core::f32::consts::FRAC_PI_4);
        let c = libm::cosf(-core::f32::consts::FRAC_PI_4);
        let q = [c, 0.0, 0.0, s];
        let steps: Vec<StepEvent> = walk(10.0, 50.0)
            .into_iter()
            .filter_map(|a| d.push(&p, a, q, [20.0, 0.0, -40.0], 0.02))
            .collect();
        assert!((19..=20).contains(&steps.len()), "{}", steps.len());
        for e in &steps[1..] {
            assert!(
                (e.heading - core::f32::consts::FRAC_PI_2).abs() < 1e-3,
                "{e:?}"
            );
            assert!((e.dt - 0.5).abs() < 0.05, "{e:?}");
            assert!((e.field[0] - 20.0).abs() < 1e-3 && (e.field[1] + 40.0).abs() < 1e-3);
        }
    }

    #[test]
    fn a_phone_waved_in_the_hand_is_no_step_where_there_is_a_limit() {
        // The same bounce, the device tumbling about its x axis at 3 rad/s
        // (a calibration figure), then walking level at 1 rad/s about up.
        let run = |max_tilt_rate: f32| {
            let p = PdrParams {
                max_tilt_rate,
                ..PdrParams::DEFAULT
            };
            let mut d = StepDetector::new();
            let mut walked = 0;
            let mut waved = 0;
            for (i, a) in walk(20.0, 50.0).into_iter().enumerate() {
                let t = i as f32 / 50.0;
                let (angle, axis) = if t < 10.0 {
                    (3.0 * t, [1.0, 0.0, 0.0])
                } else {
                    (1.0 * t, [0.0, 0.0, 1.0])
                };
                let (s, c) = (libm::sinf(angle / 2.0), libm::cosf(angle / 2.0));
                let q = [c, axis[0] * s, axis[1] * s, axis[2] * s];
                if let Some(e) = d.push(&p, a, q, [20.0, 0.0, -40.0], 0.02) {
                    // (The step that straddles t = 10 s is neither.)
                    if t < 10.0 {
                        waved += 1;
                        assert!(e.tilt_rate > 2.5, "{e:?}");
                    } else if t > 10.6 {
                        walked += 1;
                        assert!(e.tilt_rate < 0.01, "{e:?}");
                    }
                }
            }
            (waved, walked, d.handled())
        };
        let (waved, walked, handled) = run(0.0);
        assert!(
            waved >= 18 && walked >= 19 && handled == 0,
            "{waved} {walked}"
        );
        let (waved, walked2, handled) = run(1.0);
        assert_eq!((waved, walked2), (0, walked));
        assert!(handled >= 18, "{handled}");
    }

    /// A level walk facing north with the gait's surge: the vertical
    /// specific force bounces as [`walk`]'s, the forward one leads it by a
    /// quarter of a step (the body speeds up as it rises); `back` plays it
    /// backwards (the device still facing north, its walker going south).
    fn surging_walk(seconds: f32, back: bool) -> Vec<[f32; 3]> {
        let rate = 50.0;
        let n = (seconds * rate) as usize;
        let mut v: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let w = 2.0 * core::f32::consts::PI * 2.0 * i as f32 / rate;
                [0.0, 1.5 * libm::cosf(w), G + 3.0 * libm::sinf(w)]
            })
            .collect();
        if back {
            v.reverse();
        }
        v
    }

    #[test]
    fn the_gait_says_which_way_the_device_faces() {
        let run = |facing_gain: f32, back: bool| {
            let p = PdrParams {
                facing_gain,
                ..PdrParams::DEFAULT
            };
            let mut d = StepDetector::new();
            surging_walk(30.0, back)
                .into_iter()
                .filter_map(|a| d.push(&p, a, [1.0, 0.0, 0.0, 0.0], [20.0, 0.0, -40.0], 0.02))
                .collect::<Vec<_>>()
        };
        for back in [false, true] {
            let steps = run(10.0, back);
            assert!(steps.len() >= 55, "{}", steps.len());
            let groups: Vec<f32> = steps.iter().filter_map(|e| e.gait).collect();
            assert!(groups.len() >= 13, "{groups:?}");
            for r in &groups {
                // Forward: the surge goes with the bounce's rise.
                assert!(if back { *r < -0.9 } else { *r > 0.9 }, "{r}");
            }
            // Walking forward nothing is turned; backwards the second
            // group turns the heading round, and it stays turned.
            let first = steps.iter().position(|e| e.turned);
            if back {
                let k = first.expect("never turned");
                assert!(k <= 2 * FACING_STEPS as usize, "{k}");
                for e in &steps[k..] {
                    assert!(e.turned && (e.heading.abs() - core::f32::consts::PI).abs() < 1e-3);
                }
            } else {
                assert_eq!(first, None);
                assert!(steps.iter().all(|e| e.heading.abs() < 1e-3));
            }
            // Without a gain the evidence is there, and nothing is turned.
            let off = run(0.0, back);
            assert!(off.iter().any(|e| e.gait.is_some()) && off.iter().all(|e| !e.turned));
        }
    }

    #[test]
    fn the_facing_filter_holds_against_one_odd_group_and_cannot_overflow() {
        // Sure of forward, one group of strong contrary evidence does not
        // turn it; the update stays finite from any log-odds.
        let mut l = FACING_START;
        for _ in 0..20 {
            l = facing_update(l, 5.0);
        }
        assert!(facing_update(l, -5.0) > 0.0, "{l}");
        for l in [-1e30, -50.0, 0.0, 50.0, 1e30] {
            let v = facing_update(l, 0.0);
            assert!(v.is_finite() && v.abs() <= 7.0, "{l} -> {v}");
        }
    }

    #[test]
    fn standing_still_is_no_step() {
        let p = PdrParams::DEFAULT;
        let mut d = StepDetector::new();
        let n = (0..500)
            .filter_map(|i| {
                let jitter = 0.2 * libm::sinf(i as f32);
                d.push(
                    &p,
                    [0.0, 0.0, G + jitter],
                    [1.0, 0.0, 0.0, 0.0],
                    [0.0; 3],
                    0.02,
                )
            })
            .count();
        assert_eq!(n, 0);
    }

    #[test]
    fn angles_wrap() {
        let pi = core::f32::consts::PI;
        assert!((wrap(3.0 * pi) - pi).abs() < 1e-5);
        assert!((wrap(-1.5 * pi) - 0.5 * pi).abs() < 1e-5);
        assert_eq!(wrap(f32::NAN), 0.0);
    }
}

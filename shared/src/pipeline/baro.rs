//! The barometer's height: how far the walker has gone up or down since
//! the walk began, from the pressure's change within the walk.
//!
//! Absolute pressure is not trusted: the weather moves it by more than a
//! floor's 0.4 hPa between days (and by about 1 hPa an hour within one), so
//! the height is relative to the walk's own first second. Each pressure is
//! smoothed ([`TAU_S`]) and the height is `H ln(p0 / p)`, `H` the air's
//! scale height ([`SCALE_HEIGHT_M`]). The board's barometer gives a
//! pressure at [`RATE_HZ`] (the board's driver is set to it); the host
//! replays a trace's at the same readings, so both compute the same
//! heights.

use serde::{Deserialize, Serialize};

use crate::limits::PRESSURE_HPA;

/// Pressures a second: 10, as IPIN's phones log `PRES`; a floor takes
/// several seconds to climb.
pub const RATE_HZ: u32 = 10;

/// The air's scale height at 15 degrees C (`R T / (g M)`, the standard
/// atmosphere's sea-level temperature), metres: pressure falls by `1/e`
/// over it, 0.12 hPa a metre near the ground. 15 degrees C either way
/// moves it by 5%, a floor of 3 m by 0.15 m.
pub const SCALE_HEIGHT_M: f32 = 8434.5;

/// The smoothing's time constant, seconds: the barometer's noise (0.01 to
/// 0.03 hPa, 0.1 to 0.25 m) falls to a few centimetres, while a flight of
/// stairs (3 m in 5 s or more) is followed within a second.
pub const TAU_S: f32 = 1.0;

/// Pressures averaged for the walk's reference: its first second.
pub const REFERENCE_READINGS: u32 = RATE_HZ;

/// Pressures the climb rate is taken over ([`Barometer::climb_mps`]): 2 s.
/// A flight of stairs lasts longer; over a shorter span the smoothed
/// height's noise is as large as a stair walker's climb (IPIN's survey
/// walks, all on one floor: 0.16 m/s at the 95th percentile over a step's
/// 0.55 s, 0.11 m/s over 2 s).
pub const CLIMB_SPAN: usize = 2 * RATE_HZ as usize;

/// The height tracker.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Barometer {
    /// The smoothed pressure, hPa, from the first reading on.
    smooth: Option<f32>,
    /// The sum of the first pressures, and how many, until the reference
    /// is set.
    sum: f32,
    n: u32,
    /// The walk's reference pressure, hPa.
    reference: Option<f32>,
    /// Pressures taken.
    pub readings: u32,
    /// Pressures refused: not a number, or outside the barometer's range
    /// ([`PRESSURE_HPA`]).
    pub refused: u32,
    /// The last heights, a ring ([`Barometer::climb_mps`]): where the
    /// next goes, and how many have been put in it.
    heights: [f32; CLIMB_SPAN + 1],
    next: u8,
    taken: u32,
}

impl Barometer {
    /// Nothing read yet.
    pub const fn new() -> Self {
        Barometer {
            smooth: None,
            sum: 0.0,
            n: 0,
            reference: None,
            readings: 0,
            refused: 0,
            heights: [0.0; CLIMB_SPAN + 1],
            next: 0,
            taken: 0,
        }
    }

    /// One pressure, hPa; false (and counted) when it is refused.
    pub fn push(&mut self, hpa: f32) -> bool {
        if !PRESSURE_HPA.contains(hpa as f64) {
            self.refused += 1;
            return false;
        }
        self.readings += 1;
        let alpha = 1.0 / (1.0 + TAU_S * RATE_HZ as f32);
        self.smooth = Some(match self.smooth {
            None => hpa,
            Some(s) => s + alpha * (hpa - s),
        });
        if self.reference.is_none() {
            self.sum += hpa;
            self.n += 1;
            if self.n >= REFERENCE_READINGS {
                self.reference = Some(self.sum / self.n as f32);
            }
        }
        if let Some(h) = self.height_m() {
            self.heights[usize::from(self.next)] = h;
            self.next = ((usize::from(self.next) + 1) % self.heights.len()) as u8;
            self.taken = self.taken.saturating_add(1);
        }
        true
    }

    /// How fast the walker climbs, m/s (negative going down): the height's
    /// change over the last [`CLIMB_SPAN`] pressures, at [`RATE_HZ`];
    /// `None` until that many heights have come.
    pub fn climb_mps(&self) -> Option<f32> {
        let n = self.heights.len();
        if (self.taken as usize) < n {
            return None;
        }
        // The ring is full: the oldest is where the next goes.
        let i = usize::from(self.next);
        let (now, then) = (self.heights[(i + n - 1) % n], self.heights[i]);
        Some((now - then) * RATE_HZ as f32 / CLIMB_SPAN as f32)
    }

    /// Metres above where the walk began (negative below); `None` until
    /// the reference second has been read.
    pub fn height_m(&self) -> Option<f32> {
        let (p0, p) = (self.reference?, self.smooth?);
        Some(SCALE_HEIGHT_M * libm::logf(p0 / p))
    }
}

/// The most floors a weight file names.
pub const MAX_FLOORS: usize = 16;

/// How much nearer another floor's level must be than the current
/// floor's before the walker is taken to be on it, metres: five times the
/// smoothed height's noise (about 0.05 m standing, IPIN's phones), well
/// under half a floor.
pub const HYSTERESIS_M: f32 = 0.25;

/// A stair walker's climb, m/s: a riser of 0.17 m (building codes: 0.15
/// to 0.19) at about 1.6 steps a second.
pub const STAIR_CLIMB_MPS: f32 = 0.27;
/// Its spread, m/s: risers and cadences from 0.15 m at 1.2 steps a second
/// to 0.19 m at 2.
pub const STAIR_CLIMB_SIGMA_MPS: f32 = 0.08;
/// How far a step on stairs goes across, metres: a stair's going (building
/// codes: 0.25 to 0.32; `2 rise + going` about 0.63 m with a 0.17 m rise).
pub const STAIR_GOING_M: f32 = 0.28;

/// Steps on stairs (weight file version 13): where the barometer says the
/// walker climbs as one does on stairs, a step goes a stair's going across
/// ([`STAIR_GOING_M`]), not a stride. The climb rate of walking on one
/// floor (`flat_sigma_mps`, the spread of [`Barometer::climb_mps`] on the
/// survey's walks, all on their floor) against a stair walker's
/// ([`STAIR_CLIMB_MPS`] and [`STAIR_CLIMB_SIGMA_MPS`]) gives each step's
/// odds of being on stairs; the step's length is the mean of the two
/// lengths by them, so that no threshold decides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Climb {
    /// The spread of the climb rate walking on one floor, m/s.
    pub flat_sigma_mps: f32,
}

impl Climb {
    /// Whether the spread is in range: 1 mm/s to 1 m/s.
    pub fn is_valid(&self) -> bool {
        (0.001..=1.0).contains(&self.flat_sigma_mps)
    }

    /// The odds, 0 to 1, that a step taken climbing at `rate` m/s (either
    /// way) is on stairs, even odds before the rate is seen.
    pub fn stairs(&self, rate: f32) -> f32 {
        let v = libm::fabsf(rate);
        let sf = self.flat_sigma_mps;
        let z = v / sf;
        let flat = libm::expf(-0.5 * z * z) / sf;
        let d = (v - STAIR_CLIMB_MPS) / STAIR_CLIMB_SIGMA_MPS;
        let stairs = libm::expf(-0.5 * d * d) / STAIR_CLIMB_SIGMA_MPS;
        let total = flat + stairs;
        if total > 0.0 {
            stairs / total
        } else {
            // Far beyond both (a lift, say): not a walker's steps on stairs.
            0.0
        }
    }

    /// How far across a step of `step_m` goes, climbing at `rate` m/s.
    pub fn across(&self, step_m: f32, rate: f32) -> f32 {
        let p = self.stairs(rate);
        step_m + p * (STAIR_GOING_M - step_m)
    }
}

/// A building's floors (weight file version 12): each floor's number and
/// its level, metres (any datum; only differences count), by number
/// upwards with levels rising at least [`MIN_FLOOR_M`] a floor. Six bytes
/// a floor, read in place: the number (`i16`, little-endian), the level
/// (`f32`, little-endian).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Floors<'a> {
    /// The records.
    #[serde(borrow)]
    pub records: &'a [u8],
}

/// The least rise from one floor to the next, metres.
pub const MIN_FLOOR_M: f32 = 1.5;

/// What [`Floors::fault`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum FloorsFault {
    /// The bytes end inside a record.
    Partial,
    /// Not 1 to [`MAX_FLOORS`] floors: how many.
    Count(usize),
    /// Floor `k`'s level is not finite, or beyond 1 km.
    Level(usize),
    /// Floor `k`'s number is not above floor `k - 1`'s.
    Order(usize),
    /// Floor `k` is less than [`MIN_FLOOR_M`] above floor `k - 1`.
    Rise(usize),
    /// The file's own floor is not among them.
    Own(i16),
}

impl Floors<'_> {
    /// Floors named.
    pub fn len(&self) -> usize {
        self.records.len() / 6
    }

    /// Whether it names none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Floor `k`: its number and level.
    pub fn get(&self, k: usize) -> Option<(i16, f32)> {
        let r = self.records.get(6 * k..6 * k + 6)?;
        Some((
            i16::from_le_bytes([r[0], r[1]]),
            f32::from_le_bytes([r[2], r[3], r[4], r[5]]),
        ))
    }

    /// Every floor in turn: its number and level.
    pub fn iter(&self) -> impl Iterator<Item = (i16, f32)> + '_ {
        (0..self.len()).filter_map(|k| self.get(k))
    }

    /// The level of floor `floor`.
    pub fn level_of(&self, floor: i16) -> Option<f32> {
        self.iter().find(|(f, _)| *f == floor).map(|(_, l)| l)
    }

    /// What is wrong with the records, if anything: whole records, 1 to
    /// [`MAX_FLOORS`] floors, by number upwards, levels finite (within
    /// 1 km) and rising at least [`MIN_FLOOR_M`] a floor, and `own`, where
    /// given, among them.
    pub fn fault(&self, own: Option<i16>) -> Option<FloorsFault> {
        if self.records.len() % 6 != 0 {
            return Some(FloorsFault::Partial);
        }
        if self.is_empty() || self.len() > MAX_FLOORS {
            return Some(FloorsFault::Count(self.len()));
        }
        let mut prev: Option<(i16, f32)> = None;
        for (k, (f, l)) in self.iter().enumerate() {
            if !(l.is_finite() && l.abs() <= 1000.0) {
                return Some(FloorsFault::Level(k));
            }
            if let Some((pf, pl)) = prev {
                if f <= pf {
                    return Some(FloorsFault::Order(k));
                }
                if l - pl < MIN_FLOOR_M {
                    return Some(FloorsFault::Rise(k));
                }
            }
            prev = Some((f, l));
        }
        match own {
            Some(own) if self.level_of(own).is_none() => Some(FloorsFault::Own(own)),
            _ => None,
        }
    }

    /// Whether [`Floors::fault`] finds nothing, `own` among the floors.
    pub fn is_valid(&self, own: i16) -> bool {
        self.fault(Some(own)).is_none()
    }

    /// The records of `floors` (number, level), as the host writes them.
    #[cfg(feature = "std")]
    pub fn encode(floors: &[(i16, f32)]) -> std::vec::Vec<u8> {
        floors
            .iter()
            .flat_map(|(f, l)| f.to_le_bytes().into_iter().chain(l.to_le_bytes()))
            .collect()
    }
}

/// Which floor the walker is on: the floor it started on, then the floor
/// whose level is nearest the start's level plus the barometer's height,
/// once nearer than the current floor's by [`HYSTERESIS_M`].
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct FloorTracker {
    /// The floor now.
    pub floor: i16,
    start_level: f32,
}

impl FloorTracker {
    /// On `floor` of `floors`; `None` where `floors` does not name it.
    pub fn new(floors: &Floors<'_>, floor: i16) -> Option<Self> {
        Some(FloorTracker {
            floor,
            start_level: floors.level_of(floor)?,
        })
    }

    /// The floor at `height_m` above where the walk began.
    pub fn update(&mut self, floors: &Floors<'_>, height_m: f32) -> i16 {
        let level = self.start_level + height_m;
        let Some(here) = floors.level_of(self.floor) else {
            return self.floor;
        };
        let mut best = (self.floor, (level - here).abs());
        for (f, l) in floors.iter() {
            let d = (level - l).abs();
            if d < best.1 {
                best = (f, d);
            }
        }
        if best.0 != self.floor && (level - here).abs() - best.1 > HYSTERESIS_M {
            self.floor = best.0;
        }
        self.floor
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pressure at `z` metres above a level at `p0` hPa.
    fn at(p0: f32, z: f32) -> f32 {
        p0 * libm::expf(-z / SCALE_HEIGHT_M)
    }

    #[test]
    fn a_climb_reads_as_its_height_after_the_smoothing() {
        let mut b = Barometer::new();
        let hz = RATE_HZ as f32;
        // 2 s standing, 6 m up over 10 s, 5 s standing.
        let z = |t: f32| (0.6 * (t - 2.0)).clamp(0.0, 6.0);
        let mut k = 0;
        while (k as f32) < 17.0 * hz {
            let t = k as f32 / hz;
            assert!(b.push(at(1003.0, z(t))));
            if k + 1 < REFERENCE_READINGS {
                assert_eq!(b.height_m(), None);
            }
            if (t - 1.9).abs() < 0.01 {
                assert!(b.height_m().unwrap().abs() < 0.01);
            }
            k += 1;
        }
        let h = b.height_m().unwrap();
        assert!((h - 6.0).abs() < 0.02, "{h}");
    }

    /// The climb rate is the height's change over the last 2 s: none
    /// before the ring is full, the stairs' rate on a steady climb (either
    /// way), about nothing standing; a refused pressure leaves it as it was.
    #[test]
    fn the_climb_rate_is_the_height_s_change_over_two_seconds() {
        let hz = RATE_HZ as f32;
        for rate in [0.3f32, -0.3] {
            let mut b = Barometer::new();
            // 3 s standing, then 10 s climbing at `rate`.
            let z = |t: f32| rate * (t - 3.0).max(0.0);
            let mut k = 0u32;
            let mut seen = 0;
            while (k as f32) < 13.0 * hz {
                let t = k as f32 / hz;
                b.push(at(1013.0, z(t)));
                match b.climb_mps() {
                    None => assert!(k < REFERENCE_READINGS + CLIMB_SPAN as u32, "{k}"),
                    Some(v) if t < 2.9 => assert!(v.abs() < 1e-3, "{t} {v}"),
                    // The smoothing's lag (1 s) is behind, the climb steady.
                    Some(v) if t > 9.0 => {
                        assert!((v - rate).abs() < 0.01, "{t} {v}");
                        seen += 1;
                    }
                    Some(_) => {}
                }
                k += 1;
            }
            assert!(seen > 30);
            let before = b.climb_mps();
            assert!(!b.push(f32::NAN));
            assert_eq!(b.climb_mps(), before);
        }
    }

    /// Steps on stairs: a climb of a stair walker's rate is stairs, a
    /// flat walk's noise is not, and a step goes its stride or the going
    /// by the odds; a climb far beyond a walker's (a lift) is no stairs.
    #[test]
    fn a_stair_walker_s_climb_makes_steps_of_a_going() {
        let c = Climb {
            flat_sigma_mps: 0.05,
        };
        assert!(c.is_valid());
        assert!(c.stairs(0.0) < 0.01);
        assert!(c.stairs(0.05) < 0.05);
        for v in [0.25f32, -0.27, 0.35] {
            assert!(c.stairs(v) > 0.99, "{v}");
        }
        let mid = c.stairs(0.15);
        assert!(mid > 0.0 && mid < 1.0);
        assert!((c.across(0.6, 0.0) - 0.6).abs() < 1e-3);
        assert!((c.across(0.6, 0.3) - STAIR_GOING_M).abs() < 1e-3);
        let a = c.across(0.6, 0.15);
        assert!(a > STAIR_GOING_M && a < 0.6);
        assert_eq!(c.stairs(50.0), 0.0);
        for bad in [0.0, 2.0, f32::NAN] {
            assert!(!Climb {
                flat_sigma_mps: bad
            }
            .is_valid());
        }
    }

    #[test]
    fn the_weather_level_does_not_matter() {
        let (mut a, mut b) = (Barometer::new(), Barometer::new());
        for k in 0..100 {
            let z = k as f32 * 0.05;
            a.push(at(990.0, z));
            b.push(at(1030.0, z));
        }
        let (ha, hb) = (a.height_m().unwrap(), b.height_m().unwrap());
        assert!((ha - hb).abs() < 0.01, "{ha} {hb}");
    }

    fn floors(v: &[(i16, f32)]) -> std::vec::Vec<u8> {
        Floors::encode(v)
    }

    #[test]
    fn floors_are_checked() {
        let ok = floors(&[(-2, -7.0), (-1, -3.5), (0, 0.0)]);
        let f = Floors { records: &ok };
        assert_eq!(
            (f.len(), f.get(1), f.level_of(0)),
            (3, Some((-1, -3.5)), Some(0.0))
        );
        assert!(f.is_valid(0) && f.is_valid(-2));
        assert!(!f.is_valid(1), "its own floor not among them");
        for bad in [
            floors(&[(0, 0.0), (-1, -3.5)]),
            floors(&[(0, 0.0), (1, 1.0)]),
            floors(&[(0, 0.0), (0, 3.5)]),
            floors(&[(0, f32::NAN)]),
            floors(&[(0, 2000.0)]),
            std::vec::Vec::new(),
        ] {
            assert!(!Floors { records: &bad }.is_valid(0), "{bad:?}");
        }
        assert!(!Floors { records: &ok[..5] }.is_valid(0));
        // What each refusal is.
        let fault = |v: &[(i16, f32)]| {
            Floors {
                records: &floors(v),
            }
            .fault(None)
        };
        assert_eq!(fault(&[(0, 0.0), (-1, -3.5)]), Some(FloorsFault::Order(1)));
        assert_eq!(fault(&[(0, 0.0), (1, 1.0)]), Some(FloorsFault::Rise(1)));
        assert_eq!(fault(&[(0, f32::NAN)]), Some(FloorsFault::Level(0)));
        assert_eq!(fault(&[]), Some(FloorsFault::Count(0)));
        assert_eq!(
            Floors { records: &ok[..5] }.fault(None),
            Some(FloorsFault::Partial)
        );
        assert_eq!(f.fault(Some(1)), Some(FloorsFault::Own(1)));
        assert_eq!(f.fault(None), None);
        let many: std::vec::Vec<(i16, f32)> = (0..17).map(|k| (k, 3.0 * k as f32)).collect();
        assert!(!Floors {
            records: &floors(&many)
        }
        .is_valid(0));
    }

    #[test]
    fn the_tracker_follows_the_height_between_floors_with_hysteresis() {
        let rec = floors(&[(-2, -6.0), (-1, -3.0), (0, 0.0), (1, 4.0)]);
        let f = Floors { records: &rec };
        let mut t = FloorTracker::new(&f, 0).unwrap();
        assert!(FloorTracker::new(&f, 5).is_none());
        assert_eq!(t.update(&f, -1.2), 0);
        // Nearer -1 (-3) than 0 by less than the hysteresis: still 0.
        assert_eq!(t.update(&f, -1.6), 0);
        assert_eq!(t.update(&f, -1.8), -1);
        // Back up a little: still -1.
        assert_eq!(t.update(&f, -1.4), -1);
        assert_eq!(t.update(&f, -5.9), -2);
        // A floor's height at once (a lift): the nearest floor.
        assert_eq!(t.update(&f, 0.1), 0);
        // Levels need not be evenly spaced: 1 is 4 m up.
        assert_eq!(t.update(&f, 2.1), 0);
        assert_eq!(t.update(&f, 2.3), 1);
    }

    #[test]
    fn bad_pressures_are_refused_and_counted() {
        let mut b = Barometer::new();
        for p in [f32::NAN, f32::INFINITY, 0.0, 100.0, 2000.0] {
            assert!(!b.push(p));
        }
        assert_eq!((b.refused, b.readings, b.height_m()), (5, 0, None));
        for _ in 0..REFERENCE_READINGS {
            b.push(976.87);
        }
        assert!(!b.push(f32::NAN));
        assert_eq!(b.height_m(), Some(0.0));
    }
}

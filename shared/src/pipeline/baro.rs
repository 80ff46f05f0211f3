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
        true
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

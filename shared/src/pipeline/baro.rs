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

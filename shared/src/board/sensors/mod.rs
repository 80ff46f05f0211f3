//! The sensors of the reference board (ST's X-NUCLEO-IKS01A2 on a Nucleo):
//! the LSM6DSL accelerometer + gyroscope ([`lsm6dsl`], our driver), the
//! LSM303AGR magnetometer (eldruin's `lsm303agr` crate on the board) and
//! the LPS22HB barometer ([`lps22hb`], our driver).
//!
//! Counts to units, and units to counts for the trace replayer, are here
//! once: the board's drivers turn counts into units with these functions,
//! and `magloc predict` runs a trace through [`round_trip`] so that the host
//! sees exactly the readings the board sees.

pub mod bus;
pub mod lps22hb;
pub mod lsm6dsl;

/// The board's barometer rate: the pipeline's ([`crate::pipeline::baro::RATE_HZ`]).
pub const BAROMETER_RATE: lps22hb::DataRate = lps22hb::DataRate::Hz10;
const _: () = assert!(BAROMETER_RATE.hz() == crate::pipeline::baro::RATE_HZ);

/// Whether a barometer converting at `baro_hz` has a new pressure by
/// reading `k` of a stream at `rate_hz` that it had not by reading
/// `k - 1` (both started together, conversion `j` at `j / baro_hz`
/// seconds, reading `k` at `k / rate_hz`): the readings the replayer
/// loads a pressure with, and the host takes one at. In milli-hertz
/// integers, so that host and board agree exactly.
pub fn barometer_due(k: u32, rate_hz: f32, baro_hz: u32) -> bool {
    let rate = (rate_hz * 1000.0) as u64;
    if rate == 0 || baro_hz == 0 {
        return false;
    }
    let done = |k: u64| k * u64::from(baro_hz) * 1000 / rate;
    k == 0 || done(u64::from(k)) > done(u64::from(k) - 1)
}

use crate::pipeline::reading::Reading;

/// LSM303AGR magnetometer sensitivity: 1.5 mgauss = 150 nT per count (the
/// `lsm303agr` crate's `MagneticField::x_nt` multiplies by the same); declared
/// with the reading, where the health checks take it from.
pub use crate::pipeline::reading::MAG_NT_PER_COUNT;

/// A magnetometer reading in nT (as the `lsm303agr` crate gives it) to uT.
pub fn mag_ut_from_nt(nt: [i32; 3]) -> [f32; 3] {
    nt.map(|v| v as f32 * 0.001)
}

/// uT to LSM303AGR counts, rounded and saturated.
pub fn mag_counts_from_ut(ut: [f32; 3]) -> [i16; 3] {
    ut.map(|v| saturate(v * 1000.0 / MAG_NT_PER_COUNT as f32))
}

/// Rounds half away from zero and saturates to `i16` (NaN gives 0).
pub fn saturate(v: f32) -> i16 {
    let r = libm::roundf(v);
    if r.is_nan() {
        0
    } else {
        r.clamp(i16::MIN as f32, i16::MAX as f32) as i16
    }
}

/// The sensors' settings: what the drivers configure and the replayer and
/// the host assume.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Settings {
    /// Accelerometer range.
    pub acc: lsm6dsl::AccelRange,
    /// Gyroscope range.
    pub gyro: lsm6dsl::GyroRange,
}

impl Settings {
    /// The board's: +-4 g and +-1000 dps, which a walking phone or a robot
    /// stays inside (IPIN's repetition-3 walks peak at 2.3 g, 760 dps).
    pub const BOARD: Settings = Settings {
        acc: lsm6dsl::AccelRange::G4,
        gyro: lsm6dsl::GyroRange::Dps1000,
    };
}

/// Raw counts of one reading, as the registers hold them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Counts {
    /// Accelerometer.
    pub acc: [i16; 3],
    /// Gyroscope.
    pub gyro: [i16; 3],
    /// Magnetometer.
    pub mag: [i16; 3],
}

impl Counts {
    /// A reading in SI units (m/s^2, rad/s, uT) to counts.
    pub fn of(r: &Reading, s: Settings) -> Counts {
        Counts {
            acc: r.acc.map(|v| saturate(v / s.acc.ms2_per_count())),
            gyro: r.gyro.map(|v| saturate(v / s.gyro.rads_per_count())),
            mag: mag_counts_from_ut(r.mag),
        }
    }

    /// Counts to SI units, as the board's drivers convert them.
    pub fn reading(&self, s: Settings) -> Reading {
        Reading {
            acc: s.acc.to_ms2(self.acc),
            gyro: s.gyro.to_rads(self.gyro),
            mag: mag_ut_from_nt(self.mag.map(|c| c as i32 * MAG_NT_PER_COUNT)),
        }
    }
}

/// What the board reads for `r`: counts and back.
pub fn round_trip(r: &Reading, s: Settings) -> Reading {
    Counts::of(r, s).reading(s)
}

/// Whether a recorded reading (a trace's sample) is taken as it was
/// recorded rather than through the board's counts: a field in another
/// sensor's own unit (Aalto's Trivisio, |m| ~ 0.8, which 0.15 uT a count
/// would leave 5 counts), and a reading with an axis that is not
/// physical ([`crate::limits::physical`]: a NaN, which counts would turn
/// into a plausible zero), so that the health checks see it and drop it as
/// implausible. The replaying board and `magloc predict` both ask this.
pub fn taken_as_recorded(raw: &Reading, sensors: crate::pipeline::health::Sensors) -> bool {
    !sensors.through_counts() || !crate::limits::physical(&raw.acc, &raw.gyro, &raw.mag, true)
}

/// What the board reads for a recorded reading: [`round_trip`], or the
/// reading as recorded where [`taken_as_recorded`].
pub fn replayed(raw: &Reading, sensors: crate::pipeline::health::Sensors, s: Settings) -> Reading {
    if taken_as_recorded(raw, sensors) {
        *raw
    } else {
        round_trip(raw, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_barometer_is_due_at_its_own_rate() {
        let due = |rate: f32, hz: u32| -> std::vec::Vec<u32> {
            (0..20).filter(|&k| barometer_due(k, rate, hz)).collect()
        };
        assert_eq!(due(50.0, 10), [0, 5, 10, 15]);
        assert_eq!(
            due(50.0, 25),
            (0..20).step_by(2).collect::<std::vec::Vec<_>>()
        );
        // Faster than the readings: a new pressure at every one.
        assert_eq!(due(50.0, 75), (0..20).collect::<std::vec::Vec<_>>());
        // 10 Hz against 30 Hz: every third reading.
        assert_eq!(due(30.0, 10), [0, 3, 6, 9, 12, 15, 18]);
        assert!(due(0.0, 10).is_empty() && due(50.0, 0).is_empty());
    }
}

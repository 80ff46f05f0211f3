//! The physical world's ranges, once for the host and the board.
//!
//! Two kinds of bound live here. The *physical* ranges say what a value can
//! be at all: a latitude beyond 90 degrees, a position 10^8 m from its
//! frame's origin, an accelerometer axis at 100 g are not readings of a
//! device in a building but a broken file. The host's importers and options
//! refuse such values by name, and the board's health checks drop a reading
//! with such an axis ([`crate::pipeline::health::plausible`]), so that
//! neither takes what the other refuses. The *plausible* ranges are
//! narrower: what the pipeline takes as a working sensor on Earth (the
//! field's magnitude, the specific force). A reading outside them is a real
//! but unusable reading (a magnet on the phone, a fall): the importers keep
//! it and both sides drop it and count it, in [`crate::pipeline::health`].
//!
//! The lowest room, with [`crate::error`]: it builds on nothing.

/// A closed range of `f64` with its name and unit, for messages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// What the value is, as an error names it.
    pub name: &'static str,
    /// Its unit.
    pub unit: &'static str,
    /// The least value accepted.
    pub lo: f64,
    /// The greatest value accepted.
    pub hi: f64,
}

impl Range {
    /// Whether `v` is finite and in `lo..=hi` (NaN is never in range).
    pub fn contains(&self, v: f64) -> bool {
        v >= self.lo && v <= self.hi
    }

    /// Whether every value of `v` is in range.
    pub fn contains_all(&self, v: &[f32]) -> bool {
        v.iter().all(|&x| self.contains(x as f64))
    }
}

impl core::fmt::Display for Range {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} from {} to {} {}",
            self.name, self.lo, self.hi, self.unit
        )
    }
}

/// Latitude, WGS-84.
pub const LATITUDE_DEG: Range = Range {
    name: "latitude",
    unit: "degrees",
    lo: -90.0,
    hi: 90.0,
};

/// Longitude, WGS-84.
pub const LONGITUDE_DEG: Range = Range {
    name: "longitude",
    unit: "degrees",
    lo: -180.0,
    hi: 180.0,
};

/// A coordinate of a position in a local frame: within 100 km of its
/// origin (a building, a campus; a local tangent plane is not meant to
/// reach further).
pub const POSITION_M: Range = Range {
    name: "a position coordinate",
    unit: "m",
    lo: -100_000.0,
    hi: 100_000.0,
};

/// An accelerometer axis: the widest range of phone and board IMUs, +-16 g.
pub const ACC_AXIS_MS2: Range = Range {
    name: "an accelerometer axis",
    unit: "m/s^2",
    lo: -16.0 * 9.806_65,
    hi: 16.0 * 9.806_65,
};

/// A gyroscope axis: the widest range of phone and board IMUs, +-4000 dps.
pub const GYRO_AXIS_RADS: Range = Range {
    name: "a gyroscope axis",
    unit: "rad/s",
    lo: -4000.0 * core::f64::consts::PI / 180.0,
    hi: 4000.0 * core::f64::consts::PI / 180.0,
};

/// A magnetometer axis in uT: the LSM303AGR's full scale (49.152 gauss)
/// and the widest phone magnetometers' (+-4,912 uT) are inside it.
pub const MAG_AXIS_UT: Range = Range {
    name: "a magnetometer axis",
    unit: "uT",
    lo: -5_000.0,
    hi: 5_000.0,
};

/// The field's magnitude of a working magnetometer on Earth, indoors: the
/// Earth's 25-65 uT bent by steel, never near zero, and below what a
/// magnet held to the phone gives. Plausible, not physical: see the module.
pub const FIELD_UT: Range = Range {
    name: "the field's magnitude",
    unit: "uT",
    lo: 5.0,
    hi: 500.0,
};

/// The specific force's magnitude of a device carried or driven: above
/// free fall, below the board's +-4 g range. Plausible, not physical.
pub const FORCE_G: Range = Range {
    name: "the specific force's magnitude",
    unit: "g",
    lo: 0.2,
    hi: 3.9,
};

/// Air pressure: the range of the board's barometer (the LPS22HB's 260 to
/// 1260 hPa), from about 10 km up to below the Dead Sea's shore.
pub const PRESSURE_HPA: Range = Range {
    name: "an air pressure",
    unit: "hPa",
    lo: 260.0,
    hi: 1_260.0,
};

/// A sample rate.
pub const RATE_HZ: Range = Range {
    name: "a sample rate",
    unit: "Hz",
    lo: 1.0,
    hi: 1_000.0,
};

/// A sample's time from its trace's clock origin: a recording of at most
/// ten days.
pub const TRACE_TIME_S: Range = Range {
    name: "a sample's time",
    unit: "s",
    lo: 0.0,
    hi: 864_000.0,
};

/// Whether a reading's every axis is physically possible (finite, and
/// within [`ACC_AXIS_MS2`], [`GYRO_AXIS_RADS`]; the field within
/// [`MAG_AXIS_UT`] where `field_in_ut`, finite otherwise).
pub fn physical(acc: &[f32; 3], gyro: &[f32; 3], mag: &[f32; 3], field_in_ut: bool) -> bool {
    ACC_AXIS_MS2.contains_all(acc)
        && GYRO_AXIS_RADS.contains_all(gyro)
        && field_physical(mag, field_in_ut)
}

/// Whether a field's every axis is physical: within [`MAG_AXIS_UT`] where
/// `in_ut`, finite otherwise (a sensor's own unit).
pub fn field_physical(mag: &[f32; 3], in_ut: bool) -> bool {
    if in_ut {
        MAG_AXIS_UT.contains_all(mag)
    } else {
        mag.iter().all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_and_infinities_are_never_in_range() {
        for r in [
            LATITUDE_DEG,
            LONGITUDE_DEG,
            POSITION_M,
            ACC_AXIS_MS2,
            GYRO_AXIS_RADS,
            MAG_AXIS_UT,
            FIELD_UT,
            FORCE_G,
            PRESSURE_HPA,
            RATE_HZ,
            TRACE_TIME_S,
        ] {
            assert!(!r.contains(f64::NAN), "{r}");
            assert!(!r.contains(f64::INFINITY), "{r}");
            assert!(!r.contains(f64::NEG_INFINITY), "{r}");
            assert!(r.contains(r.lo) && r.contains(r.hi), "{r}");
            assert!(!r.contains(r.hi * 1.01 + 1.0), "{r}");
        }
        assert!(!LATITUDE_DEG.contains(999.0));
        assert!(LATITUDE_DEG.contains(49.46));
    }

    #[test]
    fn a_reading_with_one_bad_axis_is_not_physical() {
        let (acc, gyro, mag) = ([0.0, 0.0, 9.81], [0.1, 0.0, -0.2], [20.0, 0.0, -40.0]);
        assert!(physical(&acc, &gyro, &mag, true));
        assert!(!physical(&acc, &gyro, &[f32::NAN, 0.0, -40.0], true));
        assert!(!physical(&acc, &[0.0, f32::INFINITY, 0.0], &mag, true));
        assert!(!physical(&[0.0, 0.0, 2000.0], &gyro, &mag, true));
        assert!(!physical(&acc, &gyro, &[9000.0, 0.0, 0.0], true));
        // A field in a sensor's own unit is judged finite only.
        assert!(physical(&acc, &gyro, &[9000.0, 0.0, 0.0], false));
        assert!(!physical(&acc, &gyro, &[f32::NAN, 0.0, 0.0], false));
    }
}

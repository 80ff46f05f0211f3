//! What the pipeline takes in: one reading of the sensors.
//!
//! The lowest room of [`crate::pipeline`]: the sensor drivers
//! ([`crate::board`]), the replayer and the health checks build on it, and it
//! builds on nothing.

/// One reading of the sensors, in SI units in the device's frame:
/// specific force in m/s^2, angular rate in rad/s, field in uT (or the
/// training data's unit).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Reading {
    /// Accelerometer.
    pub acc: [f32; 3],
    /// Gyroscope.
    pub gyro: [f32; 3],
    /// Magnetometer.
    pub mag: [f32; 3],
}

/// The board's magnetometer (LSM303AGR) resolution: nT per count (1.5 mgauss;
/// the `lsm303agr` crate's `MagneticField::x_nt` multiplies by the same). The
/// health checks judge full scale by it; the board's driver converts by it.
pub const MAG_NT_PER_COUNT: i32 = 150;

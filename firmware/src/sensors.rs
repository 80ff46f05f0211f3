//! The board's sensors on one I2C bus: LSM6DSL (accelerometer and
//! gyroscope, magloc's driver) and LSM303AGR (magnetometer, the `lsm303agr`
//! crate), configured for the model's sample rate, and the LPS22HB
//! barometer (magloc's driver) at its own rate, read into SI units with
//! `magloc-shared`'s conversions. A board without a working barometer
//! carries on without pressure.

use core::cell::RefCell;

use critical_section::Mutex;
use embedded_hal::i2c::I2c;
use embedded_hal_bus::i2c::CriticalSectionDevice;
use lsm303agr::{mode, Lsm303agr, MagMode, MagOutputDataRate};
use magloc_shared::board::sensors::lps22hb::{self, Lps22hb};
use magloc_shared::board::sensors::lsm6dsl::{self, DataRate, Lsm6dsl};
use magloc_shared::board::sensors::{mag_ut_from_nt, Settings, BAROMETER_RATE};
use magloc_shared::pipeline::locator::Reading;

type Agr<'a, B> = Lsm303agr<
    lsm303agr::interface::I2cInterface<CriticalSectionDevice<'a, B>>,
    mode::MagContinuous,
>;

/// Why the sensors failed; `E` is the bus error.
#[derive(Debug, defmt::Format)]
pub enum SensorError<E> {
    /// The IMU.
    Imu(lsm6dsl::Error<E>),
    /// The magnetometer (the `lsm303agr` crate's error, its bus error inside).
    Mag,
    /// No new data within the polls allowed.
    NotReady,
}

impl<E: core::fmt::Debug> core::fmt::Display for SensorError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SensorError::Imu(e) => write!(f, "{e}"),
            SensorError::Mag => write!(f, "LSM303AGR: the magnetometer failed"),
            SensorError::NotReady => write!(f, "no new data within {MAX_POLLS} polls"),
        }
    }
}

impl<E: core::fmt::Debug> core::error::Error for SensorError<E> {}

/// The sensors.
pub struct Sensors<'a, B: I2c> {
    imu: Lsm6dsl<CriticalSectionDevice<'a, B>>,
    mag: Agr<'a, B>,
    baro: Option<Lps22hb<CriticalSectionDevice<'a, B>>>,
    /// Barometer reads that failed (the reading went on without pressure).
    baro_failures: u32,
}

/// One reading, with the barometer's pressure (hPa) when it had a new one.
#[derive(Debug, Clone, Copy)]
pub struct Read {
    /// The IMU's and the magnetometer's.
    pub reading: Reading,
    /// The barometer's, when new.
    pub pressure: Option<f32>,
}

/// Data-ready polls before a read gives up.
pub const MAX_POLLS: u32 = 1000;

impl<'a, B: I2c> Sensors<'a, B> {
    /// Identifies and configures the chips on `bus`: the IMU at the rate at
    /// or above `rate_hz` with [`Settings::BOARD`]'s ranges, the
    /// magnetometer continuous at 50 Hz (or 100 Hz above that), the
    /// barometer at [`BAROMETER_RATE`]. A barometer that does not answer
    /// is reported, and the board goes on without it.
    ///
    /// # Errors
    /// The IMU or the magnetometer, whichever failed.
    pub fn new(
        bus: &'a Mutex<RefCell<B>>,
        rate_hz: f32,
        delay: &mut impl embedded_hal::delay::DelayNs,
    ) -> Result<Self, SensorError<B::Error>> {
        let s = Settings::BOARD;
        let mut imu = Lsm6dsl::new(CriticalSectionDevice::new(bus), lsm6dsl::ADDRESS_SA0_HIGH);
        imu.init(DataRate::at_least(rate_hz), s.acc, s.gyro)
            .map_err(SensorError::Imu)?;
        let mut agr = Lsm303agr::new_with_i2c(CriticalSectionDevice::new(bus));
        agr.init().map_err(|_| SensorError::Mag)?;
        let odr = if rate_hz > 50.0 {
            MagOutputDataRate::Hz100
        } else {
            MagOutputDataRate::Hz50
        };
        agr.set_mag_mode_and_odr(delay, MagMode::HighResolution, odr)
            .map_err(|_| SensorError::Mag)?;
        let mag = agr.into_mag_continuous().map_err(|_| SensorError::Mag)?;
        let mut baro = Lps22hb::new(CriticalSectionDevice::new(bus), lps22hb::ADDRESS_SA0_HIGH);
        let baro = match baro.init(BAROMETER_RATE) {
            Ok(()) => Some(baro),
            Err(e) => {
                warn_barometer(&e, "; going on without pressure");
                None
            }
        };
        Ok(Sensors {
            imu,
            mag,
            baro,
            baro_failures: 0,
        })
    }

    /// Waits for new data from both chips and reads one reading.
    ///
    /// # Errors
    /// [`SensorError::NotReady`] after [`MAX_POLLS`] polls; the chips'.
    pub fn read(&mut self) -> Result<Read, SensorError<B::Error>> {
        let mut polls = 0;
        loop {
            if let Some((r, _)) = self.poll()? {
                return Ok(r);
            }
            polls += 1;
            if polls >= MAX_POLLS {
                return Err(SensorError::NotReady);
            }
        }
    }

    /// One look at both chips' status: the reading when both have new
    /// data (with whether the magnetometer says it overwrote a reading
    /// nobody read), `None` when one has not. With the reading, the
    /// barometer's pressure when it has a new one; a barometer that fails
    /// is counted (the first three failures reported) and the reading goes
    /// on without it.
    ///
    /// # Errors
    /// The IMU's and the magnetometer's.
    pub fn poll(&mut self) -> Result<Option<(Read, bool)>, SensorError<B::Error>> {
        let (xl, g) = self.imu.data_ready().map_err(SensorError::Imu)?;
        let status = self.mag.mag_status().map_err(|_| SensorError::Mag)?;
        if !(xl && g && status.xyz_new_data()) {
            return Ok(None);
        }
        let imu = self.imu.read().map_err(SensorError::Imu)?;
        let f = self.mag.magnetic_field().map_err(|_| SensorError::Mag)?;
        let (x, y, z) = f.xyz_nt();
        let pressure = self.pressure();
        Ok(Some((
            Read {
                reading: Reading {
                    acc: imu.acc,
                    gyro: imu.gyro,
                    mag: mag_ut_from_nt([x, y, z]),
                },
                pressure,
            },
            status.xyz_overrun(),
        )))
    }

    /// The barometer's pressure, hPa, when it has a new one.
    fn pressure(&mut self) -> Option<f32> {
        let baro = self.baro.as_mut()?;
        let read = baro.status().and_then(|s| {
            if s.ready {
                baro.read_hpa().map(Some)
            } else {
                Ok(None)
            }
        });
        match read {
            Ok(p) => p,
            Err(e) => {
                self.baro_failures += 1;
                if self.baro_failures <= 3 {
                    warn_barometer(&e, "");
                }
                None
            }
        }
    }
}

/// A barometer error in the log (the bus's error type need not be
/// `defmt::Format`).
fn warn_barometer<E>(e: &lps22hb::Error<E>, then: &str) {
    match e {
        lps22hb::Error::WrongDevice(id) => defmt::warn!(
            "barometer: LPS22HB: WHO_AM_I is {=u8:#04x}, expected {=u8:#04x}{=str}",
            *id,
            lps22hb::DEVICE_ID,
            then
        ),
        lps22hb::Error::Bus(_) => defmt::warn!("barometer: LPS22HB: bus error{=str}", then),
    }
}

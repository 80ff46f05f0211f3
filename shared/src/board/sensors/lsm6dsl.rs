//! ST LSM6DSL 6-axis IMU (accelerometer + gyroscope) over I2C, generic over
//! `embedded_hal::i2c::I2c`. Register map and sensitivities from the LSM6DSL
//! datasheet (DocID028475 rev 7), tables 3, 20 and 21.

use embedded_hal::i2c::I2c;

/// Standard gravity per milli-g, m/s^2.
pub(crate) const MS2_PER_MG: f32 = crate::pipeline::attitude::G / 1000.0;

/// I2C address with SA0 high (the X-NUCLEO-IKS01A2 default).
pub const ADDRESS_SA0_HIGH: u8 = 0x6B;
/// I2C address with SA0 low.
pub const ADDRESS_SA0_LOW: u8 = 0x6A;
/// What `WHO_AM_I` answers.
pub const DEVICE_ID: u8 = 0x6A;

/// Register addresses.
pub mod reg {
    /// Device identification.
    pub const WHO_AM_I: u8 = 0x0F;
    /// Accelerometer rate and range.
    pub const CTRL1_XL: u8 = 0x10;
    /// Gyroscope rate and range.
    pub const CTRL2_G: u8 = 0x11;
    /// Block data update, address auto-increment, software reset.
    pub const CTRL3_C: u8 = 0x12;
    /// Data-ready flags.
    pub const STATUS_REG: u8 = 0x1E;
    /// First gyroscope output register (x low byte); six follow.
    pub const OUTX_L_G: u8 = 0x22;
    /// First accelerometer output register; six follow.
    pub const OUTX_L_XL: u8 = 0x28;
}

/// `CTRL3_C`: block data update.
pub const CTRL3_BDU: u8 = 1 << 6;
/// `CTRL3_C`: register address auto-increment.
pub const CTRL3_IF_INC: u8 = 1 << 2;
/// `STATUS_REG`: new accelerometer data.
pub const STATUS_XLDA: u8 = 1 << 0;
/// `STATUS_REG`: new gyroscope data.
pub const STATUS_GDA: u8 = 1 << 1;

/// Output data rate (both sensors).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DataRate {
    /// 26 Hz.
    Hz26,
    /// 52 Hz.
    Hz52,
    /// 104 Hz.
    Hz104,
    /// 208 Hz.
    Hz208,
}

impl DataRate {
    /// The `ODR` field (bits 7:4 of `CTRL1_XL` and `CTRL2_G`).
    pub const fn bits(self) -> u8 {
        match self {
            DataRate::Hz26 => 0b0010,
            DataRate::Hz52 => 0b0011,
            DataRate::Hz104 => 0b0100,
            DataRate::Hz208 => 0b0101,
        }
    }

    /// The slowest rate at or above `hz` (208 Hz above that).
    pub fn at_least(hz: f32) -> DataRate {
        [DataRate::Hz26, DataRate::Hz52, DataRate::Hz104]
            .into_iter()
            .find(|r| r.hz() >= hz)
            .unwrap_or(DataRate::Hz208)
    }

    /// Samples per second.
    pub const fn hz(self) -> f32 {
        match self {
            DataRate::Hz26 => 26.0,
            DataRate::Hz52 => 52.0,
            DataRate::Hz104 => 104.0,
            DataRate::Hz208 => 208.0,
        }
    }
}

/// Accelerometer full scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum AccelRange {
    /// +-2 g, 0.061 mg per count.
    G2,
    /// +-4 g, 0.122 mg per count.
    G4,
    /// +-8 g, 0.244 mg per count.
    G8,
    /// +-16 g, 0.488 mg per count.
    G16,
}

impl AccelRange {
    /// The `FS_XL` field (bits 3:2 of `CTRL1_XL`).
    pub const fn bits(self) -> u8 {
        match self {
            AccelRange::G2 => 0b00,
            AccelRange::G16 => 0b01,
            AccelRange::G4 => 0b10,
            AccelRange::G8 => 0b11,
        }
    }

    /// The range whose `FS_XL` field is `bits`.
    pub const fn from_bits(bits: u8) -> AccelRange {
        match bits & 0b11 {
            0b00 => AccelRange::G2,
            0b01 => AccelRange::G16,
            0b10 => AccelRange::G4,
            _ => AccelRange::G8,
        }
    }

    /// Sensitivity, mg per count.
    pub const fn mg_per_count(self) -> f32 {
        match self {
            AccelRange::G2 => 0.061,
            AccelRange::G4 => 0.122,
            AccelRange::G8 => 0.244,
            AccelRange::G16 => 0.488,
        }
    }

    /// Sensitivity, m/s^2 per count.
    pub fn ms2_per_count(self) -> f32 {
        self.mg_per_count() * MS2_PER_MG
    }

    /// Counts to m/s^2.
    pub fn to_ms2(self, c: [i16; 3]) -> [f32; 3] {
        let k = self.ms2_per_count();
        c.map(|v| v as f32 * k)
    }
}

/// Gyroscope full scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GyroRange {
    /// +-250 dps, 8.75 mdps per count.
    Dps250,
    /// +-500 dps, 17.5 mdps per count.
    Dps500,
    /// +-1000 dps, 35 mdps per count.
    Dps1000,
    /// +-2000 dps, 70 mdps per count.
    Dps2000,
}

impl GyroRange {
    /// The `FS_G` field (bits 3:2 of `CTRL2_G`; `FS_125` = 0).
    pub const fn bits(self) -> u8 {
        match self {
            GyroRange::Dps250 => 0b00,
            GyroRange::Dps500 => 0b01,
            GyroRange::Dps1000 => 0b10,
            GyroRange::Dps2000 => 0b11,
        }
    }

    /// The range whose `FS_G` field is `bits`.
    pub const fn from_bits(bits: u8) -> GyroRange {
        match bits & 0b11 {
            0b00 => GyroRange::Dps250,
            0b01 => GyroRange::Dps500,
            0b10 => GyroRange::Dps1000,
            _ => GyroRange::Dps2000,
        }
    }

    /// Sensitivity, mdps per count.
    pub const fn mdps_per_count(self) -> f32 {
        match self {
            GyroRange::Dps250 => 8.75,
            GyroRange::Dps500 => 17.5,
            GyroRange::Dps1000 => 35.0,
            GyroRange::Dps2000 => 70.0,
        }
    }

    /// Sensitivity, rad/s per count.
    pub fn rads_per_count(self) -> f32 {
        self.mdps_per_count() * 0.001 * (core::f32::consts::PI / 180.0)
    }

    /// Counts to rad/s.
    pub fn to_rads(self, c: [i16; 3]) -> [f32; 3] {
        let k = self.rads_per_count();
        c.map(|v| v as f32 * k)
    }
}

/// Why the driver failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Error<E> {
    /// The bus failed (the HAL's error).
    Bus(E),
    /// `WHO_AM_I` answered something else: not an LSM6DSL.
    WrongDevice(u8),
}

impl<E> From<E> for Error<E> {
    fn from(e: E) -> Self {
        Error::Bus(e)
    }
}

impl<E: core::fmt::Debug> core::fmt::Display for Error<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Bus(e) => write!(f, "LSM6DSL: bus error {e:?}"),
            Error::WrongDevice(id) => write!(
                f,
                "LSM6DSL: WHO_AM_I is {id:#04x}, expected {DEVICE_ID:#04x}"
            ),
        }
    }
}

impl<E: core::fmt::Debug> core::error::Error for Error<E> {}

/// One reading of both sensors (counts or units).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct ImuSample<T> {
    /// Gyroscope x, y, z.
    pub gyro: [T; 3],
    /// Accelerometer x, y, z.
    pub acc: [T; 3],
}

/// The driver.
#[derive(Debug)]
pub struct Lsm6dsl<I2C> {
    i2c: I2C,
    address: u8,
    acc: AccelRange,
    gyro: GyroRange,
}

impl<I2C: I2c> Lsm6dsl<I2C> {
    /// A driver at `address`; nothing is sent until [`Lsm6dsl::init`].
    pub fn new(i2c: I2C, address: u8) -> Self {
        Lsm6dsl {
            i2c,
            address,
            acc: AccelRange::G2,
            gyro: GyroRange::Dps250,
        }
    }

    /// Gives the bus back.
    pub fn destroy(self) -> I2C {
        self.i2c
    }

    /// Checks `WHO_AM_I`, turns on block data update and auto-increment,
    /// and sets both sensors' rate and range.
    ///
    /// # Errors
    /// [`Error::WrongDevice`], [`Error::Bus`].
    pub fn init(
        &mut self,
        rate: DataRate,
        acc: AccelRange,
        gyro: GyroRange,
    ) -> Result<(), Error<I2C::Error>> {
        let id = self.read_register(reg::WHO_AM_I)?;
        if id != DEVICE_ID {
            return Err(Error::WrongDevice(id));
        }
        self.write_register(reg::CTRL3_C, CTRL3_BDU | CTRL3_IF_INC)?;
        self.write_register(reg::CTRL1_XL, (rate.bits() << 4) | (acc.bits() << 2))?;
        self.write_register(reg::CTRL2_G, (rate.bits() << 4) | (gyro.bits() << 2))?;
        self.acc = acc;
        self.gyro = gyro;
        Ok(())
    }

    /// `STATUS_REG`: whether new accelerometer and gyroscope data are ready.
    ///
    /// # Errors
    /// [`Error::Bus`].
    pub fn data_ready(&mut self) -> Result<(bool, bool), Error<I2C::Error>> {
        let s = self.read_register(reg::STATUS_REG)?;
        Ok((s & STATUS_XLDA != 0, s & STATUS_GDA != 0))
    }

    /// Raw gyroscope then accelerometer counts, in one burst read
    /// (`OUTX_L_G` .. `OUTZ_H_XL`, 12 bytes).
    ///
    /// # Errors
    /// [`Error::Bus`].
    pub fn read_raw(&mut self) -> Result<ImuSample<i16>, Error<I2C::Error>> {
        let mut b = [0u8; 12];
        self.i2c
            .write_read(self.address, &[reg::OUTX_L_G], &mut b)?;
        let v = |k: usize| i16::from_le_bytes([b[2 * k], b[2 * k + 1]]);
        Ok(ImuSample {
            gyro: [v(0), v(1), v(2)],
            acc: [v(3), v(4), v(5)],
        })
    }

    /// Angular rate in rad/s and specific force in m/s^2.
    ///
    /// # Errors
    /// [`Error::Bus`].
    pub fn read(&mut self) -> Result<ImuSample<f32>, Error<I2C::Error>> {
        let raw = self.read_raw()?;
        Ok(ImuSample {
            gyro: self.gyro.to_rads(raw.gyro),
            acc: self.acc.to_ms2(raw.acc),
        })
    }

    fn read_register(&mut self, r: u8) -> Result<u8, Error<I2C::Error>> {
        Ok(super::bus::read_register(&mut self.i2c, self.address, r)?)
    }

    fn write_register(&mut self, r: u8, v: u8) -> Result<(), Error<I2C::Error>> {
        Ok(super::bus::write_register(
            &mut self.i2c,
            self.address,
            r,
            v,
        )?)
    }
}

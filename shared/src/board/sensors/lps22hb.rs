//! ST LPS22HB barometer (absolute pressure, 260-1260 hPa) over I2C,
//! generic over `embedded_hal::i2c::I2c`. Register map, sensitivity and
//! rates from the LPS22HB datasheet (DocID027083 rev 6), sections 9 and 10
//! and table 2.
//!
//! No maintained crate fits: `lps22hb` 0.1 and `lps22` 0.1 are written
//! for embedded-hal 0.2, the board's other drivers for 1.0. This one
//! does what the board needs and no more: identify the chip, run it
//! continuously at one rate with block data update, and read the pressure
//! when the chip says it is new.

use embedded_hal::i2c::I2c;

/// I2C address with SA0 high (the X-NUCLEO-IKS01A2 default).
pub const ADDRESS_SA0_HIGH: u8 = 0x5D;
/// I2C address with SA0 low.
pub const ADDRESS_SA0_LOW: u8 = 0x5C;
/// What `WHO_AM_I` answers.
pub const DEVICE_ID: u8 = 0xB1;

/// Register addresses.
pub mod reg {
    /// Device identification.
    pub const WHO_AM_I: u8 = 0x0F;
    /// Output data rate, low-pass filter, block data update.
    pub const CTRL_REG1: u8 = 0x10;
    /// Boot, FIFO, register address auto-increment, software reset.
    pub const CTRL_REG2: u8 = 0x11;
    /// The first read-only register after the controls (`INT_SOURCE`);
    /// `FIFO_STATUS`, `STATUS`, the outputs follow.
    pub const INT_SOURCE: u8 = 0x25;
    /// Data-ready and overrun flags.
    pub const STATUS: u8 = 0x27;
    /// Pressure output, low byte of three (`PRESS_OUT_XL`, `_L`, `_H`).
    pub const PRESS_OUT_XL: u8 = 0x28;
    /// Pressure output, high byte: reading it clears `P_DA`.
    pub const PRESS_OUT_H: u8 = 0x2A;
    /// Temperature output, high byte (the last output register).
    pub const TEMP_OUT_H: u8 = 0x2C;
}

/// `CTRL_REG1`: block data update (the outputs hold one conversion until
/// all three bytes are read).
pub const CTRL1_BDU: u8 = 1 << 1;
/// `CTRL_REG2`: register address auto-increment (on at power-on).
pub const CTRL2_IF_ADD_INC: u8 = 1 << 4;
/// `STATUS`: a new pressure.
pub const STATUS_P_DA: u8 = 1 << 0;
/// `STATUS`: a pressure was overwritten before it was read.
pub const STATUS_P_OR: u8 = 1 << 4;

/// Counts an hPa: the pressure is a 24-bit two's complement number of
/// 1/4096 hPa.
pub const COUNTS_PER_HPA: f32 = 4096.0;

/// Output data rate (continuous mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum DataRate {
    /// 1 Hz.
    Hz1,
    /// 10 Hz.
    Hz10,
    /// 25 Hz.
    Hz25,
    /// 50 Hz.
    Hz50,
    /// 75 Hz.
    Hz75,
}

impl DataRate {
    /// The `ODR` field (bits 6:4 of `CTRL_REG1`).
    pub const fn bits(self) -> u8 {
        match self {
            DataRate::Hz1 => 0b001,
            DataRate::Hz10 => 0b010,
            DataRate::Hz25 => 0b011,
            DataRate::Hz50 => 0b100,
            DataRate::Hz75 => 0b101,
        }
    }

    /// The rate whose `ODR` field is `bits`; `None` for power-down or
    /// one-shot (0) and the reserved values.
    pub const fn from_bits(bits: u8) -> Option<DataRate> {
        match bits & 0b111 {
            0b001 => Some(DataRate::Hz1),
            0b010 => Some(DataRate::Hz10),
            0b011 => Some(DataRate::Hz25),
            0b100 => Some(DataRate::Hz50),
            0b101 => Some(DataRate::Hz75),
            _ => None,
        }
    }

    /// Conversions a second.
    pub const fn hz(self) -> u32 {
        match self {
            DataRate::Hz1 => 1,
            DataRate::Hz10 => 10,
            DataRate::Hz25 => 25,
            DataRate::Hz50 => 50,
            DataRate::Hz75 => 75,
        }
    }
}

/// Counts (the 24-bit output, sign-extended) to hPa.
pub fn hpa_from_counts(c: i32) -> f32 {
    c as f32 / COUNTS_PER_HPA
}

/// hPa to counts, rounded and saturated to 24 bits (NaN gives 0): what
/// the replayer puts in the output registers.
pub fn counts_from_hpa(hpa: f32) -> i32 {
    const MAX: f32 = ((1 << 23) - 1) as f32;
    let r = libm::roundf(hpa * COUNTS_PER_HPA);
    if r.is_nan() {
        0
    } else {
        r.clamp(-MAX - 1.0, MAX) as i32
    }
}

/// What the board reads for a recorded pressure: counts and back.
pub fn round_trip(hpa: f32) -> f32 {
    hpa_from_counts(counts_from_hpa(hpa))
}

/// The three output bytes (`PRESS_OUT_XL`, `_L`, `_H`) as counts.
pub fn counts_from_bytes(b: [u8; 3]) -> i32 {
    // Sign-extend bit 23: put the bytes at the top of an i32, shift back.
    i32::from_le_bytes([0, b[0], b[1], b[2]]) >> 8
}

/// Why the driver failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Error<E> {
    /// The bus failed (the HAL's error).
    Bus(E),
    /// `WHO_AM_I` answered something else: not an LPS22HB.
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
            Error::Bus(e) => write!(f, "LPS22HB: bus error {e:?}"),
            Error::WrongDevice(id) => write!(
                f,
                "LPS22HB: WHO_AM_I is {id:#04x}, expected {DEVICE_ID:#04x}"
            ),
        }
    }
}

impl<E: core::fmt::Debug> core::error::Error for Error<E> {}

/// What `STATUS` says of the pressure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Status {
    /// A new pressure is in the output registers.
    pub ready: bool,
    /// One was overwritten before it was read.
    pub overrun: bool,
}

/// The driver.
#[derive(Debug)]
pub struct Lps22hb<I2C> {
    i2c: I2C,
    address: u8,
}

impl<I2C: I2c> Lps22hb<I2C> {
    /// A driver at `address`; nothing is sent until [`Lps22hb::init`].
    pub fn new(i2c: I2C, address: u8) -> Self {
        Lps22hb { i2c, address }
    }

    /// Gives the bus back.
    pub fn destroy(self) -> I2C {
        self.i2c
    }

    /// Checks `WHO_AM_I`, keeps address auto-increment on (the burst read
    /// needs it) and starts continuous conversions at `rate` with block
    /// data update. The chip's low-pass filter stays off: the pipeline
    /// smooths the pressure itself, alike on the board and on a trace
    /// recorded by another barometer.
    ///
    /// # Errors
    /// [`Error::WrongDevice`], [`Error::Bus`].
    pub fn init(&mut self, rate: DataRate) -> Result<(), Error<I2C::Error>> {
        let id = self.read_register(reg::WHO_AM_I)?;
        if id != DEVICE_ID {
            return Err(Error::WrongDevice(id));
        }
        self.write_register(reg::CTRL_REG2, CTRL2_IF_ADD_INC)?;
        self.write_register(reg::CTRL_REG1, (rate.bits() << 4) | CTRL1_BDU)?;
        Ok(())
    }

    /// `STATUS`: whether a new pressure is ready, and whether one was lost.
    ///
    /// # Errors
    /// [`Error::Bus`].
    pub fn status(&mut self) -> Result<Status, Error<I2C::Error>> {
        let s = self.read_register(reg::STATUS)?;
        Ok(Status {
            ready: s & STATUS_P_DA != 0,
            overrun: s & STATUS_P_OR != 0,
        })
    }

    /// The pressure in counts, in one burst read of its three bytes.
    ///
    /// # Errors
    /// [`Error::Bus`].
    pub fn read_raw(&mut self) -> Result<i32, Error<I2C::Error>> {
        let mut b = [0u8; 3];
        self.i2c
            .write_read(self.address, &[reg::PRESS_OUT_XL], &mut b)?;
        Ok(counts_from_bytes(b))
    }

    /// The pressure, hPa.
    ///
    /// # Errors
    /// [`Error::Bus`].
    pub fn read_hpa(&mut self) -> Result<f32, Error<I2C::Error>> {
        Ok(hpa_from_counts(self.read_raw()?))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_sign_extend_from_24_bits() {
        assert_eq!(counts_from_bytes([0xFF, 0xFF, 0x7F]), (1 << 23) - 1);
        assert_eq!(counts_from_bytes([0x00, 0x00, 0x80]), -(1 << 23));
        assert_eq!(counts_from_bytes([0xFF, 0xFF, 0xFF]), -1);
        // 0x3FF58D = 4,191,629 counts, 1023.347 hPa at 4096 an hPa.
        assert_eq!(counts_from_bytes([0x8D, 0xF5, 0x3F]), 0x3F_F58D);
        assert!((hpa_from_counts(0x3F_F58D) - 1023.347).abs() < 1e-3);
    }

    #[test]
    fn hpa_round_trips_within_half_a_count() {
        for p in [260.0f32, 976.8699, 1013.25, 1259.99] {
            let back = round_trip(p);
            assert!((back - p).abs() <= 0.5 / COUNTS_PER_HPA, "{p} -> {back}");
        }
        assert_eq!(counts_from_hpa(f32::NAN), 0);
        assert_eq!(counts_from_hpa(1e9), (1 << 23) - 1);
        assert_eq!(counts_from_hpa(-1e9), -(1 << 23));
    }

    #[test]
    fn rates_round_trip_through_their_bits() {
        for r in [
            DataRate::Hz1,
            DataRate::Hz10,
            DataRate::Hz25,
            DataRate::Hz50,
            DataRate::Hz75,
        ] {
            assert_eq!(DataRate::from_bits(r.bits()), Some(r));
        }
        assert_eq!(DataRate::from_bits(0), None);
        assert_eq!(DataRate::from_bits(0b110), None);
    }
}

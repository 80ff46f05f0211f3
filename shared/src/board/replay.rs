//! A recorded trace as an I2C bus: an `embedded_hal::i2c::I2c` that answers
//! the LSM6DSL's, the LSM303AGR's and the LPS22HB's register reads from
//! trace samples, so that the real drivers and the real pipeline run on
//! recorded data (the QEMU board has no sensors). Each [`Replayer::load`]
//! turns one sample into register counts
//! ([`crate::board::sensors::Counts`]) and raises the data-ready flags;
//! [`Replayer::load_pressure`] does the same for the barometer at the rate
//! its driver configured; reading the output registers lowers them.

use embedded_hal::i2c::{ErrorKind, ErrorType, NoAcknowledgeSource, Operation};

use crate::board::sensors::lps22hb;
use crate::board::sensors::lsm6dsl::{self, reg, AccelRange, GyroRange};
use crate::board::sensors::{Counts, Settings};

/// The LSM303AGR magnetometer's I2C address.
pub const LSM303AGR_MAG: u8 = 0x1E;
/// The LSM303AGR accelerometer's I2C address (its registers are accepted, not used).
pub const LSM303AGR_ACC: u8 = 0x19;

mod mag_reg {
    pub const WHO_AM_I: u8 = 0x4F;
    pub const CFG_REG_A: u8 = 0x60;
    pub const STATUS: u8 = 0x67;
    pub const OUTX_L: u8 = 0x68;
    pub const ID: u8 = 0x40;
    pub const ZYXDA: u8 = 1 << 3;
}

/// Why a transfer failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ReplayError {
    /// No device at this address.
    NoDevice(u8),
    /// A transfer the replayer does not model (a read with no register
    /// address written first).
    Unsupported,
    /// Set by [`Replayer::fail_next`]: a bus fault, for tests of the error paths.
    Injected,
}

impl core::fmt::Display for ReplayError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ReplayError::NoDevice(a) => write!(f, "replayer: no device at I2C address {a:#04x}"),
            ReplayError::Unsupported => write!(f, "replayer: a read with no register address"),
            ReplayError::Injected => write!(f, "replayer: injected bus fault"),
        }
    }
}

impl core::error::Error for ReplayError {}

impl embedded_hal::i2c::Error for ReplayError {
    fn kind(&self) -> ErrorKind {
        match self {
            ReplayError::NoDevice(_) => ErrorKind::NoAcknowledge(NoAcknowledgeSource::Address),
            ReplayError::Unsupported => ErrorKind::Other,
            ReplayError::Injected => ErrorKind::Bus,
        }
    }
}

/// A sensor fault to inject with one sample ([`Replayer::load_with`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Fault {
    /// None: the sample as recorded.
    None,
    /// Every transfer fails until the next sample (a bus fault).
    Bus,
    /// The sample never becomes ready (a sensor that stops; a dropped sample).
    NotReady,
    /// The output registers keep the previous sample's values (stuck).
    Stuck,
    /// The magnetometer saturates (all axes at full scale).
    Saturate,
    /// Accelerometer and magnetometer read all zeros (what makes a
    /// normalisation divide by zero).
    Zero,
}

/// The emulated bus with its two chips.
#[derive(Debug, Clone)]
pub struct Replayer {
    imu: [u8; 128],
    mag: [u8; 128],
    acc_agr: [u8; 128],
    baro: [u8; 128],
    /// The barometer does not answer (a board without one, or one that
    /// failed): its address is not acknowledged.
    pub baro_absent: bool,
    fail: u32,
    /// Samples loaded.
    pub loaded: u32,
}

impl Default for Replayer {
    fn default() -> Self {
        Self::new()
    }
}

impl Replayer {
    /// Both chips at power-on.
    pub fn new() -> Self {
        let mut imu = [0u8; 128];
        imu[reg::WHO_AM_I as usize] = lsm6dsl::DEVICE_ID;
        imu[reg::CTRL3_C as usize] = lsm6dsl::CTRL3_IF_INC;
        let mut mag = [0u8; 128];
        mag[mag_reg::WHO_AM_I as usize] = mag_reg::ID;
        mag[mag_reg::CFG_REG_A as usize] = 0x03; // idle
        let mut acc_agr = [0u8; 128];
        acc_agr[0x0F] = 0x33;
        let mut baro = [0u8; 128];
        baro[lps22hb::reg::WHO_AM_I as usize] = lps22hb::DEVICE_ID;
        baro[lps22hb::reg::CTRL_REG2 as usize] = lps22hb::CTRL2_IF_ADD_INC;
        Replayer {
            imu,
            mag,
            acc_agr,
            baro,
            baro_absent: false,
            fail: 0,
            loaded: 0,
        }
    }

    /// The ranges the driver configured (`CTRL1_XL`, `CTRL2_G`).
    pub fn settings(&self) -> Settings {
        Settings {
            acc: AccelRange::from_bits(self.imu[reg::CTRL1_XL as usize] >> 2),
            gyro: GyroRange::from_bits(self.imu[reg::CTRL2_G as usize] >> 2),
        }
    }

    /// Puts one reading (SI units) into the output registers as counts in
    /// the configured ranges, and raises the data-ready flags.
    pub fn load(&mut self, r: &crate::pipeline::reading::Reading) {
        self.load_with(r, Fault::None);
    }

    /// [`Replayer::load`] with a fault.
    pub fn load_with(&mut self, r: &crate::pipeline::reading::Reading, fault: Fault) {
        self.fail = if fault == Fault::Bus { u32::MAX } else { 0 };
        match fault {
            Fault::NotReady => {
                self.loaded += 1;
                return;
            }
            Fault::Stuck => {
                self.raise();
                return;
            }
            _ => {}
        }
        let mut c = Counts::of(r, self.settings());
        match fault {
            Fault::Saturate => c.mag = [i16::MAX; 3],
            Fault::Zero => {
                c.mag = [0; 3];
                c.acc = [0; 3];
            }
            _ => {}
        }
        let put = |regs: &mut [u8; 128], at: u8, v: [i16; 3]| {
            for (k, x) in v.iter().enumerate() {
                let b = x.to_le_bytes();
                regs[at as usize + 2 * k] = b[0];
                regs[at as usize + 2 * k + 1] = b[1];
            }
        };
        put(&mut self.imu, reg::OUTX_L_G, c.gyro);
        put(&mut self.imu, reg::OUTX_L_XL, c.acc);
        put(&mut self.mag, mag_reg::OUTX_L, c.mag);
        self.raise();
    }

    /// The barometer's rate as its driver configured it (`CTRL_REG1`);
    /// `None` while it is powered down.
    pub fn barometer_rate(&self) -> Option<lps22hb::DataRate> {
        lps22hb::DataRate::from_bits(self.baro[lps22hb::reg::CTRL_REG1 as usize] >> 4)
    }

    /// Reading `k` of a trace at `rate_hz` with pressure `hpa`: where the
    /// barometer, at its configured rate, has a new conversion by then
    /// ([`crate::board::sensors::barometer_due`]), `hpa` goes into its
    /// output registers as counts and `P_DA` rises (with `P_OR` when the
    /// last was not read). Whether it did.
    pub fn load_pressure(&mut self, k: u32, rate_hz: f32, hpa: f32) -> bool {
        let Some(odr) = self.barometer_rate() else {
            return false;
        };
        if !crate::board::sensors::barometer_due(k, rate_hz, odr.hz()) {
            return false;
        }
        let b = lps22hb::counts_from_hpa(hpa).to_le_bytes();
        let at = lps22hb::reg::PRESS_OUT_XL as usize;
        self.baro[at..at + 3].copy_from_slice(&b[..3]);
        let status = &mut self.baro[lps22hb::reg::STATUS as usize];
        if *status & lps22hb::STATUS_P_DA != 0 {
            *status |= lps22hb::STATUS_P_OR;
        }
        *status |= lps22hb::STATUS_P_DA;
        true
    }

    fn raise(&mut self) {
        self.imu[reg::STATUS_REG as usize] |= lsm6dsl::STATUS_XLDA | lsm6dsl::STATUS_GDA;
        self.mag[mag_reg::STATUS as usize] |= mag_reg::ZYXDA;
        self.loaded += 1;
    }

    /// Makes the next `n` transfers fail with [`ReplayError::Injected`].
    pub fn fail_next(&mut self, n: u32) {
        self.fail = n;
    }

    fn chip(&mut self, address: u8) -> Result<&mut [u8; 128], ReplayError> {
        match address {
            lsm6dsl::ADDRESS_SA0_HIGH => Ok(&mut self.imu),
            LSM303AGR_MAG => Ok(&mut self.mag),
            LSM303AGR_ACC => Ok(&mut self.acc_agr),
            lps22hb::ADDRESS_SA0_HIGH if !self.baro_absent => Ok(&mut self.baro),
            a => Err(ReplayError::NoDevice(a)),
        }
    }
}

impl ErrorType for Replayer {
    type Error = ReplayError;
}

impl embedded_hal::i2c::I2c for Replayer {
    fn transaction(
        &mut self,
        address: u8,
        operations: &mut [Operation<'_>],
    ) -> Result<(), Self::Error> {
        if self.fail > 0 {
            self.fail -= 1;
            return Err(ReplayError::Injected);
        }
        let is_imu = address == lsm6dsl::ADDRESS_SA0_HIGH;
        let is_mag = address == LSM303AGR_MAG;
        let is_baro = address == lps22hb::ADDRESS_SA0_HIGH;
        let regs = self.chip(address)?;
        let mut pointer: Option<u8> = None;
        for op in operations.iter_mut() {
            match op {
                Operation::Write(bytes) => {
                    let Some((&first, data)) = bytes.split_first() else {
                        continue;
                    };
                    // The LSM303AGR takes the MSB of the address as "increment".
                    let mut at = first & 0x7F;
                    for &d in data {
                        // Read-only registers keep their value.
                        let ro = (is_imu && (at == reg::WHO_AM_I || at >= reg::STATUS_REG))
                            || (is_mag && (at == mag_reg::WHO_AM_I || at >= mag_reg::STATUS))
                            || (is_baro
                                && (at == lps22hb::reg::WHO_AM_I
                                    || (lps22hb::reg::INT_SOURCE..=lps22hb::reg::TEMP_OUT_H)
                                        .contains(&at)));
                        if !ro {
                            regs[at as usize] = d;
                        }
                        at = (at + 1) & 0x7F;
                    }
                    pointer = Some(at);
                }
                Operation::Read(buf) => {
                    let mut at = pointer.ok_or(ReplayError::Unsupported)?;
                    let start = at;
                    for b in buf.iter_mut() {
                        *b = regs[at as usize];
                        at = (at + 1) & 0x7F;
                    }
                    let end = at;
                    let covers = |lo: u8, hi: u8| start <= hi && end > lo;
                    if is_imu {
                        if covers(reg::OUTX_L_G, reg::OUTX_L_G + 5) {
                            regs[reg::STATUS_REG as usize] &= !lsm6dsl::STATUS_GDA;
                        }
                        if covers(reg::OUTX_L_XL, reg::OUTX_L_XL + 5) {
                            regs[reg::STATUS_REG as usize] &= !lsm6dsl::STATUS_XLDA;
                        }
                    } else if is_mag && covers(mag_reg::OUTX_L, mag_reg::OUTX_L + 5) {
                        regs[mag_reg::STATUS as usize] &= !mag_reg::ZYXDA;
                    } else if is_baro
                        && covers(lps22hb::reg::PRESS_OUT_H, lps22hb::reg::PRESS_OUT_H)
                    {
                        regs[lps22hb::reg::STATUS as usize] &=
                            !(lps22hb::STATUS_P_DA | lps22hb::STATUS_P_OR);
                    }
                    pointer = Some(at);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::board::sensors::lsm6dsl::{DataRate, Lsm6dsl, ADDRESS_SA0_HIGH};
    use crate::pipeline::reading::Reading;

    #[test]
    fn the_driver_reads_back_what_was_loaded() {
        let mut bus = Replayer::new();
        let mut imu = Lsm6dsl::new(&mut bus, ADDRESS_SA0_HIGH);
        imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000)
            .unwrap();
        assert_eq!(imu.data_ready().unwrap(), (false, false));
        let r = Reading {
            acc: [0.5, -9.7, 1.25],
            gyro: [0.1, -0.2, 3.0],
            mag: [12.3, -45.6, 7.8],
        };
        bus.load(&r);
        assert_eq!(bus.settings(), Settings::BOARD);
        let mut imu = Lsm6dsl::new(&mut bus, ADDRESS_SA0_HIGH);
        // init again is harmless; the ranges are the driver's own state.
        imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000)
            .unwrap();
        assert_eq!(imu.data_ready().unwrap(), (true, true));
        let got = imu.read().unwrap();
        let (g, a) = (got.gyro, got.acc);
        assert_eq!(imu.data_ready().unwrap(), (false, false));
        let expect = crate::board::sensors::round_trip(&r, Settings::BOARD);
        assert_eq!((g, a), (expect.gyro, expect.acc));
        for k in 0..3 {
            assert!((a[k] - r.acc[k]).abs() <= AccelRange::G4.ms2_per_count() / 2.0 + 1e-6);
            assert!((g[k] - r.gyro[k]).abs() <= GyroRange::Dps1000.rads_per_count() / 2.0 + 1e-6);
        }
    }

    #[test]
    fn the_barometer_reads_back_at_its_own_rate() {
        use crate::board::sensors::lps22hb::{self, DataRate, Lps22hb};
        let mut bus = Replayer::new();
        // Powered down until the driver starts it: nothing loads.
        assert!(!bus.load_pressure(0, 50.0, 976.87));
        Lps22hb::new(&mut bus, lps22hb::ADDRESS_SA0_HIGH)
            .init(DataRate::Hz10)
            .unwrap();
        assert_eq!(bus.barometer_rate(), Some(DataRate::Hz10));
        let mut got = std::vec::Vec::new();
        for k in 0..20u32 {
            let hpa = 976.87 + 0.01 * k as f32;
            let loaded = bus.load_pressure(k, 50.0, hpa);
            let mut baro = Lps22hb::new(&mut bus, lps22hb::ADDRESS_SA0_HIGH);
            let s = baro.status().unwrap();
            assert_eq!(s.ready, loaded, "reading {k}");
            if s.ready {
                got.push((k, baro.read_hpa().unwrap()));
                assert!(!baro.status().unwrap().ready);
                assert_eq!(got.last().unwrap().1, lps22hb::round_trip(hpa));
            }
        }
        let at: std::vec::Vec<u32> = got.iter().map(|g| g.0).collect();
        assert_eq!(at, [0, 5, 10, 15]);
        // Two conversions unread: the second overwrote the first.
        bus.load_pressure(20, 50.0, 977.0);
        bus.load_pressure(25, 50.0, 977.5);
        let mut baro = Lps22hb::new(&mut bus, lps22hb::ADDRESS_SA0_HIGH);
        let s = baro.status().unwrap();
        assert!(s.ready && s.overrun);
        assert_eq!(baro.read_hpa().unwrap(), lps22hb::round_trip(977.5));
        // A board without one: its address is not acknowledged.
        bus.baro_absent = true;
        let mut baro = Lps22hb::new(&mut bus, lps22hb::ADDRESS_SA0_HIGH);
        assert_eq!(
            baro.init(DataRate::Hz10),
            Err(lps22hb::Error::Bus(ReplayError::NoDevice(
                lps22hb::ADDRESS_SA0_HIGH
            )))
        );
    }

    #[test]
    fn missing_devices_and_injected_faults_are_errors() {
        let mut bus = Replayer::new();
        let mut imu = Lsm6dsl::new(&mut bus, 0x6A);
        assert_eq!(
            imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000),
            Err(lsm6dsl::Error::Bus(ReplayError::NoDevice(0x6A)))
        );
        let mut bus = Replayer::new();
        bus.fail_next(1);
        let mut imu = Lsm6dsl::new(&mut bus, ADDRESS_SA0_HIGH);
        assert_eq!(
            imu.data_ready(),
            Err(lsm6dsl::Error::Bus(ReplayError::Injected))
        );
        assert_eq!(imu.data_ready(), Ok((false, false)));
    }
}

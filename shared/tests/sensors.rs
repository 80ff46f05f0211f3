//! The sensor drivers against transaction lists (embedded-hal-mock), and the
//! real `lsm303agr` crate against the trace replayer.

use core::cell::RefCell;

use embedded_hal_bus::i2c::RefCellDevice;
use embedded_hal_mock::eh1::i2c::{Mock, Transaction};
use magloc_shared::board::replay::Replayer;
use magloc_shared::board::sensors::lsm6dsl::{self, AccelRange, DataRate, GyroRange, Lsm6dsl};
use magloc_shared::board::sensors::{round_trip, Settings};
use magloc_shared::pipeline::locator::Reading;

const A: u8 = lsm6dsl::ADDRESS_SA0_HIGH;

#[test]
fn lsm6dsl_init_writes_rate_and_range() {
    let expectations = [
        Transaction::write_read(A, vec![0x0F], vec![0x6A]),
        Transaction::write(A, vec![0x12, 0x44]),
        // 52 Hz (0011), +-4 g (10): 0011_1000
        Transaction::write(A, vec![0x10, 0x38]),
        // 52 Hz, +-1000 dps (10): 0011_1000
        Transaction::write(A, vec![0x11, 0x38]),
        Transaction::write_read(A, vec![0x1E], vec![0x03]),
        Transaction::write_read(
            A,
            vec![0x22],
            vec![1, 0, 0xFF, 0xFF, 0, 0x80, 0x00, 0x20, 0, 0, 0xFF, 0x7F],
        ),
    ];
    let mut i2c = Mock::new(&expectations);
    let mut imu = Lsm6dsl::new(&mut i2c, A);
    imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000)
        .unwrap();
    assert_eq!(imu.data_ready().unwrap(), (true, true));
    let raw = imu.read_raw().unwrap();
    assert_eq!(raw.gyro, [1, -1, i16::MIN]);
    assert_eq!(raw.acc, [0x2000, 0, i16::MAX]);
    i2c.done();
}

#[test]
fn lsm6dsl_refuses_another_device() {
    let expectations = [Transaction::write_read(A, vec![0x0F], vec![0x69])];
    let mut i2c = Mock::new(&expectations);
    let mut imu = Lsm6dsl::new(&mut i2c, A);
    assert_eq!(
        imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000),
        Err(lsm6dsl::Error::WrongDevice(0x69))
    );
    i2c.done();
}

#[test]
fn lsm6dsl_carries_the_bus_error() {
    let expectations = [Transaction::write_read(A, vec![0x0F], vec![0])
        .with_error(embedded_hal::i2c::ErrorKind::Bus)];
    let mut i2c = Mock::new(&expectations);
    let mut imu = Lsm6dsl::new(&mut i2c, A);
    assert_eq!(
        imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000),
        Err(lsm6dsl::Error::Bus(embedded_hal::i2c::ErrorKind::Bus))
    );
    i2c.done();
}

/// Both real drivers on one replayed bus read exactly `round_trip` of the
/// loaded reading: the host's conversion is the board's.
#[test]
fn both_drivers_on_the_replayer_match_the_round_trip() {
    let bus = RefCell::new(Replayer::new());
    let mut imu = Lsm6dsl::new(RefCellDevice::new(&bus), A);
    imu.init(DataRate::Hz52, AccelRange::G4, GyroRange::Dps1000)
        .unwrap();
    let mut agr = lsm303agr::Lsm303agr::new_with_i2c(RefCellDevice::new(&bus));
    agr.init().unwrap();
    assert_eq!(agr.magnetometer_id().unwrap().raw(), 0x40);
    let mut agr = agr.into_mag_continuous().ok().unwrap();
    for k in 0..50 {
        let t = k as f32 * 0.37;
        let r = Reading {
            acc: [3.0 * t.sin(), -9.8 + t.cos(), 0.3 * t],
            gyro: [0.2 * t.cos(), -1.5 * t.sin(), 0.01 * t],
            mag: [25.0 * t.sin(), -30.0 + 4.0 * t.cos(), -41.0 + t],
        };
        bus.borrow_mut().load(&r);
        assert!(agr.mag_status().unwrap().xyz_new_data());
        let m = agr.magnetic_field().unwrap();
        assert!(!agr.mag_status().unwrap().xyz_new_data());
        let got = imu.read().unwrap();
        let (g, a) = (got.gyro, got.acc);
        let want = round_trip(&r, Settings::BOARD);
        let (x, y, z) = m.xyz_nt();
        assert_eq!(
            magloc_shared::board::sensors::mag_ut_from_nt([x, y, z]),
            want.mag,
            "{k}"
        );
        assert_eq!((g, a), (want.gyro, want.acc), "{k}");
        for i in 0..3 {
            assert!((want.mag[i] - r.mag[i]).abs() <= 0.075 + 1e-4);
        }
    }
}

const P: u8 = magloc_shared::board::sensors::lps22hb::ADDRESS_SA0_HIGH;

/// Register values from the LPS22HB datasheet (DocID027083 rev 6):
/// `WHO_AM_I` 0xB1; `CTRL_REG2` `IF_ADD_INC` (bit 4); `CTRL_REG1` `ODR` in
/// bits 6:4 (010 = 10 Hz) and `BDU` (bit 1); `STATUS` `P_DA` (bit 0) and
/// `P_OR` (bit 4); the pressure in `PRESS_OUT_XL`..`_H`, 24-bit two's
/// complement.
#[test]
fn lps22hb_init_starts_continuous_conversions_and_reads_a_burst() {
    use magloc_shared::board::sensors::lps22hb::{DataRate, Lps22hb, Status};
    let expectations = [
        Transaction::write_read(P, vec![0x0F], vec![0xB1]),
        Transaction::write(P, vec![0x11, 0x10]),
        Transaction::write(P, vec![0x10, 0b0010_0010]),
        Transaction::write_read(P, vec![0x27], vec![0x11]),
        // 976.8699 hPa: 4,001,259 counts = 0x3D0DEB.
        Transaction::write_read(P, vec![0x28], vec![0xEB, 0x0D, 0x3D]),
        Transaction::write_read(P, vec![0x27], vec![0x00]),
    ];
    let mut i2c = Mock::new(&expectations);
    let mut baro = Lps22hb::new(&mut i2c, P);
    baro.init(DataRate::Hz10).unwrap();
    assert_eq!(
        baro.status().unwrap(),
        Status {
            ready: true,
            overrun: true
        }
    );
    assert_eq!(baro.read_raw().unwrap(), 0x3D_0DEB);
    assert_eq!(
        baro.status().unwrap(),
        Status {
            ready: false,
            overrun: false
        }
    );
    i2c.done();
    assert!((0x3D_0DEB as f32 / 4096.0 - 976.8699).abs() < 1.5e-4);
}

#[test]
fn lps22hb_refuses_another_device_and_carries_the_bus_error() {
    use magloc_shared::board::sensors::lps22hb::{self, DataRate, Lps22hb};
    // An LPS25HB answers 0xBD.
    let expectations = [Transaction::write_read(P, vec![0x0F], vec![0xBD])];
    let mut i2c = Mock::new(&expectations);
    let mut baro = Lps22hb::new(&mut i2c, P);
    assert_eq!(
        baro.init(DataRate::Hz10),
        Err(lps22hb::Error::WrongDevice(0xBD))
    );
    i2c.done();
    let expectations = [Transaction::write_read(P, vec![0x28], vec![0, 0, 0])
        .with_error(embedded_hal::i2c::ErrorKind::Bus)];
    let mut i2c = Mock::new(&expectations);
    let mut baro = Lps22hb::new(&mut i2c, P);
    assert_eq!(
        baro.read_hpa(),
        Err(lps22hb::Error::Bus(embedded_hal::i2c::ErrorKind::Bus))
    );
    i2c.done();
}

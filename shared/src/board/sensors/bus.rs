//! One register read or written over I2C: what the drivers of ours
//! ([`super::lsm6dsl`], [`super::lps22hb`]) share.

/// One register of the chip at `address`: the drivers' read.
///
/// # Errors
/// The bus's.
pub fn read_register<I: embedded_hal::i2c::I2c>(
    i2c: &mut I,
    address: u8,
    r: u8,
) -> Result<u8, I::Error> {
    let mut b = [0u8];
    i2c.write_read(address, &[r], &mut b)?;
    Ok(b[0])
}

/// `v` into register `r` of the chip at `address`: the drivers' write.
///
/// # Errors
/// The bus's.
pub fn write_register<I: embedded_hal::i2c::I2c>(
    i2c: &mut I,
    address: u8,
    r: u8,
    v: u8,
) -> Result<(), I::Error> {
    i2c.write(address, &[r, v])
}

//! The highest release a board has confirmed, kept across power cuts in a
//! flash region that is never erased.
//!
//! The region is a list of 8-byte records, written one after another: a
//! release's bitwise complement and the release (u32s, little-endian; the
//! release last, so that for any release below 2^24 the record's last byte
//! must be programmed and a write cut anywhere in it is seen). Erased flash
//! (0xFF) is a free record; programming only clears bits, so a write cut at
//! any point leaves a record whose complement does not match, which is
//! skipped. The confirmed release is the highest whole record: a cut never
//! lowers it, and never raises it to a release that was not written whole.
//! Nothing is ever erased, so no cut can lose it; a full region (one record
//! per raise: 16,384 in a 128 KiB sector, 2,048 in 16 KiB) refuses to go
//! higher and says so.
//!
//! The store works over any [`embedded_storage::nor_flash::NorFlash`]: the
//! NUCLEO-F401RE's flash through stm32f4xx-hal, a file on the QEMU board.

use embedded_storage::nor_flash::NorFlash;

/// Bytes of one record.
pub const RECORD_LEN: usize = 8;

/// One record's bytes for `release`.
pub fn record(release: u32) -> [u8; RECORD_LEN] {
    let mut r = [0u8; RECORD_LEN];
    r[..4].copy_from_slice(&(!release).to_le_bytes());
    r[4..].copy_from_slice(&release.to_le_bytes());
    r
}

/// What a record's bytes hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Record {
    /// Never written.
    Erased,
    /// A whole record.
    Release(u32),
    /// A write that was cut (or damaged flash).
    Torn,
}

impl Record {
    /// Reads a record.
    pub fn of(b: &[u8; RECORD_LEN]) -> Record {
        let c = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let r = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        if b.iter().all(|&x| x == 0xFF) {
            Record::Erased
        } else if c == !r {
            Record::Release(r)
        } else {
            Record::Torn
        }
    }
}

/// Why the store failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoreError {
    /// The flash driver failed (its error kind).
    Flash(embedded_storage::nor_flash::NorFlashErrorKind),
    /// Every record is used: the release cannot be raised further.
    Full,
    /// The record read back is not the one written (a failing flash, or
    /// power lost during the write).
    Verify,
}

impl StoreError {
    fn text(&self) -> &'static str {
        use embedded_storage::nor_flash::NorFlashErrorKind as K;
        match self {
            StoreError::Flash(K::NotAligned) => "flash error: not aligned",
            StoreError::Flash(K::OutOfBounds) => "flash error: out of bounds",
            StoreError::Flash(_) => "flash error",
            StoreError::Full => "release store full: no free record",
            StoreError::Verify => "release record read back differs",
        }
    }
}

impl core::fmt::Display for StoreError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.text())
    }
}

#[cfg(feature = "defmt")]
impl defmt::Format for StoreError {
    fn format(&self, f: defmt::Formatter<'_>) {
        defmt::write!(f, "{=str}", self.text())
    }
}

impl core::error::Error for StoreError {}

fn flash_err<E: embedded_storage::nor_flash::NorFlashError>(e: E) -> StoreError {
    StoreError::Flash(e.kind())
}

/// The store over `len` bytes of `flash` from `base`.
#[derive(Debug)]
pub struct ReleaseStore<F> {
    flash: F,
    base: u32,
    len: u32,
    confirmed: u32,
    /// Offset of the first free record.
    next: u32,
    /// Torn records seen.
    torn: u32,
}

impl<F: NorFlash> ReleaseStore<F> {
    /// Reads the records (up to the first free one).
    ///
    /// # Errors
    /// [`StoreError::Flash`] when the flash cannot be read.
    pub fn open(mut flash: F, base: u32, len: u32) -> Result<Self, StoreError> {
        let (mut confirmed, mut torn, mut next) = (0u32, 0u32, 0u32);
        while next as usize + RECORD_LEN <= len as usize {
            let mut b = [0u8; RECORD_LEN];
            flash.read(base + next, &mut b).map_err(flash_err)?;
            match Record::of(&b) {
                Record::Erased => break,
                Record::Release(r) => confirmed = confirmed.max(r),
                Record::Torn => torn += 1,
            }
            next += RECORD_LEN as u32;
        }
        Ok(ReleaseStore {
            flash,
            base,
            len,
            confirmed,
            next,
            torn,
        })
    }

    /// The highest release confirmed (0 when none).
    pub fn confirmed(&self) -> u32 {
        self.confirmed
    }

    /// Torn records passed over when the store was opened.
    pub fn torn(&self) -> u32 {
        self.torn
    }

    /// Records still free.
    pub fn free(&self) -> u32 {
        (self.len - self.next) / RECORD_LEN as u32
    }

    /// Confirms `release`: a record is written when it is higher than the
    /// confirmed one. Returns whether one was.
    ///
    /// # Errors
    /// [`StoreError`]: the driver's, a full store, a record that does not
    /// read back (the confirmed release then stays as it was).
    pub fn raise(&mut self, release: u32) -> Result<bool, StoreError> {
        if release <= self.confirmed {
            return Ok(false);
        }
        if self.next as usize + RECORD_LEN > self.len as usize {
            return Err(StoreError::Full);
        }
        let at = self.base + self.next;
        self.next += RECORD_LEN as u32;
        self.flash.write(at, &record(release)).map_err(flash_err)?;
        let mut back = [0u8; RECORD_LEN];
        self.flash.read(at, &mut back).map_err(flash_err)?;
        if Record::of(&back) != Record::Release(release) {
            return Err(StoreError::Verify);
        }
        self.confirmed = release;
        Ok(true)
    }

    /// The flash back.
    pub fn into_inner(self) -> F {
        self.flash
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_storage::nor_flash::{ErrorType, NorFlashErrorKind, ReadNorFlash};

    /// NOR flash in RAM whose power fails during the `cut_at`-th byte
    /// programmed: that byte gets only the bits `keep` lets through, and
    /// nothing after it is written.
    struct Cut {
        mem: std::vec::Vec<u8>,
        programmed: usize,
        cut_at: Option<usize>,
        keep: u8,
    }

    impl ErrorType for Cut {
        type Error = NorFlashErrorKind;
    }
    impl ReadNorFlash for Cut {
        const READ_SIZE: usize = 1;
        fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
            let o = offset as usize;
            bytes.copy_from_slice(&self.mem[o..o + bytes.len()]);
            Ok(())
        }
        fn capacity(&self) -> usize {
            self.mem.len()
        }
    }
    impl NorFlash for Cut {
        const WRITE_SIZE: usize = 1;
        const ERASE_SIZE: usize = 1024;
        fn erase(&mut self, _: u32, _: u32) -> Result<(), Self::Error> {
            unreachable!("the store never erases")
        }
        fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
            for (i, &b) in bytes.iter().enumerate() {
                self.programmed += 1;
                let d = &mut self.mem[offset as usize + i];
                if Some(self.programmed) == self.cut_at {
                    // Only some of the bits to clear are cleared.
                    *d &= b | !self.keep;
                    return Err(NorFlashErrorKind::Other);
                }
                *d &= b;
            }
            Ok(())
        }
    }

    fn flash(cut_at: Option<usize>, keep: u8) -> Cut {
        Cut {
            mem: std::vec![0xFF; 64],
            programmed: 0,
            cut_at,
            keep,
        }
    }

    #[test]
    fn releases_only_go_up_and_survive_reopening() {
        let mut s = ReleaseStore::open(flash(None, 0), 16, 48).unwrap();
        assert_eq!((s.confirmed(), s.free()), (0, 6));
        assert!(s.raise(3).unwrap());
        assert!(!s.raise(2).unwrap());
        assert!(!s.raise(3).unwrap());
        assert!(s.raise(9).unwrap());
        let s = ReleaseStore::open(s.into_inner(), 16, 48).unwrap();
        assert_eq!((s.confirmed(), s.free(), s.torn()), (9, 4, 0));
        let mut s = s;
        for r in 10..14 {
            s.raise(r).unwrap();
        }
        assert_eq!(s.raise(20), Err(StoreError::Full));
        assert_eq!(s.confirmed(), 13);
    }

    /// A cut in any byte of the record, with any subset of its bits
    /// written, leaves the old release: never lower, never a release that
    /// was not written whole. The next raise goes after the torn record.
    #[test]
    fn a_cut_at_any_bit_of_a_record_keeps_the_old_release() {
        for cut in 1..=RECORD_LEN {
            for keep in [0x00u8, 0x01, 0x0F, 0x55, 0xAA, 0xF0, 0xFE, 0xFF] {
                let mut s = ReleaseStore::open(flash(None, 0), 0, 64).unwrap();
                s.raise(7).unwrap();
                let mut f = s.into_inner();
                f.cut_at = Some(f.programmed + cut);
                f.keep = keep;
                let mut s = ReleaseStore::open(f, 0, 64).unwrap();
                assert!(s.raise(0x0100_0007).is_err());
                let mut f = s.into_inner();
                f.cut_at = None;
                let whole = f.mem[8..16] == record(0x0100_0007);
                let mut s = ReleaseStore::open(f, 0, 64).unwrap();
                let expect = if whole { 0x0100_0007 } else { 7 };
                assert_eq!(s.confirmed(), expect, "cut in byte {cut}, bits {keep:#04x}");
                assert!(s.torn() <= 1);
                s.raise(0x0200_0000).unwrap();
                let s = ReleaseStore::open(s.into_inner(), 0, 64).unwrap();
                assert_eq!(s.confirmed(), 0x0200_0000);
            }
        }
    }
}

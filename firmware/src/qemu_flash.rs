//! The QEMU board's release store sector. QEMU models the STM32F405's flash
//! as read-only, so the sector is a host file, read and written over
//! semihosting with NOR flash's rules: programming only clears bits (the
//! new byte is the old AND the written one), erasing sets 0xFF, and bytes
//! past the file's end read as erased. Without a file (no `store=`) it is
//! a few records of RAM, which last one run. [`FileFlash::cut_at`] injects a
//! power cut: during the n-th byte programmed, all but the highest of the
//! bits it clears are cleared, and the board stops at once, as it would when
//! its supply fails.

use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};
use semihosting::fs::File;
use semihosting::io::{Read as _, Seek as _, SeekFrom, Write as _};

/// A failed semihosting call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileError(pub NorFlashErrorKind);

impl NorFlashError for FileError {
    fn kind(&self) -> NorFlashErrorKind {
        self.0
    }
}

/// Bytes of the RAM stand-in (32 records).
pub const RAM_LEN: usize = 256;

// One instance, in main's frame; there is no heap to box the 256 bytes.
#[allow(clippy::large_enum_variant)]
enum Backing {
    File(File),
    Ram([u8; RAM_LEN]),
}

/// The sector, in a host file (or RAM).
pub struct FileFlash {
    backing: Backing,
    len: u32,
    programmed: u32,
    /// The byte (counted from 1 over this run's writes) whose write the
    /// power cut interrupts.
    pub cut_at: Option<u32>,
}

impl FileFlash {
    /// Opens `path` as a sector of `len` bytes (semihosting cannot create a
    /// file without truncating one: the host creates it, empty for a new
    /// board).
    ///
    /// # Errors
    /// The host refusing to open the file for reading and writing.
    pub fn open(path: &core::ffi::CStr, len: u32) -> Result<FileFlash, FileError> {
        let file = File::options()
            .read(true)
            .write(true)
            .open(path)
            .map_err(|_| FileError(NorFlashErrorKind::Other))?;
        Ok(FileFlash {
            backing: Backing::File(file),
            len,
            programmed: 0,
            cut_at: None,
        })
    }

    /// A sector of [`RAM_LEN`] bytes in RAM, erased: it lasts one run.
    pub fn in_ram() -> FileFlash {
        FileFlash {
            backing: Backing::Ram([0xFF; RAM_LEN]),
            len: RAM_LEN as u32,
            programmed: 0,
            cut_at: None,
        }
    }

    /// Bytes of the sector.
    pub fn len(&self) -> u32 {
        self.len
    }

    /// Whether the sector has no bytes.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Writes one byte as it is.
    fn put(&mut self, at: u32, b: u8) -> Result<(), FileError> {
        match &mut self.backing {
            Backing::File(f) => {
                Self::io(f.seek(SeekFrom::Start(at as u64)))?;
                Self::io(f.write_all(&[b]))
            }
            Backing::Ram(r) => {
                r[at as usize] = b;
                Ok(())
            }
        }
    }

    fn io<T>(r: semihosting::io::Result<T>) -> Result<T, FileError> {
        r.map_err(|_| FileError(NorFlashErrorKind::Other))
    }

    fn check(&self, offset: u32, n: usize) -> Result<(), FileError> {
        if offset as usize + n > self.len as usize {
            return Err(FileError(NorFlashErrorKind::OutOfBounds));
        }
        Ok(())
    }
}

impl ErrorType for FileFlash {
    type Error = FileError;
}

impl ReadNorFlash for FileFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), FileError> {
        self.check(offset, bytes.len())?;
        let file = match &mut self.backing {
            Backing::File(f) => f,
            Backing::Ram(r) => {
                let o = offset as usize;
                bytes.copy_from_slice(&r[o..o + bytes.len()]);
                return Ok(());
            }
        };
        bytes.fill(0xFF);
        let end = Self::io(file.seek(SeekFrom::End(0)))?;
        if (offset as u64) < end {
            Self::io(file.seek(SeekFrom::Start(offset as u64)))?;
            let n = ((end - offset as u64) as usize).min(bytes.len());
            let mut got = 0;
            while got < n {
                match Self::io(file.read(&mut bytes[got..n]))? {
                    0 => break,
                    k => got += k,
                }
            }
        }
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.len as usize
    }
}

impl NorFlash for FileFlash {
    const WRITE_SIZE: usize = 1;
    const ERASE_SIZE: usize = 128 * 1024;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), FileError> {
        self.check(from, to.saturating_sub(from) as usize)?;
        for at in from..to {
            self.put(at, 0xFF)?;
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), FileError> {
        self.check(offset, bytes.len())?;
        for (i, &b) in bytes.iter().enumerate() {
            let at = offset + i as u32;
            let mut old = [0u8; 1];
            self.read(at, &mut old)?;
            self.programmed += 1;
            let cut = Some(self.programmed) == self.cut_at;
            // Cut: the highest bit this write clears stays set.
            let clears = old[0] & !b;
            let highest = if clears == 0 {
                0
            } else {
                0x80u8 >> clears.leading_zeros()
            };
            let new = if cut {
                (old[0] & b) | highest
            } else {
                old[0] & b
            };
            self.put(at, new)?;
            if cut {
                defmt::println!(
                    "power cut (injected) during byte {=u32} written to the release store",
                    self.programmed
                );
                semihosting::process::exit(3);
            }
        }
        Ok(())
    }
}

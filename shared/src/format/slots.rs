//! Two weight slots (A/B) in flash, so that an update cut off at any point
//! leaves the previous model in service.
//!
//! A slot is a header of [`HEADER_LEN`] bytes, then, at [`BODY_OFFSET`], a
//! weight file. The header is written last: `MAGIC`, a sequence number, the
//! file's length and CRC-32, and the header's own CRC-32 over the 28 bytes
//! before it (all little-endian). Erased flash (all 0xFF, or 0x00 on the
//! QEMU board) has no magic. The file is a signed weight file
//! ([`crate::format::signature`]). At boot the newest slot (highest
//! release, then sequence) whose header, CRC, signature, release, decoding,
//! capacity check and self-test all pass is used; the reasons the others
//! were passed over are reported.

use crate::format::crc::crc32;
use crate::format::signature::{self, KeyId, PublicKey, SignatureError};
use crate::format::weights::{WeightError, Weights};

/// The first 8 bytes of a written header.
pub const MAGIC: [u8; 8] = *b"MLWSLOT1";
/// Bytes of the header.
pub const HEADER_LEN: usize = 32;
/// Where the weight file starts in a slot (a flash word boundary; the
/// header stays in its own flash page on chips with small pages).
pub const BODY_OFFSET: usize = 256;

/// Where a board keeps its two slots: declared once, here. The
/// firmware's linker scripts (`firmware/memory-qemu.x`, `memory-nucleo.x`) must
/// say the same (a test in `tests/tests/firmware.rs` reads them), and the
/// host's flash plans (`magloc_train::flash`) are built from these.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlotMap {
    /// Start addresses of slots A and B (each one erase sector).
    pub starts: [u32; 2],
    /// Bytes per slot.
    pub len: u32,
    /// Start and length of the release store
    /// ([`crate::format::release`]; one erase sector, never erased).
    pub release: [u32; 2],
}

/// The QEMU board (netduinoplus2, STM32F405): flash sectors 10 and 11; the
/// release store in sector 9.
pub const QEMU_BOARD: SlotMap = SlotMap {
    starts: [0x080C_0000, 0x080E_0000],
    len: 128 * 1024,
    release: [0x080A_0000, 128 * 1024],
};

/// The NUCLEO-F401RE (STM32F401RE, 512 KiB): flash sectors 6 and 7; the
/// release store in sector 1 (16 KiB, between the vector table's sector 0
/// and the code's sectors 2-5).
pub const NUCLEO_F401RE: SlotMap = SlotMap {
    starts: [0x0804_0000, 0x0806_0000],
    len: 128 * 1024,
    release: [0x0800_4000, 16 * 1024],
};

/// A slot's header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Header {
    /// Higher is newer.
    pub sequence: u32,
    /// Bytes of the weight file.
    pub length: u32,
    /// CRC-32 of the weight file.
    pub crc: u32,
}

impl Header {
    /// The header's bytes.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let mut b = [0xFFu8; HEADER_LEN];
        b[..8].copy_from_slice(&MAGIC);
        b[8..12].copy_from_slice(&self.sequence.to_le_bytes());
        b[12..16].copy_from_slice(&self.length.to_le_bytes());
        b[16..20].copy_from_slice(&self.crc.to_le_bytes());
        let c = crc32(&b[..28]);
        b[28..32].copy_from_slice(&c.to_le_bytes());
        b
    }

    /// Parses a header.
    ///
    /// # Errors
    /// [`SlotError::Empty`] (no magic: never written, or erased),
    /// [`SlotError::BadHeader`] (its CRC fails: a torn write).
    pub fn parse(b: &[u8]) -> Result<Header, SlotError> {
        if b.len() < HEADER_LEN || b[..8] != MAGIC {
            return Err(SlotError::Empty);
        }
        let u = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        if u(28) != crc32(&b[..28]) {
            return Err(SlotError::BadHeader);
        }
        Ok(Header {
            sequence: u(8),
            length: u(12),
            crc: u(16),
        })
    }
}

/// Why a slot was passed over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SlotError {
    /// No header: never written, erased, or cut before its header.
    Empty,
    /// The header's own CRC fails.
    BadHeader,
    /// The header's length runs past the slot.
    TooLong(u32),
    /// The file's CRC is not the header's (a cut or corrupted body).
    BadBody,
    /// The file's signature was refused (unsigned, another key, changed).
    Signature(SignatureError),
    /// A release older than the one this board has confirmed.
    Rollback {
        /// The file's release.
        release: u32,
        /// The highest release the board has confirmed.
        confirmed: u32,
    },
    /// The weight file was refused by the decoder or does not fit the build.
    Refused(WeightError),
    /// The self-test failed on this board.
    SelfTest(crate::pipeline::selftest::SelfTestError),
}

impl core::fmt::Display for SlotError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SlotError::Empty => write!(f, "empty"),
            SlotError::BadHeader => write!(f, "header CRC mismatch (a torn write)"),
            SlotError::TooLong(n) => write!(f, "length {n} runs past the slot"),
            SlotError::BadBody => write!(f, "weight file CRC differs from the header's"),
            SlotError::Signature(e) => write!(f, "signature refused: {e}"),
            SlotError::Rollback { release, confirmed } => write!(
                f,
                "rollback refused: release {release} is older than release {confirmed}, the highest this board has confirmed"
            ),
            SlotError::Refused(e) => write!(f, "weights refused: {e}"),
            SlotError::SelfTest(e) => write!(f, "self-test failed: {e:?}"),
        }
    }
}

impl core::error::Error for SlotError {}

/// A slot that opened: its header, its signed file's release and key, the
/// weights (borrowed from the slot).
#[derive(Debug, Clone)]
pub struct Opened<'a> {
    /// The header.
    pub header: Header,
    /// The signed release.
    pub release: u32,
    /// The key that signed it.
    pub key: KeyId,
    /// The weights.
    pub weights: Weights<'a>,
}

impl Opened<'_> {
    /// The order of slots: the higher release, then the higher sequence.
    pub fn rank(&self) -> (u32, u32) {
        (self.release, self.header.sequence)
    }
}

/// The header and the signed weight file of `slot`, checked up to decoding:
/// the CRC, the signature by one of `keys`, a release not below
/// `confirmed`, the decoder.
///
/// # Errors
/// [`SlotError`] up to [`SlotError::Refused`].
pub fn open<'a>(
    slot: &'a [u8],
    keys: &[PublicKey],
    confirmed: u32,
) -> Result<Opened<'a>, SlotError> {
    let h = Header::parse(slot)?;
    let end = BODY_OFFSET
        .checked_add(h.length as usize)
        .filter(|&e| e <= slot.len())
        .ok_or(SlotError::TooLong(h.length))?;
    let file = &slot[BODY_OFFSET..end];
    if crc32(file) != h.crc {
        return Err(SlotError::BadBody);
    }
    let s = signature::verify(file, keys).map_err(SlotError::Signature)?;
    if s.release < confirmed {
        return Err(SlotError::Rollback {
            release: s.release,
            confirmed,
        });
    }
    let weights = Weights::from_bytes(s.body).map_err(SlotError::Refused)?;
    Ok(Opened {
        header: h,
        release: s.release,
        key: s.key,
        weights,
    })
}

/// A whole slot's image: header, padding, the weight file.
#[cfg(feature = "std")]
pub fn image(file: &[u8], sequence: u32) -> std::vec::Vec<u8> {
    let mut out = std::vec![0xFFu8; BODY_OFFSET + file.len()];
    out[..HEADER_LEN].copy_from_slice(
        &Header {
            sequence,
            length: file.len() as u32,
            crc: crc32(file),
        }
        .to_bytes(),
    );
    out[BODY_OFFSET..].copy_from_slice(file);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_round_trips_and_tears_are_seen() {
        let h = Header {
            sequence: 7,
            length: 1234,
            crc: 0xDEAD_BEEF,
        };
        let b = h.to_bytes();
        assert_eq!(Header::parse(&b), Ok(h));
        for i in 8..HEADER_LEN {
            let mut t = b;
            t[i] ^= 1;
            assert_eq!(Header::parse(&t), Err(SlotError::BadHeader), "byte {i}");
        }
        assert_eq!(Header::parse(&[0xFF; 32]), Err(SlotError::Empty));
        assert_eq!(Header::parse(&[0; 32]), Err(SlotError::Empty));
    }
}

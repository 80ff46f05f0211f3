//! The weights' flash slot: a `u32` little-endian length, then the weight
//! file (`docs/weight-format.md`). The linker script (`memory.x`) places the
//! slot; the decoder borrows the weights from flash, never copying them.

use magloc_shared::weights::{WeightError, Weights};

/// Why a slot holds no usable weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, defmt::Format)]
pub enum SlotError {
    /// The length is 0 or all ones (erased flash): nothing flashed.
    Empty,
    /// The length is longer than the slot.
    TooLong(u32),
    /// The file is there and was refused.
    Refused(WeightError),
}

/// Decodes the weights in `slot` (the whole flash region).
///
/// # Errors
/// [`SlotError`].
pub fn decode(slot: &[u8]) -> Result<Weights<'_>, SlotError> {
    let Some((len, rest)) = slot.split_first_chunk::<4>() else {
        return Err(SlotError::Empty);
    };
    let n = u32::from_le_bytes(*len);
    if n == 0 || n == u32::MAX {
        return Err(SlotError::Empty);
    }
    let file = rest.get(..n as usize).ok_or(SlotError::TooLong(n))?;
    Weights::from_bytes(file).map_err(SlotError::Refused)
}

/// The slot as the linker placed it: `_weights_start`, `_weights_len` in
/// `memory.x`.
#[cfg(target_os = "none")]
pub fn flash() -> &'static [u8] {
    extern "C" {
        static _weights_start: u8;
        static _weights_len: u8;
    }
    // SAFETY: memory.x defines the two symbols as the start and the length
    // of a flash region that nothing writes while the firmware runs; flash
    // is readable as bytes at any alignment.
    #[allow(unsafe_code)]
    unsafe {
        let start = core::ptr::addr_of!(_weights_start);
        let len = core::ptr::addr_of!(_weights_len) as usize;
        core::slice::from_raw_parts(start, len)
    }
}

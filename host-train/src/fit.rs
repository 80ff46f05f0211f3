//! Whether the board can hold a weight file: its buffers and a flash slot.
//! What `magloc export` refuses without `--force`, `magloc predict` warns
//! about and `magloc qemu` refuses before it runs.

/// Why the board cannot hold weights `w` in a file of `file_len` bytes
/// (signed or not): its buffers ([`magloc_shared::pipeline::locator::BoardLocator::fits`]),
/// or a flash slot (the NUCLEO-F401RE's and the QEMU board's, header
/// included). None when it can.
pub fn board_misfit(
    w: &magloc_shared::format::weights::Weights<'_>,
    file_len: usize,
) -> Option<String> {
    use magloc_shared::format::slots::{BODY_OFFSET, NUCLEO_F401RE};
    if let Err(e) = magloc_shared::pipeline::locator::BoardLocator::fits(w) {
        return Some(e.to_string());
    }
    let slot = NUCLEO_F401RE.len as usize;
    (BODY_OFFSET + file_len > slot).then(|| {
        format!(
            "the flash slot: the file is {file_len} bytes, a slot holds {} after its header ({} bytes over)",
            slot - BODY_OFFSET,
            BODY_OFFSET + file_len - slot
        )
    })
}

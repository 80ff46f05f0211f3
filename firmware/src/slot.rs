//! The two weight slots (A/B, `magloc_shared::format::slots`) as the linker placed
//! them, and the choice at boot: the newest slot whose header, file,
//! capacity and self-test all pass; every slot passed over is reported with
//! its reason. The decoder borrows the weights from flash, never copying
//! them.

use magloc_shared::format::slots::{self, Header, SlotError};
use magloc_shared::format::weights::Weights;
use magloc_shared::pipeline::locator::BoardLocator;

/// Slot names, for the log.
pub const NAMES: [&str; 2] = ["A", "B"];

/// The slots, from `_slot_a_start`, `_slot_b_start` and `_slot_len` in
/// `memory.x`.
#[cfg(target_os = "none")]
pub fn flash() -> [&'static [u8]; 2] {
    extern "C" {
        static _slot_a_start: u8;
        static _slot_b_start: u8;
        static _slot_len: u8;
    }
    let a = core::ptr::addr_of!(_slot_a_start);
    let b = core::ptr::addr_of!(_slot_b_start);
    let len = core::ptr::addr_of!(_slot_len) as usize;
    // SAFETY: memory.x defines the symbols as the starts and the length of
    // two flash regions that nothing writes while the firmware runs; flash
    // is readable as bytes at any alignment.
    #[allow(unsafe_code)]
    unsafe {
        [
            core::slice::from_raw_parts(a, len),
            core::slice::from_raw_parts(b, len),
        ]
    }
}

/// A decoded slot.
pub struct Candidate<'a> {
    /// 0 = A, 1 = B.
    pub slot: usize,
    /// Its header.
    pub header: Header,
    /// Its weights.
    pub weights: Weights<'a>,
}

/// The slots that decode, newest first; the others are logged.
pub fn candidates<'a>(slots: [&'a [u8]; 2]) -> [Option<Candidate<'a>>; 2] {
    let mut out: [Option<Candidate<'a>>; 2] = [None, None];
    for (i, s) in slots.into_iter().enumerate() {
        match slots::open(s) {
            Ok((header, weights)) => {
                out[i] = Some(Candidate {
                    slot: i,
                    header,
                    weights,
                })
            }
            Err(SlotError::Empty) => defmt::info!("slot {=str}: empty", NAMES[i]),
            Err(e) => defmt::warn!("slot {=str} passed over: {}", NAMES[i], e),
        }
    }
    let newer = |c: &Option<Candidate<'_>>| c.as_ref().map_or(0, |c| c.header.sequence as u64 + 1);
    if newer(&out[1]) > newer(&out[0]) {
        out.swap(0, 1);
    }
    out
}

/// The newest slot not yet `rejected` whose weights decode and fit the
/// board's buffers; the others are logged (and marked rejected when they
/// do not fit). The caller builds the pipeline and runs the self-test.
pub fn next<'a>(slots: [&'a [u8]; 2], rejected: &mut [bool; 2]) -> Option<Candidate<'a>> {
    for c in candidates(slots).into_iter().flatten() {
        if rejected[c.slot] {
            continue;
        }
        match BoardLocator::fits(&c.weights) {
            Ok(()) => return Some(c),
            Err(e) => {
                defmt::warn!(
                    "slot {=str} passed over: {}",
                    NAMES[c.slot],
                    SlotError::Refused(e)
                );
                rejected[c.slot] = true;
            }
        }
    }
    None
}

/// [`next`], waiting (`wait`, then every slot again) while there is none.
pub fn next_or_wait<'a>(
    slots: [&'a [u8]; 2],
    rejected: &mut [bool; 2],
    mut wait: impl FnMut(),
) -> Candidate<'a> {
    loop {
        if let Some(c) = next(slots, rejected) {
            return c;
        }
        defmt::error!("no usable weights in either slot; waiting for new weights");
        wait();
        *rejected = [false; 2];
    }
}

/// Runs the self-test of `current`'s weights on `loc` (built from them);
/// on failure loads the next usable slot into `loc`, in place, and tries
/// again. Returns the slot in service.
pub fn confirm<'a>(
    loc: &mut BoardLocator<'a>,
    mut current: Candidate<'a>,
    slots: [&'a [u8]; 2],
    rejected: &mut [bool; 2],
    mut wait: impl FnMut(),
) -> usize {
    loop {
        let name = NAMES[current.slot];
        match magloc_shared::pipeline::selftest::check(loc) {
            Ok(()) => {
                defmt::println!(
                    "using slot {=str} (sequence {=u32}): {=str}, self-test passed",
                    name,
                    current.header.sequence,
                    loc.weights().name
                );
                return current.slot;
            }
            Err(e) => {
                defmt::warn!("slot {=str} passed over: {}", name, SlotError::SelfTest(e));
                rejected[current.slot] = true;
            }
        }
        current = next_or_wait(slots, rejected, &mut wait);
        if loc.load(current.weights.clone()).is_err() {
            rejected[current.slot] = true;
        }
    }
}

/// The boot both boards share: `boot!(loc, wait)` binds `loc`, one
/// pipeline, built once and in place (it is most of the RAM), from the
/// newest slot that decodes and fits, then confirmed by its self-test
/// ([`confirm`]; a slot that fails it is replaced in place by the next).
/// `wait`, a closure expression (it is written out at each use), is the
/// board's pause while no slot is usable (a host tool writes them).
///
/// A macro that binds, not a function or a block that returns: the
/// pipeline (53 KB) must be built in the binding's own stack slot. Returned
/// from a function, or as a block's value, it was copied once more, and
/// main's frame grew from 57,552 to 110,808 bytes (measured under QEMU),
/// past the NUCLEO-F401RE's RAM.
#[macro_export]
macro_rules! boot {
    ($loc:ident, $wait:expr) => {
        let slots = $crate::slot::flash();
        let mut rejected = [false; 2];
        let mut current = $crate::slot::next_or_wait(slots, &mut rejected, $wait);
        let mut $loc = loop {
            match magloc_shared::pipeline::locator::BoardLocator::new(current.weights.clone()) {
                Ok(l) => break l,
                Err(_) => {
                    rejected[current.slot] = true;
                    current = $crate::slot::next_or_wait(slots, &mut rejected, $wait);
                }
            }
        };
        $crate::slot::confirm(&mut $loc, current, slots, &mut rejected, $wait);
    };
}

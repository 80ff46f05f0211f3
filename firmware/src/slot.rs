//! The two weight slots (A/B, `magloc_shared::format::slots`) as the linker placed
//! them, and the choice at boot: the newest slot whose header, file,
//! signature, release, capacity and self-test all pass; every slot passed
//! over is reported with its reason. The release of the slot put in
//! service is recorded in the release store, and lower ones are refused
//! from then on. The decoder borrows the weights from flash, never copying
//! them.

use magloc_shared::format::release::ReleaseStore;
use magloc_shared::format::slots::{self, Header, SlotError};
use magloc_shared::format::weights::Weights;
use magloc_shared::pipeline::locator::BoardLocator;

/// The public keys this firmware trusts, built into its image by
/// `build.rs` from `keys/trusted.pub` (or `MAGLOC_TRUSTED_KEYS`).
pub mod keys {
    include!(concat!(env!("OUT_DIR"), "/trusted_keys.rs"));
}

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

/// The release store's region (`_release_start`, `_release_len` in
/// `memory.x`): its offset from the start of flash and its length.
#[cfg(target_os = "none")]
pub fn release_region() -> (u32, u32) {
    extern "C" {
        static _release_start: u8;
        static _release_len: u8;
    }
    let start = core::ptr::addr_of!(_release_start) as u32;
    let len = core::ptr::addr_of!(_release_len) as u32;
    (start - 0x0800_0000, len)
}

/// Logs the keys the firmware trusts, and warns when the development key
/// (whose secret is public) is one of them.
pub fn log_keys() {
    for k in &keys::TRUSTED_KEYS {
        defmt::info!(
            "trusted key {}",
            magloc_shared::format::signature::KeyId::of(k)
        );
    }
    if keys::TRUSTS_DEVELOPMENT_KEY {
        defmt::warn!(
            "this firmware trusts the development key, whose secret is public: build it with your own keys (MAGLOC_TRUSTED_KEYS) for a fleet"
        );
    }
}

/// A slot that opened.
pub struct Candidate<'a> {
    /// 0 = A, 1 = B.
    pub slot: usize,
    /// Its header.
    pub header: Header,
    /// Its signed release.
    pub release: u32,
    /// Its weights.
    pub weights: Weights<'a>,
}

/// The slots whose signature verifies with a trusted key and whose release
/// is not below `confirmed`, newest (release, then sequence) first; the
/// others are logged with their reasons.
pub fn candidates<'a>(slots: [&'a [u8]; 2], confirmed: u32) -> [Option<Candidate<'a>>; 2] {
    let mut out: [Option<Candidate<'a>>; 2] = [None, None];
    let mut rank = [None; 2];
    for (i, s) in slots.into_iter().enumerate() {
        match slots::open(s, &keys::TRUSTED_KEYS, confirmed) {
            Ok(o) => {
                rank[i] = Some(o.rank());
                out[i] = Some(Candidate {
                    slot: i,
                    header: o.header,
                    release: o.release,
                    weights: o.weights,
                })
            }
            Err(SlotError::Empty) => defmt::info!("slot {=str}: empty", NAMES[i]),
            Err(e) => defmt::warn!("slot {=str} passed over: {}", NAMES[i], e),
        }
    }
    if rank[1] > rank[0] {
        out.swap(0, 1);
    }
    out
}

/// The newest slot not yet `rejected` whose weights decode and fit the
/// board's buffers; the others are logged (and marked rejected when they
/// do not fit). The caller builds the pipeline and runs the self-test.
pub fn next<'a>(
    slots: [&'a [u8]; 2],
    confirmed: u32,
    rejected: &mut [bool; 2],
) -> Option<Candidate<'a>> {
    for c in candidates(slots, confirmed).into_iter().flatten() {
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
    confirmed: u32,
    rejected: &mut [bool; 2],
    mut wait: impl FnMut(),
) -> Candidate<'a> {
    loop {
        if let Some(c) = next(slots, confirmed, rejected) {
            return c;
        }
        defmt::error!("no usable weights in either slot; waiting for new weights");
        wait();
        *rejected = [false; 2];
    }
}

/// Runs the self-test of `current`'s weights on `loc` (built from them);
/// on failure loads the next usable slot into `loc`, in place, and tries
/// again. The slot that passes is confirmed: its release is written to
/// `store` when higher than the one there (a failed write is reported, and
/// the board carries on). Returns the slot in service.
pub fn confirm<'a, F: embedded_storage::nor_flash::NorFlash>(
    loc: &mut BoardLocator<'a>,
    mut current: Candidate<'a>,
    slots: [&'a [u8]; 2],
    store: &mut ReleaseStore<F>,
    rejected: &mut [bool; 2],
    mut wait: impl FnMut(),
) -> usize {
    loop {
        let name = NAMES[current.slot];
        match magloc_shared::pipeline::selftest::check(loc) {
            Ok(()) => {
                defmt::println!(
                    "using slot {=str} (release {=u32}, sequence {=u32}): {=str}, self-test passed",
                    name,
                    current.release,
                    current.header.sequence,
                    loc.weights().name
                );
                let before = store.confirmed();
                match store.raise(current.release) {
                    Ok(true) => defmt::println!(
                        "release {=u32} confirmed (was {=u32}; {=u32} records free)",
                        current.release,
                        before,
                        store.free()
                    ),
                    Ok(false) => {}
                    Err(e) => defmt::warn!(
                        "release {=u32} not recorded: {}; the board stays at release {=u32}",
                        current.release,
                        e,
                        store.confirmed()
                    ),
                }
                return current.slot;
            }
            Err(e) => {
                defmt::warn!("slot {=str} passed over: {}", name, SlotError::SelfTest(e));
                rejected[current.slot] = true;
            }
        }
        current = next_or_wait(slots, store.confirmed(), rejected, &mut wait);
        if loc.load(current.weights.clone()).is_err() {
            rejected[current.slot] = true;
        }
    }
}

/// The boot both boards share: `boot!(loc, store, wait)` binds `loc`, one
/// pipeline, built once and in place (it is most of the RAM), from the
/// newest slot that verifies (a trusted key's signature, a release not
/// below `store`'s, a [`ReleaseStore`]), decodes and fits, then confirmed
/// by its self-test ([`confirm`]; a slot that fails it is replaced in place
/// by the next).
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
    ($loc:ident, $store:expr, $wait:expr) => {
        let slots = $crate::slot::flash();
        let store = $store;
        $crate::slot::log_keys();
        defmt::println!(
            "release store: release {=u32} confirmed, {=u32} records free, {=u32} torn passed over",
            store.confirmed(),
            store.free(),
            store.torn()
        );
        let mut rejected = [false; 2];
        let mut current =
            $crate::slot::next_or_wait(slots, store.confirmed(), &mut rejected, $wait);
        let mut $loc = loop {
            match magloc_shared::pipeline::locator::BoardLocator::new(current.weights.clone()) {
                Ok(l) => break l,
                Err(_) => {
                    rejected[current.slot] = true;
                    current =
                        $crate::slot::next_or_wait(slots, store.confirmed(), &mut rejected, $wait);
                }
            }
        };
        $crate::slot::confirm(&mut $loc, current, slots, store, &mut rejected, $wait);
    };
}

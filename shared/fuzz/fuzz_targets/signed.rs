//! The signature trailer's parsing and verification on arbitrary bytes (as
//! a board reads a slot's file): typed errors, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magloc_shared::fuzzing;

fuzz_target!(|data: &[u8]| {
    fuzzing::signed(data);
});

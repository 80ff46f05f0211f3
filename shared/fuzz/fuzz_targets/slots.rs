//! The slot header and slot decoding on arbitrary bytes (as a board reads
//! its flash): typed errors, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magloc_shared::fuzzing;

fuzz_target!(|data: &[u8]| {
    fuzzing::slot(data);
});

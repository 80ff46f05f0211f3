//! The weight-file decoder on arbitrary bytes: it returns a typed error or
//! weights that the board's pipeline accepts or refuses by name, and a
//! pipeline built from them runs without panicking.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magloc_shared::fuzzing;

fuzz_target!(|data: &[u8]| {
    fuzzing::weights(data);
});

//! The trace readers (whole-buffer and streamed) on arbitrary bytes: typed
//! errors, never a panic, and the two agree on every sample they accept.
#![no_main]

use libfuzzer_sys::fuzz_target;
use magloc_shared::fuzzing;

fuzz_target!(|data: &[u8]| {
    fuzzing::trace(data);
});

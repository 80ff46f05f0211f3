//! Peak stack use, measured by painting: at boot the free RAM between the
//! end of the statics and the stack pointer is filled with a pattern; at the
//! end, the lowest word no longer holding it marks how deep the stack went.
//! (The symbols come from cortex-m-rt's `link.x`.)

const PATTERN: u32 = 0xDEAD_BEEF;

extern "C" {
    static __sheap: u32;
    static _stack_start: u32;
}

fn bounds() -> (usize, usize) {
    // Only the symbols' addresses are taken, never their values.
    (
        core::ptr::addr_of!(__sheap) as usize,
        core::ptr::addr_of!(_stack_start) as usize,
    )
}

/// Paints the free RAM below the current stack pointer (less a margin for
/// this function's own frame); returns the stack depth at the call, in
/// bytes. Call first thing in `main`, and again before a loop whose own
/// use is to be measured.
#[inline(never)]
pub fn paint() -> usize {
    let (low, top) = bounds();
    let here = cortex_m::register::msp::read() as usize;
    let sp = here - 256;
    let mut p = (low + 3) & !3;
    while p < sp {
        // SAFETY: [low, sp) lies between the end of the statics and the
        // stack in use: memory nothing else owns while main runs.
        #[allow(unsafe_code)]
        unsafe {
            core::ptr::write_volatile(p as *mut u32, PATTERN);
        }
        p += 4;
    }
    top - here
}

/// The deepest the stack has been since [`paint`], in bytes, and the RAM
/// the statics leave it.
pub fn peak() -> (usize, usize) {
    let (low, top) = bounds();
    let mut p = (low + 3) & !3;
    while p < top {
        // SAFETY: reads of RAM inside the painted region.
        #[allow(unsafe_code)]
        let v = unsafe { core::ptr::read_volatile(p as *const u32) };
        if v != PATTERN {
            break;
        }
        p += 4;
    }
    (top - p, top - low)
}

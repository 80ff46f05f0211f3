//! Counting instructions on the QEMU board, which has no DWT cycle counter:
//! SysTick runs from the processor clock, and under `qemu -icount shift=0`
//! every instruction advances virtual time by 1 ns, so SysTick ticks are
//! proportional to instructions. [`Stopwatch::calibrate`] measures the ratio
//! on a loop of a known instruction count, so nothing depends on the clock
//! QEMU models.

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;

/// SysTick reloads at its 24-bit maximum (the pipeline takes differences modulo it).
const RELOAD: u32 = magloc_shared::pipeline::locator::TICK_MASK;

/// A free-running SysTick.
pub struct Stopwatch {
    syst: SYST,
    /// Instructions per 1024 ticks (from [`Stopwatch::calibrate`]).
    pub instr_per_1024_ticks: u32,
}

impl Stopwatch {
    /// Starts SysTick on the processor clock, counting down from 2^24 - 1.
    pub fn new(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(RELOAD);
        syst.clear_current();
        syst.enable_counter();
        Stopwatch {
            syst,
            instr_per_1024_ticks: 1024,
        }
    }

    /// The counter now.
    pub fn now(&self) -> u32 {
        SYST::get_current()
    }

    /// Ticks from `start` (a [`Stopwatch::now`]) to now; correct while less
    /// than 2^24 ticks pass.
    pub fn ticks_since(&self, start: u32) -> u32 {
        start.wrapping_sub(self.now()) & RELOAD
    }

    /// Ticks to instructions.
    pub fn instructions(&self, ticks: u32) -> u64 {
        ticks as u64 * self.instr_per_1024_ticks as u64 / 1024
    }

    /// Times a loop of exactly `2 * 100_000` instructions (`subs`, `bne`)
    /// and sets the ratio.
    pub fn calibrate(&mut self) {
        const N: u32 = 100_000;
        let t = self.now();
        spin(N);
        let ticks = self.ticks_since(t).max(1);
        self.instr_per_1024_ticks = ((2 * N as u64 * 1024) / ticks as u64) as u32;
        let _ = &self.syst;
    }
}

/// `n` iterations of a two-instruction loop (`2 * n` instructions).
#[inline(never)]
pub fn spin(n: u32) {
    // SAFETY: a register-only countdown loop; it touches no memory.
    #[allow(unsafe_code)]
    unsafe {
        core::arch::asm!(
            "1:",
            "subs {0}, {0}, #1",
            "bne 1b",
            inout(reg) n => _,
            options(nomem, nostack),
        );
    }
}

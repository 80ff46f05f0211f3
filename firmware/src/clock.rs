//! Time on both boards, from TIM2: 32 bits, free-running from the timer
//! clock (84 MHz on the NUCLEO-F401RE; on QEMU's STM32F405 one tick a
//! nanosecond of virtual time, which `-icount shift=0` advances by one an
//! instruction and, with `sleep=off`, jumps to the next timer event while
//! the core sleeps). SysTick is left to pace the sampling task (`app`).
//!
//! The pipeline's own time excludes the sampling task's: [`sampling`]
//! adds what each run of it took, and [`pipeline_now`] subtracts it, so
//! that an update costs the same instructions however often the sampling
//! task preempts it.

use core::sync::atomic::{AtomicU32, Ordering};

use crate::pac;

/// Starts TIM2 counting up from 0 at the timer clock, wrapping at 2^32.
/// The board has enabled its clock (the NUCLEO through the RCC; QEMU's
/// timers need none).
pub fn start(tim2: pac::TIM2) {
    tim2.psc().write(|w| w.psc().set(0));
    tim2.arr().write(|w| w.arr().set(u32::MAX));
    // Loads the prescaler now, not at the first overflow.
    tim2.egr().write(|w| w.ug().set_bit());
    tim2.cr1().modify(|_, w| w.cen().set_bit());
    // Owned from here on by [`now`], which only reads the counter.
    let _ = tim2;
}

/// The counter now.
#[inline]
pub fn now() -> u32 {
    // SAFETY: a read of TIM2's counter, which has no side effect; after
    // [`start`] nothing writes TIM2.
    #[allow(unsafe_code)]
    unsafe {
        (*pac::TIM2::ptr()).cnt().read().bits()
    }
}

/// Ticks the sampling task has run, modulo 2^32.
static SAMPLING: AtomicU32 = AtomicU32::new(0);

/// The sampling task ran for `ticks`.
pub fn sampling(ticks: u32) {
    SAMPLING.fetch_add(ticks, Ordering::Relaxed);
}

/// Ticks the sampling task has run so far, modulo 2^32.
pub fn sampling_total() -> u32 {
    SAMPLING.load(Ordering::Relaxed)
}

/// [`now`] less the sampling task's time: the pipeline's own clock.
#[inline]
pub fn pipeline_now() -> u32 {
    now().wrapping_sub(SAMPLING.load(Ordering::Relaxed))
}

/// [`pipeline_now`] as the down-counter `Locator::set_clock` takes
/// (`magloc_shared::pipeline::locator::TICK_MASK` bits).
pub fn pipeline_down() -> u32 {
    !pipeline_now() & magloc_shared::pipeline::locator::TICK_MASK
}

/// Ticks to instructions, measured once on a loop of a known count.
#[derive(Clone, Copy, Debug)]
pub struct Rate {
    /// Instructions per 1024 ticks.
    pub instr_per_1024_ticks: u32,
}

impl Rate {
    /// Times [`crate::cycles::spin`]'s `2 * 100_000` instructions on [`now`].
    pub fn calibrate() -> Rate {
        const N: u32 = 100_000;
        let t = now();
        crate::cycles::spin(N);
        let ticks = now().wrapping_sub(t).max(1) as u64;
        // Rounded: the call around the loop adds a few instructions, which
        // truncation would turn into one part in 1024 too slow a clock.
        Rate {
            instr_per_1024_ticks: ((2 * N as u64 * 1024 + ticks / 2) / ticks) as u32,
        }
    }

    /// Ticks to instructions.
    pub fn instructions(self, ticks: u64) -> u64 {
        ticks * self.instr_per_1024_ticks as u64 / 1024
    }
}

//! One Ed25519 verifier (a feature) on the golden vector: instructions to
//! verify the whole message, a flipped signature, and a 1000-byte message
//! (which fails: the signature is not of it, but costs the same work), from
//! SysTick under `qemu -icount shift=0`, calibrated on a loop of known
//! length. Prints one line and exits through semihosting.
#![no_std]
#![no_main]

use core::sync::atomic::{AtomicU32, Ordering};
use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::{entry, exception};

static WRAPS: AtomicU32 = AtomicU32::new(0);
const RELOAD: u32 = 0x00FF_FFFF;

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

static MSG: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/msg.bin"));
static PK: [u8; 32] = *include_bytes!(concat!(env!("OUT_DIR"), "/pk.bin"));
static SIG: [u8; 64] = *include_bytes!(concat!(env!("OUT_DIR"), "/sig.bin"));

/// SysTick ticks since it started, wraps counted.
fn ticks() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::Relaxed);
        let c = SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == w {
            return w as u64 * (RELOAD as u64 + 1) + (RELOAD - c) as u64;
        }
    }
}

#[inline(never)]
fn verify(msg: &[u8], pk: &[u8; 32], sig: &[u8; 64]) -> bool {
    #[cfg(feature = "dalek")]
    {
        let Ok(k) = ed25519_dalek::VerifyingKey::from_bytes(pk) else {
            return false;
        };
        return k
            .verify_strict(msg, &ed25519_dalek::Signature::from_bytes(sig))
            .is_ok();
    }
    #[cfg(feature = "compact")]
    {
        let k = ed25519_compact::PublicKey::new(*pk);
        return k.verify(msg, &ed25519_compact::Signature::new(*sig)).is_ok();
    }
    #[cfg(feature = "salty")]
    {
        let Ok(k) = salty::PublicKey::try_from(pk) else {
            return false;
        };
        return k.verify(msg, &salty::Signature::from(sig)).is_ok();
    }
    #[allow(unreachable_code)]
    {
        core::hint::black_box((msg, pk, sig));
        false
    }
}

/// `n` iterations of a two-instruction loop.
#[inline(never)]
fn spin(n: u32) {
    // SAFETY: a register-only countdown loop; it touches no memory.
    unsafe {
        core::arch::asm!("1:", "subs {0}, {0}, #1", "bne 1b", inout(reg) n => _, options(nomem, nostack));
    }
}

#[entry]
fn main() -> ! {
    let mut cp = cortex_m::Peripherals::take().unwrap();
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(RELOAD);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();
    spin(100_000);
    let t = ticks();
    spin(1_000_000);
    let per_tick = 2_000_000.0 / (ticks() - t) as f64;
    let cost = |m: &[u8], s: &[u8; 64]| {
        let t = ticks();
        let ok = verify(core::hint::black_box(m), &PK, s);
        (ok, ((ticks() - t) as f64 * per_tick) as u64)
    };
    let (good, n_good) = cost(MSG, &SIG);
    let mut bad = SIG;
    bad[40] ^= 1;
    let (flipped, n_bad) = cost(MSG, &bad);
    let (short, n_short) = cost(&MSG[..1000], &SIG);
    semihosting::println!(
        "sigbench: message {} bytes: {} instructions ({}); flipped signature: {} ({}); 1000 bytes: {} ({})",
        MSG.len(),
        n_good,
        if good { "verified" } else { "REFUSED" },
        n_bad,
        if flipped { "VERIFIED" } else { "refused" },
        n_short,
        if short { "VERIFIED" } else { "refused" },
    );
    semihosting::process::exit(if good && !flipped && !short { 0 } else { 1 })
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    semihosting::process::exit(101)
}

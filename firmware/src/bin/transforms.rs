//! The transforms self-check: boots on the QEMU board `netduinoplus2`
//! (STM32F405, Cortex-M4F), computes golden cases of every image transform
//! with `magloc-shared` in `f32` (the board's FPU type) and in `f64`, and
//! reports the images over defmt (semihosting) as raw IEEE-754 bits, so the
//! host can compare them bit for bit with its own computation and, to 1e-5,
//! with pyts/scipy. Exits through semihosting: status 0 when every case
//! computed, 1 otherwise.
#![no_std]
#![no_main]

use cortex_m as _; // its critical-section implementation (single core)
use cortex_m_rt::entry;
use defmt_semihosting as _;
use magloc_shared::transforms::gaf::{self, GafKind};
use magloc_shared::transforms::paa::{self, Segmentation};
use magloc_shared::transforms::rp::{self, RpParams};
use magloc_shared::{transforms::mtf, Error, Metric, Real};
use stm32f4 as _; // the interrupt table cortex-m-rt links

/// A transform, as the golden fixture names it.
#[derive(Clone, Copy, defmt::Format)]
enum Method {
    Paa,
    Rp,
    Gasf,
    Gadf,
    Mtf,
}

/// One case of tests/fixtures/golden.json, embedded by build.rs.
struct GoldenCase {
    name: &'static str,
    method: Method,
    size: usize,
    metric: &'static str,
    dimension: usize,
    time_delay: usize,
    bins: usize,
    input: &'static [f32],
}

mod golden {
    use super::{GoldenCase, Method};
    include!(concat!(env!("OUT_DIR"), "/golden_cases.rs"));
}

const MAX_SERIES: usize = 512;
const MAX_CELLS: usize = magloc_shared::MAX_IMAGE_SIZE * magloc_shared::MAX_IMAGE_SIZE / 4;

/// Runs one case in the float type `F`; returns the number of output values.
fn run<F: Real>(case: &GoldenCase, out: &mut [F; MAX_CELLS]) -> Result<usize, Error> {
    let n = case.input.len();
    if n > MAX_SERIES {
        return Err(Error::BufferTooSmall {
            needed: n,
            got: MAX_SERIES,
        });
    }
    let mut x = [F::ZERO; MAX_SERIES];
    for (d, &s) in x.iter_mut().zip(case.input) {
        *d = F::from_f64(s as f64);
    }
    let x = &x[..n];
    let s = case.size;
    match case.method {
        Method::Paa => {
            paa::paa(x, s, Segmentation::Disjoint, out)?;
            Ok(s)
        }
        Method::Rp => {
            let p = RpParams {
                metric: Metric::from_name(case.metric)?,
                dimension: case.dimension,
                time_delay: case.time_delay,
            };
            let side = rp::recurrence_plot(x, s, &p, out)?;
            Ok(side * side)
        }
        Method::Gasf => gaf::gramian_angular_field(x, s, GafKind::Summation, out).map(|()| s * s),
        Method::Gadf => gaf::gramian_angular_field(x, s, GafKind::Difference, out).map(|()| s * s),
        Method::Mtf => {
            let mut scratch = [F::ZERO; MAX_SERIES];
            mtf::markov_transition_field(x, s, case.bins, &mut scratch, out).map(|()| s * s)
        }
    }
}

#[entry]
fn main() -> ! {
    defmt::println!(
        "magloc-firmware {=str}: transforms self-check, {=usize} golden cases",
        env!("CARGO_PKG_VERSION"),
        golden::CASES.len()
    );
    let mut failed = 0usize;
    for case in golden::CASES {
        let mut out32 = [0.0f32; MAX_CELLS];
        match run::<f32>(case, &mut out32) {
            Ok(len) => {
                let mut bits = [0u32; MAX_CELLS];
                for (b, v) in bits.iter_mut().zip(&out32[..len]) {
                    *b = v.to_bits();
                }
                defmt::println!("case {=str} f32 {=[?]}", case.name, &bits[..len]);
            }
            Err(e) => {
                defmt::error!("case {=str} f32 failed: {}", case.name, e);
                failed += 1;
            }
        }
        let mut out64 = [0.0f64; MAX_CELLS];
        match run::<f64>(case, &mut out64) {
            Ok(len) => {
                let mut bits = [0u64; MAX_CELLS];
                for (b, v) in bits.iter_mut().zip(&out64[..len]) {
                    *b = v.to_bits();
                }
                defmt::println!("case {=str} f64 {=[?]}", case.name, &bits[..len]);
            }
            Err(e) => {
                defmt::error!("case {=str} f64 failed: {}", case.name, e);
                failed += 1;
            }
        }
    }
    // The int8 dot product: SMLAD against its portable reference, on
    // seeded vectors (the extremes first) of every length the kernels use.
    let (mut dots, mut differ) = (0u32, 0u32);
    let mut seed = 0x2545_F491u32;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 17;
        seed ^= seed << 5;
        seed
    };
    let mut w = [0u8; 512];
    let mut x = [0i16; 512];
    let mut packed = [0u32; 256];
    for n in [4usize, 8, 12, 64, 128, 256, 512] {
        for round in 0..20 {
            for (a, b) in w[..n].iter_mut().zip(&mut x[..n]) {
                (*a, *b) = if round == 0 {
                    (0x80, -255)
                } else if round == 1 {
                    (0x7F, 255)
                } else {
                    (next() as u8, (next() % 511) as i16 - 255)
                };
            }
            magloc_shared::nn::dsp::pack(&x[..n], &mut packed);
            let p = &packed[..n / 2];
            dots += 1;
            if magloc_shared::nn::dsp::dot_smlad(&w[..n], p)
                != magloc_shared::nn::dsp::dot_portable(&w[..n], p)
            {
                differ += 1;
            }
        }
    }
    defmt::println!(
        "dsp: {=u32} dot products, SMLAD and the portable reference differ in {=u32}",
        dots,
        differ
    );
    if differ > 0 {
        failed += 1;
    }
    defmt::println!(
        "done: {=usize} cases, {=usize} failed",
        golden::CASES.len(),
        failed
    );
    semihosting::process::exit(if failed == 0 { 0 } else { 1 })
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    semihosting::process::exit(101)
}

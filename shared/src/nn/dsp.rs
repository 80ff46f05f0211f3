//! The int8 dot product at the heart of every dense layer and GRU gate, in
//! two forms that give the same bits: [`dot_portable`], plain Rust, and on
//! the Cortex-M4F (feature `dsp`, target `arm`) `SXTB16` + `SMLAD`: two
//! 16-bit multiply-adds an instruction. This is the one module of
//! magloc-shared where unsafe code (the inline assembly) is allowed
//! (`tests/tests/architecture.rs` checks it).
//!
//! The centred codes are packed two to a word, in the order `SXTB16`
//! splits a word of four weights: for weights `w0 w1 w2 w3`, `SXTB16 w`
//! gives the halves `(w0, w2)` and `SXTB16 w, ROR #8` gives `(w1, w3)`, so
//! the codes are packed as `(x0, x2)` then `(x1, x3)` ([`pack`]).

/// Packs `x` (a multiple of 4 codes) for [`dot`]: each group of four
/// `x0 x1 x2 x3` becomes the words `x0 | x2 << 16` and `x1 | x3 << 16`.
///
/// # Panics
/// If `x.len()` is not a multiple of 4 or `out` is shorter than `x.len() / 2`.
pub fn pack(x: &[i16], out: &mut [u32]) {
    assert!(x.len() % 4 == 0 && out.len() >= x.len() / 2);
    for (g, p) in x.chunks_exact(4).zip(out.chunks_exact_mut(2)) {
        p[0] = (g[0] as u16 as u32) | ((g[2] as u16 as u32) << 16);
        p[1] = (g[1] as u16 as u32) | ((g[3] as u16 as u32) << 16);
    }
}

/// The signed halves of a packed word.
fn halves(p: u32) -> (i32, i32) {
    (p as u16 as i16 as i32, (p >> 16) as u16 as i16 as i32)
}

/// `sum w x` over int8 weights (bytes, a multiple of 4) and codes packed by
/// [`pack`], in plain Rust: the reference [`dot`] equals bit for bit.
pub fn dot_portable(w: &[u8], packed: &[u32]) -> i32 {
    let mut acc = 0i32;
    for (a, p) in w.chunks_exact(4).zip(packed.chunks_exact(2)) {
        let (x0, x2) = halves(p[0]);
        let (x1, x3) = halves(p[1]);
        acc = acc
            .wrapping_add((a[0] as i8 as i32) * x0 + (a[2] as i8 as i32) * x2)
            .wrapping_add((a[1] as i8 as i32) * x1 + (a[3] as i8 as i32) * x3);
    }
    acc
}

/// [`dot_portable`], with `SMLAD` on the Cortex-M4F (feature `dsp`): the
/// same sum (both wrap modulo 2^32, which the callers' bounded operands
/// never reach).
#[inline]
pub fn dot(w: &[u8], packed: &[u32]) -> i32 {
    #[cfg(all(feature = "dsp", target_arch = "arm"))]
    {
        dot_smlad(w, packed)
    }
    #[cfg(not(all(feature = "dsp", target_arch = "arm")))]
    {
        dot_portable(w, packed)
    }
}

/// [`dot`] on the Cortex-M4F.
#[cfg(all(feature = "dsp", target_arch = "arm"))]
#[allow(unsafe_code)]
#[inline]
pub fn dot_smlad(w: &[u8], packed: &[u32]) -> i32 {
    let mut acc = 0i32;
    for (a, p) in w.chunks_exact(4).zip(packed.chunks_exact(2)) {
        let word = u32::from_le_bytes([a[0], a[1], a[2], a[3]]);
        // SAFETY: register-only arithmetic (ARMv7E-M DSP instructions, which
        // the Cortex-M4F has): no memory, no stack, no flags read.
        unsafe {
            core::arch::asm!(
                "sxtb16 {even}, {w}",
                "sxtb16 {odd}, {w}, ror #8",
                "smlad {acc}, {even}, {x02}, {acc}",
                "smlad {acc}, {odd}, {x13}, {acc}",
                w = in(reg) word,
                x02 = in(reg) p[0],
                x13 = in(reg) p[1],
                even = out(reg) _,
                odd = out(reg) _,
                acc = inout(reg) acc,
                options(pure, nomem, nostack),
            );
        }
    }
    acc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The packed order gives the plain sum, at the operands' extremes too.
    #[test]
    fn the_packed_dot_is_the_plain_sum() {
        let mut s = 0x1234_5678_9abc_def0u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for n in [4usize, 8, 64, 512] {
            for round in 0..50 {
                let w: std::vec::Vec<u8> = (0..n)
                    .map(|_| if round == 0 { 0x80 } else { next() as u8 })
                    .collect();
                let x: std::vec::Vec<i16> = (0..n)
                    .map(|_| {
                        if round == 0 {
                            255
                        } else {
                            (next() % 511) as i16 - 255
                        }
                    })
                    .collect();
                let mut p = std::vec![0u32; n / 2];
                pack(&x, &mut p);
                let plain: i32 = w
                    .iter()
                    .zip(&x)
                    .map(|(a, b)| (*a as i8 as i32) * (*b as i32))
                    .sum();
                assert_eq!(dot_portable(&w, &p), plain, "n {n} round {round}");
                assert_eq!(dot(&w, &p), plain);
            }
        }
    }
}

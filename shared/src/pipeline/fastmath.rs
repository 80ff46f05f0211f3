//! `f32` arithmetic only, for the particle filter's inner loop: `libm`'s
//! `expf`, `logf`, `sinf` and `cosf` work in `f64`, which a Cortex-M4F
//! emulates in software. A leaf: builds on nothing.

/// `e^x` for the weights, in `f32` arithmetic only (`libm::expf` works in
/// `f64`, which a Cortex-M4F emulates): `2^n e^y` with `n` the nearest
/// integer to `x log2 e` (the exponent's bits) and `e^y`, `|y| <= ln 2 / 2`,
/// by its Taylor series to degree 6; relative error under 1e-6 on
/// `[-30, 30]`, where `x` is clamped.
pub fn exp(x: f32) -> f32 {
    let t = x.clamp(-30.0, 30.0) * core::f32::consts::LOG2_E;
    let n = libm::roundf(t);
    let y = (t - n) * core::f32::consts::LN_2;
    let p = 1.0
        + y * (1.0
            + y / 2.0 * (1.0 + y / 3.0 * (1.0 + y / 4.0 * (1.0 + y / 5.0 * (1.0 + y / 6.0)))));
    let bits = ((n as i32 + 127) as u32) << 23;
    p * f32::from_bits(bits)
}

/// `ln x` for `x > 0`, in `f32` arithmetic only: the exponent's bits and a
/// series in `(m - 1) / (m + 1)` for the mantissa `m` in `[1, 2)`; absolute
/// error under 1e-6. Not positive or not finite: `-100` (a weight of 0).
pub fn ln(x: f32) -> f32 {
    if !(x > 0.0 && x.is_finite()) {
        return -100.0;
    }
    let bits = x.to_bits();
    let e = ((bits >> 23) & 0xff) as i32 - 127;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let series = 2.0 * s * (1.0 + s2 * (1.0 / 3.0 + s2 * (0.2 + s2 * (1.0 / 7.0 + s2 / 9.0))));
    series + e as f32 * core::f32::consts::LN_2
}

/// `sin d` and `cos d` for a heading offset, by their Taylor series (degree
/// 9 and 10): error under 1e-5 for `|d| <= pi / 2`, where offsets are kept.
pub fn sin_cos_small(d: f32) -> (f32, f32) {
    let d2 = d * d;
    let s = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0 * (1.0 - d2 / 72.0))));
    let c = 1.0
        - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0 * (1.0 - d2 / 56.0 * (1.0 - d2 / 90.0))));
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_f32_functions_match_libm() {
        let mut x = -30.0f32;
        while x <= 30.0 {
            let (a, b) = (exp(x), libm::expf(x));
            assert!(((a - b) / b).abs() < 2e-5, "exp({x}) = {a}, libm {b}");
            x += 0.137;
        }
        for x in [1e-20f32, 1e-3, 0.5, 0.999, 1.0, 1.5, 2.0, 3.7, 1e3, 1e20] {
            let (a, b) = (ln(x), libm::logf(x));
            assert!(
                (a - b).abs() < 2e-5 * b.abs().max(1.0),
                "ln({x}) = {a}, libm {b}"
            );
        }
        assert_eq!(ln(0.0), -100.0);
        assert_eq!(ln(f32::NAN), -100.0);
        let mut d = -core::f32::consts::FRAC_PI_2;
        while d <= core::f32::consts::FRAC_PI_2 {
            let (s, c) = sin_cos_small(d);
            assert!(
                (s - libm::sinf(d)).abs() < 2e-5 && (c - libm::cosf(d)).abs() < 2e-5,
                "{d}"
            );
            d += 0.01;
        }
    }
}

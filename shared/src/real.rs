//! The float types the transforms run on.

use core::ops::{Add, Div, Mul, Neg, Sub};

/// A float the transforms can run on: `f32` (the board's FPU type) or `f64`.
///
/// Only correctly rounded IEEE-754 operations are used (`+ - * /`, `sqrt` from
/// libm, comparisons), so one type gives bit-identical results on x86-64 and
/// on `thumbv7em-none-eabihf`. Transcendental functions are deliberately
/// absent: the Gramian fields are computed from `sqrt` alone.
pub trait Real:
    Copy
    + PartialOrd
    + Default
    + core::fmt::Debug
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// 2.
    const TWO: Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Correctly rounded square root (libm).
    fn sqrt(self) -> Self;
    /// Conversion from `f64`, rounding to nearest.
    fn from_f64(v: f64) -> Self;
    /// Widening conversion to `f64` (exact).
    fn to_f64(self) -> f64;
    /// Conversion from a count (exact below 2^24 for `f32`).
    fn from_usize(v: usize) -> Self;
    /// True unless NaN or infinite.
    fn is_finite(self) -> bool;
    /// The larger of two values (NaN-free inputs assumed; the first on ties).
    #[inline]
    fn max_of(self, other: Self) -> Self {
        if other > self {
            other
        } else {
            self
        }
    }
    /// The smaller of two values (NaN-free inputs assumed; the first on ties).
    #[inline]
    fn min_of(self, other: Self) -> Self {
        if other < self {
            other
        } else {
            self
        }
    }
}

impl Real for f32 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const TWO: Self = 2.0;
    #[inline]
    fn abs(self) -> Self {
        libm::fabsf(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        libm::sqrtf(self)
    }
    #[inline]
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self as f64
    }
    #[inline]
    fn from_usize(v: usize) -> Self {
        v as f32
    }
    #[inline]
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    const TWO: Self = 2.0;
    #[inline]
    fn abs(self) -> Self {
        libm::fabs(self)
    }
    #[inline]
    fn sqrt(self) -> Self {
        libm::sqrt(self)
    }
    #[inline]
    fn from_f64(v: f64) -> Self {
        v
    }
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
    #[inline]
    fn from_usize(v: usize) -> Self {
        v as f64
    }
    #[inline]
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

/// Checks that every value is finite, naming the first that is not.
///
/// # Errors
/// [`crate::Error::NonFinite`] with the index of the first NaN or infinity.
pub fn check_finite<F: Real>(series: &[F]) -> Result<(), crate::Error> {
    match series.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(crate::Error::NonFinite(i)),
        None => Ok(()),
    }
}

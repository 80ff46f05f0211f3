//! Gramian Angular Summation and Difference Fields, with the semantics of
//! pyts' `GramianAngularField(image_size=S, sample_range=(-1, 1))`: PAA to `S`
//! points (disjoint segments), min-max scaling of the window to `[-1, 1]`,
//! `cos(phi_i) = x_i`, `sin(phi_i) = sqrt(1 - x_i^2)`, then
//! `GASF_ij = cos(phi_i + phi_j)` and `GADF_ij = sin(phi_i - phi_j)`.
//!
//! No `acos`, `cos` or `sin` is evaluated: the angle sums follow from the
//! products of `x` and `sqrt(1 - x^2)`, as pyts computes them. `1 - x^2` is
//! formed as `(1 - x)(1 + x) = 4 (hi - v)(v - lo) / (hi - lo)^2`, which has a
//! small relative error even in `f32` where `x` is close to +-1 (the naive
//! form loses half the digits there).

use crate::transforms::paa::{self, Segmentation};
use crate::{Error, Real, MAX_IMAGE_SIZE};

/// Summation or difference field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum GafKind {
    /// `cos(phi_i + phi_j)`.
    Summation,
    /// `sin(phi_i - phi_j)`.
    Difference,
}

/// Below this range (in `f64`), scikit-learn's `MinMaxScaler`, which pyts
/// uses, treats a window as constant: `10 * f64::EPSILON`.
const CONSTANT_RANGE: f64 = 10.0 * f64::EPSILON;

/// `cos(phi)` and `sin(phi)` of each PAA point, written into `cos[..size]`
/// and `sin[..size]`.
///
/// A constant window scales to -1 everywhere (as scikit-learn's scaler maps
/// it), so `cos = -1`, `sin = 0`.
///
/// # Errors
/// Size errors of [`paa::paa`], [`Error::NonFinite`].
pub fn polar<F: Real>(
    series: &[F],
    size: usize,
    cos: &mut [F],
    sin: &mut [F],
) -> Result<(), Error> {
    crate::real::check_finite(series)?;
    if cos.len() < size || sin.len() < size {
        return Err(Error::BufferTooSmall {
            needed: size,
            got: cos.len().min(sin.len()),
        });
    }
    // Min-max scaling is shift-invariant: work on deviations from the first
    // sample, where f32 keeps the window's variation.
    let mut reduced = [F::ZERO; MAX_IMAGE_SIZE];
    paa::paa_deviations(series, size, Segmentation::Disjoint, &mut reduced)?;
    polar_of_reduced(&reduced[..size], cos, sin);
    Ok(())
}

/// `cos(phi)` and `sin(phi)` of points already reduced by PAA (any common
/// shift of them, such as [`crate::transforms::paa::paa_deviations`], gives the same
/// result: min-max scaling removes it). `cos` and `sin` hold at least
/// `reduced.len()` values; `reduced` is not empty.
pub fn polar_of_reduced<F: Real>(reduced: &[F], cos: &mut [F], sin: &mut [F]) {
    let size = reduced.len();
    if size == 0 {
        return;
    }
    let (mut lo, mut hi) = (reduced[0], reduced[0]);
    for &v in reduced {
        lo = lo.min_of(v);
        hi = hi.max_of(v);
    }
    let range = hi - lo;
    if range.to_f64() < CONSTANT_RANGE {
        cos[..size].fill(-F::ONE);
        sin[..size].fill(F::ZERO);
        return;
    }
    for (k, &v) in reduced.iter().enumerate() {
        let below = v - lo; // (1 + x) * range / 2, exact when close
        let above = hi - v; // (1 - x) * range / 2
        cos[k] = (below - above) / range;
        sin[k] = F::TWO * (above * below).sqrt() / range;
    }
}

/// The Gramian Angular Field of `series` at side `size`, row-major into
/// `out[..size * size]`.
///
/// # Errors
/// As [`polar`], and [`Error::BufferTooSmall`] when `out` holds fewer than
/// `size^2` values.
pub fn gramian_angular_field<F: Real>(
    series: &[F],
    size: usize,
    kind: GafKind,
    out: &mut [F],
) -> Result<(), Error> {
    let mut cos = [F::ZERO; MAX_IMAGE_SIZE];
    let mut sin = [F::ZERO; MAX_IMAGE_SIZE];
    polar(series, size, &mut cos, &mut sin)?;
    field_of_polar(&cos[..size], &sin[..size], kind, out)
}

/// The field of precomputed `cos(phi)`, `sin(phi)` (equal lengths `S`),
/// row-major into `out[..S * S]`.
///
/// # Errors
/// [`Error::BufferTooSmall`] when `out` holds fewer than `S^2` values.
pub fn field_of_polar<F: Real>(
    cos: &[F],
    sin: &[F],
    kind: GafKind,
    out: &mut [F],
) -> Result<(), Error> {
    let size = cos.len().min(sin.len());
    if out.len() < size * size {
        return Err(Error::BufferTooSmall {
            needed: size * size,
            got: out.len(),
        });
    }
    for i in 0..size {
        let row = &mut out[i * size..(i + 1) * size];
        for (j, o) in row.iter_mut().enumerate() {
            *o = match kind {
                GafKind::Summation => cos[i] * cos[j] - sin[i] * sin[j],
                GafKind::Difference => sin[i] * cos[j] - cos[i] * sin[j],
            };
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extremes_scale_to_plus_minus_one_exactly() {
        let x = [3.0f32, 7.0, 5.0];
        let (mut c, mut s) = ([0.0f32; 3], [0.0f32; 3]);
        polar(&x, 3, &mut c, &mut s).unwrap();
        assert_eq!(c, [-1.0, 1.0, 0.0]);
        assert_eq!(s, [0.0, 0.0, 1.0]);
    }

    #[test]
    fn constant_window_is_minus_one() {
        let x = [40.0f64; 12];
        let mut out = [0.0; 16];
        gramian_angular_field(&x, 4, GafKind::Summation, &mut out).unwrap();
        assert!(out.iter().all(|&v| v == 1.0));
        gramian_angular_field(&x, 4, GafKind::Difference, &mut out).unwrap();
        assert!(out.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn gadf_is_antisymmetric_and_gasf_symmetric() {
        let x: [f64; 30] = core::array::from_fn(|i| ((i * 7) % 11) as f64 * 0.3);
        let mut s = [0.0; 100];
        let mut d = [0.0; 100];
        gramian_angular_field(&x, 10, GafKind::Summation, &mut s).unwrap();
        gramian_angular_field(&x, 10, GafKind::Difference, &mut d).unwrap();
        for i in 0..10 {
            for j in 0..10 {
                assert_eq!(s[i * 10 + j], s[j * 10 + i]);
                assert_eq!(d[i * 10 + j], -d[j * 10 + i]);
            }
        }
    }
}

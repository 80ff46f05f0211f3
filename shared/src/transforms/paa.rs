//! Piecewise Aggregate Approximation: the mean of each of `S` segments.
//!
//! Segment bounds follow `pyts.utils.segmentation` to the bit: for disjoint
//! segments they are `numpy.linspace(0, n, S + 1).astype(int64)`, i.e.
//! `trunc(j * (n / S))` computed in `f64`, the last bound forced to `n`;
//! overlapping segments (the default of pyts' `PiecewiseAggregateApproximation`
//! class) all have the width `ceil(n / S)` and are shifted left by
//! `linspace(0, S * width - n, S)`. The same bounds are used by
//! [`crate::transforms::mtf`] to aggregate the Markov field.

use crate::{Error, Real};

/// How the `S` segments cover the series.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[derive(serde::Serialize, serde::Deserialize)]
pub enum Segmentation {
    /// Adjacent segments of width `floor(n/S)` or `ceil(n/S)` (pyts'
    /// `overlapping=False`, what `GramianAngularField` and
    /// `MarkovTransitionField` use).
    #[default]
    Disjoint,
    /// Segments of equal width `ceil(n/S)` that may overlap (pyts'
    /// `overlapping=True`, the default of `PiecewiseAggregateApproximation`).
    Overlapping,
}

/// `trunc(j * (stop / div))` in `f64`, numpy's `linspace(0, stop, div + 1)[j]`
/// cast to an integer; `j == div` gives `stop` exactly, as numpy forces it.
#[inline]
fn linspace_trunc(stop: usize, div: usize, j: usize) -> usize {
    if j >= div {
        return stop;
    }
    let step = stop as f64 / div as f64;
    // Truncation toward zero of a non-negative value, as `astype(int64)`.
    (j as f64 * step) as usize
}

/// The half-open bounds `[start, end)` of segment `j` of `s` over `n` points.
///
/// Callers guarantee `1 <= s <= n` and `j < s` (checked by [`paa`]); out of
/// that range the result is clamped, never a panic.
#[inline]
pub fn segment(n: usize, s: usize, j: usize, mode: Segmentation) -> (usize, usize) {
    if s == 0 || n == 0 {
        return (0, 0);
    }
    match mode {
        Segmentation::Disjoint => (linspace_trunc(n, s, j), linspace_trunc(n, s, j + 1)),
        Segmentation::Overlapping => {
            let width = n.div_ceil(s);
            let n_overlapping = s * width - n;
            let shift = if s == 1 {
                0
            } else {
                linspace_trunc(n_overlapping, s - 1, j)
            };
            let start = (j * width).saturating_sub(shift);
            (start.min(n), ((j + 1) * width).saturating_sub(shift).min(n))
        }
    }
}

/// Writes the `size` segment means of `series` into `out[..size]`.
///
/// The means are accumulated as deviations from the first sample and shifted
/// back at the end: a magnetometer window sits at 20-60 uT and varies by far
/// less, and summing the raw values in `f32` would lose the variation (the
/// golden tests measured 7e-5 errors that way).
///
/// # Errors
/// [`Error::BadImageSize`] for `size == 0` or above [`crate::MAX_IMAGE_SIZE`],
/// [`Error::SeriesTooShort`] when `series.len() < size`,
/// [`Error::BufferTooSmall`] when `out.len() < size`.
pub fn paa<F: Real>(
    series: &[F],
    size: usize,
    mode: Segmentation,
    out: &mut [F],
) -> Result<(), Error> {
    let pivot = paa_deviations(series, size, mode, out)?;
    for o in &mut out[..size] {
        *o = pivot + *o;
    }
    Ok(())
}

/// The segment means of `series` as deviations from its first sample, which
/// is returned (the pivot): `mean_j = pivot + out[j]`.
///
/// The transforms work on these deviations, where `f32` keeps its full
/// precision; only the scale-dependent distances (canberra, braycurtis) look
/// at the pivot again.
///
/// # Errors
/// As [`paa`].
pub fn paa_deviations<F: Real>(
    series: &[F],
    size: usize,
    mode: Segmentation,
    out: &mut [F],
) -> Result<F, Error> {
    check_size(series.len(), size)?;
    if out.len() < size {
        return Err(Error::BufferTooSmall {
            needed: size,
            got: out.len(),
        });
    }
    let n = series.len();
    let pivot = series[0];
    for (j, o) in out[..size].iter_mut().enumerate() {
        let (a, b) = segment(n, size, j, mode);
        let mut sum = F::ZERO;
        for &v in &series[a..b] {
            sum = sum + (v - pivot);
        }
        *o = sum / F::from_usize(b - a);
    }
    Ok(pivot)
}

/// Checks `1 <= size <= MAX_IMAGE_SIZE` and `size <= n`.
pub(crate) fn check_size(n: usize, size: usize) -> Result<(), Error> {
    if size == 0 || size > crate::MAX_IMAGE_SIZE {
        return Err(Error::BadImageSize(size));
    }
    if n < size {
        return Err(Error::SeriesTooShort {
            needed: size,
            got: n,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disjoint_bounds_cover_the_series_once() {
        for n in 1..200 {
            for s in 1..=n.min(64) {
                let mut prev_end = 0;
                for j in 0..s {
                    let (a, b) = segment(n, s, j, Segmentation::Disjoint);
                    assert_eq!(a, prev_end, "n={n} s={s} j={j}");
                    assert!(b > a, "empty segment n={n} s={s} j={j}");
                    prev_end = b;
                }
                assert_eq!(prev_end, n);
            }
        }
    }

    #[test]
    fn overlapping_segments_have_equal_width_and_span_the_series() {
        for n in 2usize..120 {
            for s in 1..=n.min(64) {
                let w = n.div_ceil(s);
                assert_eq!(segment(n, s, 0, Segmentation::Overlapping).0, 0);
                assert_eq!(segment(n, s, s - 1, Segmentation::Overlapping).1, n);
                for j in 0..s {
                    let (a, b) = segment(n, s, j, Segmentation::Overlapping);
                    assert_eq!(b - a, w, "n={n} s={s} j={j}");
                }
            }
        }
    }

    #[test]
    fn paa_refuses_bad_sizes() {
        let x = [1.0f64, 2.0, 3.0];
        let mut out = [0.0; 4];
        assert_eq!(
            paa(&x, 4, Segmentation::Disjoint, &mut out),
            Err(Error::SeriesTooShort { needed: 4, got: 3 })
        );
        assert_eq!(
            paa(&x, 0, Segmentation::Disjoint, &mut out),
            Err(Error::BadImageSize(0))
        );
        assert_eq!(
            paa(&x, 3, Segmentation::Disjoint, &mut out[..2]),
            Err(Error::BufferTooSmall { needed: 3, got: 2 })
        );
    }

    #[test]
    fn paa_of_equal_segments_is_their_mean() {
        let x = [1.0f64, 3.0, 5.0, 7.0, 9.0, 11.0];
        let mut out = [0.0; 3];
        paa(&x, 3, Segmentation::Disjoint, &mut out).unwrap();
        assert_eq!(out, [2.0, 6.0, 10.0]);
    }
}

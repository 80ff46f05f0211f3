//! Recurrence Plots, as the paper defines them (its Eq. 1 generalised to any
//! distance): after PAA to `S` points, `d_ij = dist(v_i, v_j)` and
//! `RP_ij = 1 - d_ij / max(d)`, all ones when `max(d) = 0`.
//!
//! Points may be scalars or time-delay vectors
//! `(v_i, v_{i+tau}, .., v_{i+(m-1)tau})`, with pyts' `dimension` (`m`) and
//! `time_delay` (`tau`); the image side is then `S - (m - 1) tau`.

use crate::transforms::paa::{self, Segmentation};
use crate::{Error, Metric, Real, MAX_DIMENSION, MAX_IMAGE_SIZE};

/// Parameters of a recurrence plot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[derive(serde::Serialize, serde::Deserialize)]
pub struct RpParams {
    /// The distance between points.
    pub metric: Metric,
    /// Coordinates per time-delay vector (1: scalar points).
    pub dimension: usize,
    /// Delay, in PAA points, between the coordinates of one vector.
    pub time_delay: usize,
}

impl Default for RpParams {
    fn default() -> Self {
        RpParams {
            metric: Metric::Canberra,
            dimension: 1,
            time_delay: 1,
        }
    }
}

impl RpParams {
    /// The side of the plot of a series reduced to `size` points.
    ///
    /// # Errors
    /// [`Error::BadEmbedding`] when the embedding leaves no trajectory.
    pub fn side(&self, size: usize) -> Result<usize, Error> {
        let bad = Error::BadEmbedding {
            dimension: self.dimension,
            time_delay: self.time_delay,
        };
        if self.dimension == 0 || self.time_delay == 0 || self.dimension > MAX_DIMENSION {
            return Err(bad);
        }
        let span = (self.dimension - 1)
            .checked_mul(self.time_delay)
            .ok_or(bad)?;
        if span >= size {
            return Err(bad);
        }
        Ok(size - span)
    }
}

/// The recurrence plot of `series` reduced by PAA to `size` points, written
/// row-major into `out[..side * side]`; returns `side`.
///
/// # Errors
/// Size errors of [`paa::paa`], [`Error::BadEmbedding`],
/// [`Error::NonFinite`] for a NaN or infinite input, and
/// [`Error::BufferTooSmall`] when `out` holds fewer than `side^2` values.
pub fn recurrence_plot<F: Real>(
    series: &[F],
    size: usize,
    params: &RpParams,
    out: &mut [F],
) -> Result<usize, Error> {
    crate::real::check_finite(series)?;
    params.side(size)?;
    let mut reduced = [F::ZERO; MAX_IMAGE_SIZE];
    let pivot = paa::paa_deviations(series, size, Segmentation::Disjoint, &mut reduced)?;
    plot(&reduced[..size], pivot, params, out)
}

/// The recurrence plot of points that are already reduced (no PAA).
///
/// # Errors
/// As [`recurrence_plot`].
pub fn recurrence_plot_of_points<F: Real>(
    points: &[F],
    params: &RpParams,
    out: &mut [F],
) -> Result<usize, Error> {
    crate::real::check_finite(points)?;
    plot(points, F::ZERO, params, out)
}

/// The plot of the points `pivot + deviations[..]`, as
/// [`crate::transforms::paa::paa_deviations`] gives them; returns the side.
///
/// # Errors
/// [`Error::BadEmbedding`], [`Error::BufferTooSmall`].
pub fn plot<F: Real>(
    deviations: &[F],
    pivot: F,
    params: &RpParams,
    out: &mut [F],
) -> Result<usize, Error> {
    let points = deviations;
    let side = params.side(points.len())?;
    let cells = side * side;
    if out.len() < cells {
        return Err(Error::BufferTooSmall {
            needed: cells,
            got: out.len(),
        });
    }
    let out = &mut out[..cells];
    let mut max = F::ZERO;
    for i in 0..side {
        out[i * side + i] = F::ZERO;
        for j in (i + 1)..side {
            let d = params.metric.between_shifted(
                points,
                pivot,
                i,
                j,
                params.dimension,
                params.time_delay,
            );
            out[i * side + j] = d;
            out[j * side + i] = d;
            max = max.max_of(d);
        }
    }
    if max > F::ZERO {
        for v in out.iter_mut() {
            *v = F::ONE - *v / max;
        }
    } else {
        out.fill(F::ONE);
    }
    Ok(side)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_series_gives_all_ones() {
        let x = [4.2f64; 40];
        let mut out = [0.0; 64];
        for m in Metric::ALL {
            let p = RpParams {
                metric: m,
                ..Default::default()
            };
            assert_eq!(recurrence_plot(&x, 8, &p, &mut out), Ok(8));
            assert!(out.iter().all(|&v| v == 1.0), "{m:?}");
        }
    }

    #[test]
    fn diagonal_is_one_and_farthest_pair_is_zero() {
        let x = [0.0f64, 1.0, 3.0, 2.0];
        let mut out = [0.0; 16];
        let p = RpParams {
            metric: Metric::Euclidean,
            ..Default::default()
        };
        recurrence_plot(&x, 4, &p, &mut out).unwrap();
        for i in 0..4 {
            assert_eq!(out[i * 5], 1.0);
        }
        assert_eq!(out[2], 0.0); // |0 - 3| is the largest distance
        assert_eq!(out[1], 1.0 - 1.0 / 3.0);
    }

    #[test]
    fn embedding_shrinks_the_side_and_is_checked() {
        let x: [f64; 20] = core::array::from_fn(|i| i as f64);
        let mut out = [0.0; 400];
        let p = RpParams {
            metric: Metric::Euclidean,
            dimension: 3,
            time_delay: 2,
        };
        assert_eq!(recurrence_plot(&x, 10, &p, &mut out), Ok(6));
        let p = RpParams {
            metric: Metric::Euclidean,
            dimension: 6,
            time_delay: 2,
        };
        assert!(matches!(
            recurrence_plot(&x, 10, &p, &mut out),
            Err(Error::BadEmbedding { .. })
        ));
    }

    #[test]
    fn nan_is_refused_with_its_index() {
        let mut x = [1.0f64; 10];
        x[7] = f64::NAN;
        let mut out = [0.0; 25];
        assert_eq!(
            recurrence_plot(&x, 5, &RpParams::default(), &mut out),
            Err(Error::NonFinite(7))
        );
    }
}

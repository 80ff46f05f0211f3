//! Distances between points (scalars or time-delay vectors), as scipy's
//! `scipy.spatial.distance` defines them.

use crate::{Error, Real};

/// A distance for recurrence plots. The paper found `canberra` best of the
/// twelve scipy metrics it tried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    /// `sqrt(sum (u_i - v_i)^2)`.
    Euclidean,
    /// `sum (u_i - v_i)^2`.
    SqEuclidean,
    /// `sum |u_i - v_i| / (|u_i| + |v_i|)`, a term with a zero denominator
    /// counting 0 (scipy's definition).
    #[default]
    Canberra,
    /// `sum |u_i - v_i| / sum |u_i + v_i|`; where the denominator is 0 (both
    /// points at the origin, so identical) the distance is 0, where scipy
    /// would return NaN.
    BrayCurtis,
    /// `max |u_i - v_i|`.
    Chebyshev,
    /// `sum |u_i - v_i|` (Manhattan).
    Cityblock,
}

impl Metric {
    /// Every metric, in a fixed order.
    pub const ALL: [Metric; 6] = [
        Metric::Euclidean,
        Metric::SqEuclidean,
        Metric::Canberra,
        Metric::BrayCurtis,
        Metric::Chebyshev,
        Metric::Cityblock,
    ];

    /// scipy's name of the metric.
    pub const fn name(self) -> &'static str {
        match self {
            Metric::Euclidean => "euclidean",
            Metric::SqEuclidean => "sqeuclidean",
            Metric::Canberra => "canberra",
            Metric::BrayCurtis => "braycurtis",
            Metric::Chebyshev => "chebyshev",
            Metric::Cityblock => "cityblock",
        }
    }

    /// Parses scipy's name of a metric (`"manhattan"` is accepted for cityblock).
    ///
    /// # Errors
    /// [`Error::UnknownName`] for any other name.
    pub fn from_name(name: &str) -> Result<Self, Error> {
        Ok(match name {
            "euclidean" => Metric::Euclidean,
            "sqeuclidean" => Metric::SqEuclidean,
            "canberra" => Metric::Canberra,
            "braycurtis" => Metric::BrayCurtis,
            "chebyshev" => Metric::Chebyshev,
            "cityblock" | "manhattan" => Metric::Cityblock,
            _ => return Err(Error::UnknownName),
        })
    }

    /// The distance between the time-delay vectors of `x` starting at `i` and
    /// at `j`: `(x[i], x[i + delay], ..)` with `dimension` coordinates.
    ///
    /// Indices are the caller's to keep in range; [`crate::transforms::rp`] does.
    #[inline]
    pub fn between<F: Real>(
        self,
        x: &[F],
        i: usize,
        j: usize,
        dimension: usize,
        delay: usize,
    ) -> F {
        self.between_shifted(x, F::ZERO, i, j, dimension, delay)
    }

    /// As [`Metric::between`] for the points `pivot + x[..]`, where `x` holds
    /// deviations from `pivot`: differences are taken between deviations (no
    /// precision lost to the level), and only canberra's and braycurtis'
    /// denominators, which depend on the level, add the pivot back.
    #[inline]
    pub fn between_shifted<F: Real>(
        self,
        x: &[F],
        pivot: F,
        i: usize,
        j: usize,
        dimension: usize,
        delay: usize,
    ) -> F {
        let coords = (0..dimension).map(|k| (x[i + k * delay], x[j + k * delay]));
        match self {
            Metric::Euclidean => {
                let mut s = F::ZERO;
                for (u, v) in coords {
                    let d = u - v;
                    s = s + d * d;
                }
                s.sqrt()
            }
            Metric::SqEuclidean => {
                let mut s = F::ZERO;
                for (u, v) in coords {
                    let d = u - v;
                    s = s + d * d;
                }
                s
            }
            Metric::Canberra => {
                let mut s = F::ZERO;
                for (u, v) in coords {
                    let den = (pivot + u).abs() + (pivot + v).abs();
                    if den > F::ZERO {
                        s = s + (u - v).abs() / den;
                    }
                }
                s
            }
            Metric::BrayCurtis => {
                let mut num = F::ZERO;
                let mut den = F::ZERO;
                for (u, v) in coords {
                    num = num + (u - v).abs();
                    den = den + (pivot + pivot + u + v).abs();
                }
                if den > F::ZERO {
                    num / den
                } else {
                    F::ZERO
                }
            }
            Metric::Chebyshev => {
                let mut m = F::ZERO;
                for (u, v) in coords {
                    m = m.max_of((u - v).abs());
                }
                m
            }
            Metric::Cityblock => {
                let mut s = F::ZERO;
                for (u, v) in coords {
                    s = s + (u - v).abs();
                }
                s
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for m in Metric::ALL {
            assert_eq!(Metric::from_name(m.name()), Ok(m));
        }
        assert_eq!(Metric::from_name("hamming"), Err(Error::UnknownName));
    }

    #[test]
    fn canberra_counts_zero_over_zero_as_zero() {
        let x = [0.0f64, 0.0, 1.0];
        assert_eq!(Metric::Canberra.between(&x, 0, 1, 1, 1), 0.0);
        assert_eq!(Metric::Canberra.between(&x, 0, 2, 1, 1), 1.0);
    }

    #[test]
    fn braycurtis_of_two_origins_is_zero() {
        let x = [0.0f64, 0.0];
        assert_eq!(Metric::BrayCurtis.between(&x, 0, 1, 1, 1), 0.0);
    }
}

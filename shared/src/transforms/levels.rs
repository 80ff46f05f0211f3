//! Level channels: the window's field levels after PAA, standardised with
//! the training set's mean and deviation (never per window).
//!
//! RP and GAF rescale every window on its own and so throw away the absolute
//! field level, which on real data carries most of the information; these
//! values give it back to the network.

use serde::{Deserialize, Serialize};

use crate::transforms::paa::{paa, Segmentation};
use crate::{Error, Projection, MAX_IMAGE_SIZE};

/// The projections of the level channels: `|m_h|`, `m_z`, `|m|`.
pub const PROJECTIONS: [Projection; 3] = [Projection::Xy, Projection::Z, Projection::Xyz];

/// Number of level projections.
pub const COUNT: usize = PROJECTIONS.len();

/// The `3 x size` level values of a window of world-frame readings (oldest
/// first), not standardised, into `out[..3 * size]`.
///
/// `series` is scratch of at least `window.len()` values.
///
/// # Errors
/// [`Error::BufferTooSmall`] for `out` or `series`; PAA's errors
/// (`size` 0 or longer than the window).
pub fn levels(
    window: &[[f32; 3]],
    size: usize,
    series: &mut [f32],
    out: &mut [f32],
) -> Result<(), Error> {
    if size > MAX_IMAGE_SIZE {
        return Err(Error::BadImageSize(size));
    }
    if out.len() < COUNT * size {
        return Err(Error::BufferTooSmall {
            needed: COUNT * size,
            got: out.len(),
        });
    }
    if series.len() < window.len() {
        return Err(Error::BufferTooSmall {
            needed: window.len(),
            got: series.len(),
        });
    }
    let series = &mut series[..window.len()];
    for (k, p) in PROJECTIONS.iter().enumerate() {
        for (v, m) in series.iter_mut().zip(window) {
            *v = p.apply(*m);
        }
        paa(
            series,
            size,
            Segmentation::Disjoint,
            &mut out[k * size..(k + 1) * size],
        )?;
    }
    Ok(())
}

/// Mean and standard deviation of each level projection over the training
/// set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct LevelNorm {
    /// Per projection of [`PROJECTIONS`].
    pub mean: [f32; COUNT],
    /// Per projection (positive).
    pub std: [f32; COUNT],
}

impl LevelNorm {
    /// Standardises `values` (`3 x size`, as [`levels`] writes them) in place.
    pub fn apply(&self, values: &mut [f32], size: usize) {
        if size == 0 {
            return;
        }
        for (i, v) in values.iter_mut().enumerate().take(COUNT * size) {
            let p = i / size;
            *v = (*v - self.mean[p]) / self.std[p];
        }
    }

    /// True when every value is finite and every deviation positive.
    pub fn is_valid(&self) -> bool {
        self.mean.iter().all(|m| m.is_finite())
            && self.std.iter().all(|s| s.is_finite() && *s > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_paa_of_the_projections() {
        let w: std::vec::Vec<[f32; 3]> = (0..8).map(|k| [3.0, 4.0, k as f32]).collect();
        let mut series = [0.0f32; 8];
        let mut out = [0.0f32; 6];
        levels(&w, 2, &mut series, &mut out).unwrap();
        assert_eq!(&out[..2], &[5.0, 5.0]); // |m_h|
        assert_eq!(&out[2..4], &[1.5, 5.5]); // m_z
        let n = LevelNorm {
            mean: [5.0, 1.5, 0.0],
            std: [1.0, 2.0, 1.0],
        };
        n.apply(&mut out, 2);
        assert_eq!(&out[..4], &[0.0, 0.0, 0.0, 2.0]);
        assert!(matches!(
            levels(&w, 2, &mut series, &mut out[..5]),
            Err(Error::BufferTooSmall { .. })
        ));
    }
}

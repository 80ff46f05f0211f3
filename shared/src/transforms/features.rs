//! The feature spec: which projections go through which transforms, stacked
//! into one `C x S x S` image per window.
//!
//! Channels are ordered transform-major: for each transform in
//! [`FeatureSpec::transforms`], one channel per projection in
//! [`FeatureSpec::projections`]. The paper's channel sets are
//! [`FeatureSpec::paper`].

use heapless::Vec;

use crate::transforms::gaf::{self, GafKind};
use crate::transforms::mtf;
use crate::transforms::paa::{self, Segmentation};
use crate::transforms::rp::{self, RpParams};
use crate::{Error, Metric, Projection, Real, MAX_IMAGE_SIZE};

/// A 1D-to-2D transform.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transform {
    /// Recurrence plot ([`crate::transforms::rp`]).
    Rp,
    /// Gramian angular summation field ([`crate::transforms::gaf`]).
    Gasf,
    /// Gramian angular difference field ([`crate::transforms::gaf`]).
    Gadf,
    /// Markov transition field ([`crate::transforms::mtf`]).
    Mtf,
}

impl Transform {
    /// Every transform, in the paper's order.
    pub const ALL: [Transform; 4] = [
        Transform::Rp,
        Transform::Gasf,
        Transform::Gadf,
        Transform::Mtf,
    ];

    /// The name used in configs and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Transform::Rp => "rp",
            Transform::Gasf => "gasf",
            Transform::Gadf => "gadf",
            Transform::Mtf => "mtf",
        }
    }

    /// Parses [`Transform::name`].
    ///
    /// # Errors
    /// [`Error::UnknownName`].
    pub fn from_name(name: &str) -> Result<Self, Error> {
        Transform::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or(Error::UnknownName)
    }
}

/// What turns a window of magnetic readings into a `C x S x S` image.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FeatureSpec {
    /// Window length in samples (7-10 s of the trace's sample rate).
    pub window_len: usize,
    /// Samples between the ends of consecutive windows.
    pub step: usize,
    /// Image side `S`.
    pub image_size: usize,
    /// Recurrence plot distance and time-delay embedding. With an embedding
    /// (`dimension > 1`) the series is reduced to `S + (dimension - 1) *
    /// time_delay` points, so that the plot, too, is `S x S`.
    pub rp: RpParams,
    /// MTF quantile bins `Q`.
    pub bins: usize,
    /// Projections of the field, 1 to 5.
    pub projections: Vec<Projection, 5>,
    /// Transforms, 1 to 4, each at most once.
    pub transforms: Vec<Transform, 4>,
}

impl FeatureSpec {
    /// The paper's channel sets, for `channels` in 1, 3, 9, 12: RP of `|m|`;
    /// RP of x, y, z; RP, GASF, GADF of x, y, z; and the same plus MTF.
    ///
    /// # Errors
    /// [`Error::BadChannelSet`] for another channel count; the checks of
    /// [`FeatureSpec::validate`].
    pub fn paper(
        channels: usize,
        window_len: usize,
        step: usize,
        image_size: usize,
    ) -> Result<Self, Error> {
        use Projection::*;
        use Transform::*;
        let (p, t): (&[Projection], &[Transform]) = match channels {
            1 => (&[Xyz], &[Rp]),
            3 => (&[X, Y, Z], &[Rp]),
            9 => (&[X, Y, Z], &[Rp, Gasf, Gadf]),
            12 => (&[X, Y, Z], &[Rp, Gasf, Gadf, Mtf]),
            _ => return Err(Error::BadChannelSet),
        };
        let spec = FeatureSpec {
            window_len,
            step,
            image_size,
            rp: RpParams {
                metric: Metric::Canberra,
                dimension: 1,
                time_delay: 1,
            },
            bins: 8,
            projections: Vec::from_slice(p).map_err(|_| Error::BadChannelSet)?,
            transforms: Vec::from_slice(t).map_err(|_| Error::BadChannelSet)?,
        };
        spec.validate()?;
        Ok(spec)
    }

    /// Number of channels `C`.
    pub fn channels(&self) -> usize {
        self.projections.len() * self.transforms.len()
    }

    /// Values in one stacked image, `C * S * S`.
    pub fn image_len(&self) -> usize {
        self.channels() * self.image_size * self.image_size
    }

    /// Points the series is reduced to before the recurrence plot.
    pub fn rp_points(&self) -> usize {
        self.image_size + (self.rp.dimension.saturating_sub(1)) * self.rp.time_delay
    }

    /// Scratch values [`FeatureSpec::compute`] needs: `2 * window_len`.
    pub fn scratch_len(&self) -> usize {
        2 * self.window_len
    }

    /// Checks every field against the others and against the compiled limits.
    ///
    /// # Errors
    /// [`Error::BadChannelSet`] (no projection or transform, or a transform
    /// twice), [`Error::BadImageSize`], [`Error::BadBins`] (when MTF is used),
    /// [`Error::BadEmbedding`], [`Error::SeriesTooShort`] (window shorter than
    /// the points it is reduced to).
    pub fn validate(&self) -> Result<(), Error> {
        if self.projections.is_empty() || self.transforms.is_empty() {
            return Err(Error::BadChannelSet);
        }
        for (i, t) in self.transforms.iter().enumerate() {
            if self.transforms[..i].contains(t) {
                return Err(Error::BadChannelSet);
            }
        }
        if self.image_size == 0 || self.image_size > MAX_IMAGE_SIZE {
            return Err(Error::BadImageSize(self.image_size));
        }
        if self.transforms.contains(&Transform::Rp) {
            let points = self.rp_points();
            if points > MAX_IMAGE_SIZE || self.rp.side(points)? != self.image_size {
                return Err(Error::BadEmbedding {
                    dimension: self.rp.dimension,
                    time_delay: self.rp.time_delay,
                });
            }
            if self.window_len < points {
                return Err(Error::SeriesTooShort {
                    needed: points,
                    got: self.window_len,
                });
            }
        }
        if self.transforms.contains(&Transform::Mtf) && !(2..=crate::MAX_BINS).contains(&self.bins)
        {
            return Err(Error::BadBins(self.bins));
        }
        if self.window_len < self.image_size {
            return Err(Error::SeriesTooShort {
                needed: self.image_size,
                got: self.window_len,
            });
        }
        Ok(())
    }

    /// Computes the stacked image of one window of field readings `mag`
    /// (`window_len` samples, oldest first) into `out[..image_len()]`.
    ///
    /// `scratch` holds at least [`FeatureSpec::scratch_len`] values.
    ///
    /// # Errors
    /// [`FeatureSpec::validate`]'s, [`Error::SeriesTooShort`] when `mag` is
    /// not `window_len` long, [`Error::BufferTooSmall`] for `out` or
    /// `scratch`, [`Error::NonFinite`] for a NaN or infinite reading (its
    /// sample index).
    pub fn compute<F: Real>(
        &self,
        mag: &[[F; 3]],
        scratch: &mut [F],
        out: &mut [F],
    ) -> Result<(), Error> {
        self.validate()?;
        self.check_buffers(mag, scratch)?;
        if out.len() < self.image_len() {
            return Err(Error::BufferTooSmall {
                needed: self.image_len(),
                got: out.len(),
            });
        }
        let s2 = self.image_size * self.image_size;
        let n_proj = self.projections.len();
        // Projection-major: each projection is formed, checked and reduced
        // once, and feeds every transform; channels stay transform-major.
        for pi in 0..n_proj {
            self.projection_into(pi, mag, scratch, out, pi * s2, n_proj * s2, None)?;
        }
        Ok(())
    }

    /// The channels of projection `pi` alone (one per transform, in order)
    /// into `out[..transforms.len() * S * S]`: what [`FeatureSpec::compute`]
    /// puts at channels `t * projections.len() + pi`. A board computes one
    /// projection at a time to keep one projection's floats in RAM, not the
    /// whole stack's.
    ///
    /// # Errors
    /// As [`FeatureSpec::compute`], and [`Error::BadChannelSet`] for a `pi`
    /// out of range.
    pub fn compute_projection<F: Real>(
        &self,
        pi: usize,
        mag: &[[F; 3]],
        scratch: &mut [F],
        out: &mut [F],
    ) -> Result<(), Error> {
        self.validate()?;
        if pi >= self.projections.len() {
            return Err(Error::BadChannelSet);
        }
        self.check_buffers(mag, scratch)?;
        let s2 = self.image_size * self.image_size;
        let needed = self.transforms.len() * s2;
        if out.len() < needed {
            return Err(Error::BufferTooSmall {
                needed,
                got: out.len(),
            });
        }
        self.projection_into(pi, mag, scratch, out, 0, s2, None)
    }

    /// One channel: transform `ti` of projection `pi` into `out[..S * S]`
    /// (channel `ti * projections.len() + pi` of [`FeatureSpec::compute`]).
    /// The board makes its images a channel at a time, so that it holds one
    /// plane of floats, not a projection's or the whole stack's.
    ///
    /// # Errors
    /// As [`FeatureSpec::compute_projection`], and [`Error::BadChannelSet`]
    /// for a `ti` out of range.
    pub fn compute_channel<F: Real>(
        &self,
        pi: usize,
        ti: usize,
        mag: &[[F; 3]],
        scratch: &mut [F],
        out: &mut [F],
    ) -> Result<(), Error> {
        self.validate()?;
        if pi >= self.projections.len() || ti >= self.transforms.len() {
            return Err(Error::BadChannelSet);
        }
        self.check_buffers(mag, scratch)?;
        let s2 = self.image_size * self.image_size;
        if out.len() < s2 {
            return Err(Error::BufferTooSmall {
                needed: s2,
                got: out.len(),
            });
        }
        self.projection_into(pi, mag, scratch, out, 0, 0, Some(ti))
    }

    fn check_buffers<F: Real>(&self, mag: &[[F; 3]], scratch: &[F]) -> Result<(), Error> {
        let n = self.window_len;
        if mag.len() != n {
            return Err(Error::SeriesTooShort {
                needed: n,
                got: mag.len(),
            });
        }
        if scratch.len() < self.scratch_len() {
            return Err(Error::BufferTooSmall {
                needed: self.scratch_len(),
                got: scratch.len(),
            });
        }
        Ok(())
    }

    /// Projection `pi`'s channels, transform `t` at `out[base + t * stride..]`;
    /// with `only`, that transform alone, at `out[base..]`.
    #[allow(clippy::too_many_arguments)]
    fn projection_into<F: Real>(
        &self,
        pi: usize,
        mag: &[[F; 3]],
        scratch: &mut [F],
        out: &mut [F],
        base: usize,
        stride: usize,
        only: Option<usize>,
    ) -> Result<(), Error> {
        let n = self.window_len;
        let s = self.image_size;
        let s2 = s * s;
        let p = self.projections[pi];
        let (series, sort_scratch) = scratch.split_at_mut(n);
        for (k, (v, m)) in series.iter_mut().zip(mag).enumerate() {
            *v = p.apply(*m);
            if !v.is_finite() {
                return Err(Error::NonFinite(k));
            }
        }
        let mut reduced = [F::ZERO; MAX_IMAGE_SIZE];
        let pivot = paa::paa_deviations(series, s, Segmentation::Disjoint, &mut reduced)?;
        let mut cos = [F::ZERO; MAX_IMAGE_SIZE];
        let mut sin = [F::ZERO; MAX_IMAGE_SIZE];
        if self
            .transforms
            .iter()
            .any(|t| matches!(t, Transform::Gasf | Transform::Gadf))
        {
            gaf::polar_of_reduced(&reduced[..s], &mut cos, &mut sin);
        }
        for (ti, &t) in self.transforms.iter().enumerate() {
            if only.is_some_and(|o| o != ti) {
                continue;
            }
            let at = if only.is_some() {
                base
            } else {
                base + ti * stride
            };
            let img = &mut out[at..at + s2];
            match t {
                Transform::Rp if self.rp_points() == s => {
                    rp::plot(&reduced[..s], pivot, &self.rp, img)?;
                }
                Transform::Rp => {
                    rp::recurrence_plot(series, self.rp_points(), &self.rp, img)?;
                }
                Transform::Gasf => {
                    gaf::field_of_polar(&cos[..s], &sin[..s], GafKind::Summation, img)?
                }
                Transform::Gadf => {
                    gaf::field_of_polar(&cos[..s], &sin[..s], GafKind::Difference, img)?
                }
                Transform::Mtf => {
                    mtf::markov_transition_field(series, s, self.bins, sort_scratch, img)?
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_channel_sets() {
        for (c, t) in [(1, 1), (3, 1), (9, 3), (12, 4)] {
            let s = FeatureSpec::paper(c, 350, 50, 32).unwrap();
            assert_eq!(s.channels(), c);
            assert_eq!(s.transforms.len(), t);
        }
        assert_eq!(
            FeatureSpec::paper(4, 350, 50, 32),
            Err(Error::BadChannelSet)
        );
    }

    #[test]
    fn inconsistent_specs_are_refused() {
        let mut s = FeatureSpec::paper(12, 350, 50, 32).unwrap();
        s.window_len = 20;
        assert_eq!(
            s.validate(),
            Err(Error::SeriesTooShort {
                needed: 32,
                got: 20
            })
        );
        let mut s = FeatureSpec::paper(12, 350, 50, 32).unwrap();
        s.bins = 1;
        assert_eq!(s.validate(), Err(Error::BadBins(1)));
        let mut s = FeatureSpec::paper(3, 350, 50, 32).unwrap();
        s.transforms.push(Transform::Rp).unwrap();
        assert_eq!(s.validate(), Err(Error::BadChannelSet));
    }

    #[test]
    fn channels_are_the_single_transforms_stacked() {
        let spec = FeatureSpec::paper(12, 100, 10, 16).unwrap();
        let mag: std::vec::Vec<[f64; 3]> = (0..100)
            .map(|i| {
                let t = i as f64 * 0.1;
                [
                    20.0 + libm::sin(t),
                    -5.0 + libm::cos(0.7 * t),
                    40.0 + 0.1 * t,
                ]
            })
            .collect();
        let mut scratch = vec![0.0; spec.scratch_len()];
        let mut out = vec![0.0; spec.image_len()];
        spec.compute(&mag, &mut scratch, &mut out).unwrap();
        // Every channel equals its transform run alone on its projection.
        let mut alone = vec![0.0; 256];
        let mut sort = vec![0.0; 100];
        for (ti, t) in spec.transforms.iter().enumerate() {
            for (pi, p) in spec.projections.iter().enumerate() {
                let x: std::vec::Vec<f64> = mag.iter().map(|m| p.apply(*m)).collect();
                match t {
                    Transform::Rp => {
                        rp::recurrence_plot(&x, 16, &spec.rp, &mut alone).unwrap();
                    }
                    Transform::Gasf => {
                        gaf::gramian_angular_field(&x, 16, GafKind::Summation, &mut alone).unwrap()
                    }
                    Transform::Gadf => {
                        gaf::gramian_angular_field(&x, 16, GafKind::Difference, &mut alone).unwrap()
                    }
                    Transform::Mtf => {
                        mtf::markov_transition_field(&x, 16, 8, &mut sort, &mut alone).unwrap()
                    }
                }
                let c = ti * 3 + pi;
                assert_eq!(
                    &out[c * 256..(c + 1) * 256],
                    &alone[..],
                    "channel {c}: {t:?} of {p:?}"
                );
            }
        }
    }
}

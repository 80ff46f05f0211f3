//! `magloc-shared`: the one place where the magloc trainer and the magloc
//! firmware agree.
//!
//! Everything that both sides compute lives here, once: the sliding window of
//! samples, the projections of the magnetic field (x, y, z, |xy|, |xyz|),
//! piecewise aggregate approximation (PAA), and the 1D-to-2D image transforms
//! of Antsfeld & Chidlovskii (2021): Recurrence Plots with a choice of
//! distance, Gramian Angular Summation/Difference Fields and Markov Transition
//! Fields, stacked by a [`FeatureSpec`] into one `C x S x S` image.
//!
//! The crate is `no_std` and allocates nothing: every function writes into a
//! slice the caller owns, and every size is checked, returning an [`Error`]
//! rather than panicking. It is generic over the float type through [`Real`]
//! (`f32` on the board, `f64` where the host wants reference precision);
//! IEEE-754 `+ - * / sqrt` are correctly rounded on x86-64 and on the
//! Cortex-M4F alike, so the same type gives the same bits on both.
//!
//! Semantics follow pyts 0.14 and scipy exactly (the golden tests in
//! `tests/` check this against vectors produced by those libraries).
#![cfg_attr(not(any(test, feature = "std")), no_std)]

pub mod alignment;
pub mod attitude;
pub mod calibration;
pub mod contract;
pub mod crc;
pub mod distance;
pub mod error;
pub mod features;
#[cfg(any(test, feature = "std"))]
pub mod fuzzing;
pub mod gaf;
pub mod health;
pub mod levels;
pub mod locator;
pub mod motion;
pub mod mtf;
pub mod paa;
pub mod pathfilter;
pub mod projection;
pub mod quant;
pub mod real;
pub mod replay;
pub mod rp;
pub mod selftest;
pub mod sensors;
pub mod slots;
pub mod trace;
pub mod trace_stream;
pub mod weights;
pub mod window;

pub use distance::Metric;
pub use error::Error;
pub use features::{FeatureSpec, Transform};
pub use projection::Projection;
pub use real::Real;
pub use window::SlidingWindow;

/// The largest image side the transforms support (stack buffers are sized by it).
pub const MAX_IMAGE_SIZE: usize = 64;
/// The largest number of MTF quantile bins.
pub const MAX_BINS: usize = 16;
/// The largest time-delay embedding dimension for recurrence plots.
pub const MAX_DIMENSION: usize = 8;

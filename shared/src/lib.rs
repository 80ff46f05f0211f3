//! `magloc-shared`: the one place where the magloc trainer and the magloc
//! firmware agree: the same code computes the images and runs the int8
//! network on both, so the host predicts exactly what the board will say.
//!
//! # The rooms, in the order a reading goes through them
//!
//! | module | what it holds | builds on |
//! |---|---|---|
//! | [`limits`] | the physical world's ranges (latitude, positions, each sensor axis, the field and the force a working sensor gives), for the importers, the options and the health checks alike | nothing |
//! | [`transforms`] | the window, projections, PAA, distances, RP/GASF/GADF/MTF, the [`FeatureSpec`] that stacks them, the level channels | [`Error`], [`Real`] |
//! | [`nn`] | the int8 kernels (dense, conv, GRU) and their quantization | nothing |
//! | [`pipeline`] | reading, health, calibration, attitude, alignment, motion, the [`pipeline::locator::Locator`] (images, CNN, heads, fusion), the path filter, the floor localiser (steps, the floor map, the particle filter, their f32 functions), the self-test | transforms, nn, format |
//! | [`format`](mod@format) | CRC, traces (whole and streamed), the weight file, its signature, the flash slots, the release store, their errors | transforms, nn, the stages' parameter types |
//! | `board` (feature `board`) | sensor conversions and the LSM6DSL's registers, the trace replayer, the board/host contract (the fix line, the replayer's arguments) | pipeline, format |
//! | `fuzzing` (feature `fuzzing`) | the fuzz targets' bodies | format, pipeline |
//!
//! No module imports one that imports it back (`tests/tests/architecture.rs`
//! checks every `use` and path in the sources).
//!
//! # Where a firmware author starts
//!
//! [`format::slots::open`] (or [`format::weights::Weights::from_bytes`]) to
//! read a weight file, [`pipeline::locator::Locator::new`] to size the
//! pipeline for it, [`pipeline::selftest::check`] before trusting it, then
//! [`pipeline::locator::Locator::push`] with each
//! [`pipeline::reading::Reading`]; [`pipeline::health`] wraps the push for
//! sensors that fail. The firmware crate's `boot!` does exactly this.
//!
//! # Guarantees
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

pub mod error;
pub mod limits;
pub mod real;

pub mod transforms;

pub mod nn;

pub mod format;

pub mod pipeline;

#[cfg(feature = "board")]
pub mod board;

#[cfg(feature = "fuzzing")]
pub mod fuzzing;

pub use error::Error;
pub use real::Real;
pub use transforms::distance::Metric;
pub use transforms::features::{FeatureSpec, Transform};
pub use transforms::projection::Projection;
pub use transforms::window::SlidingWindow;

/// The largest image side the transforms support (stack buffers are sized by it).
pub const MAX_IMAGE_SIZE: usize = 64;
/// The largest number of MTF quantile bins.
pub const MAX_BINS: usize = 16;
/// The largest time-delay embedding dimension for recurrence plots.
pub const MAX_DIMENSION: usize = 8;

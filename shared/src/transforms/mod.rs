//! From a window of readings to the images a CNN reads: the sliding window,
//! the projections of the field (x, y, z, |xy|, |xyz|), piecewise aggregate
//! approximation, the distances, and the paper's image transforms
//! (Recurrence Plots, Gramian Angular Summation/Difference Fields, Markov
//! Transition Fields), stacked by a [`FeatureSpec`]; and the level channels.
//!
//! The lowest room of the crate: it builds on [`crate::Error`] and
//! [`crate::Real`] only. Semantics follow pyts 0.14 and scipy exactly.
//!
//! [`FeatureSpec`]: features::FeatureSpec

pub mod distance;
pub mod features;
pub mod gaf;
pub mod levels;
pub mod mtf;
pub mod paa;
pub mod projection;
pub mod rp;
pub mod window;

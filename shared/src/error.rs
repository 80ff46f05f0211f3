//! The one error type of the transforms.

use core::fmt;

/// Why a transform or a feature spec was refused.
///
/// Every variant names the field or the size that was wrong; nothing in this
/// crate panics on bad input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Error {
    /// The series is shorter than the transform needs (`needed` points, got `got`).
    SeriesTooShort {
        /// Points the transform needs at least.
        needed: usize,
        /// Points it was given.
        got: usize,
    },
    /// The image side is 0 or larger than [`crate::MAX_IMAGE_SIZE`].
    BadImageSize(usize),
    /// The number of MTF bins is below 2 or above [`crate::MAX_BINS`].
    BadBins(usize),
    /// The time-delay embedding (`dimension`, `time_delay`) leaves no trajectory,
    /// or `dimension` exceeds [`crate::MAX_DIMENSION`], or either is 0.
    BadEmbedding {
        /// Embedding dimension.
        dimension: usize,
        /// Delay between the coordinates of one trajectory.
        time_delay: usize,
    },
    /// An output or scratch buffer is too small (`needed` elements, got `got`).
    BufferTooSmall {
        /// Elements needed.
        needed: usize,
        /// Elements provided.
        got: usize,
    },
    /// A value in the series is NaN or infinite (at this index).
    NonFinite(usize),
    /// A feature spec lists no projection or no transform, or more than it can hold.
    BadChannelSet,
    /// A name (metric, transform, projection) is not known.
    UnknownName,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::SeriesTooShort { needed, got } => {
                write!(
                    f,
                    "series has {got} points, the transform needs at least {needed}"
                )
            }
            Error::BadImageSize(s) => {
                write!(f, "image size {s} is not in 1..={}", crate::MAX_IMAGE_SIZE)
            }
            Error::BadBins(q) => write!(f, "number of bins {q} is not in 2..={}", crate::MAX_BINS),
            Error::BadEmbedding {
                dimension,
                time_delay,
            } => write!(
                f,
                "time-delay embedding (dimension {dimension}, time_delay {time_delay}) is invalid \
                 (both >= 1, dimension <= {}, and at least one trajectory)",
                crate::MAX_DIMENSION
            ),
            Error::BufferTooSmall { needed, got } => {
                write!(f, "buffer holds {got} elements, {needed} are needed")
            }
            Error::NonFinite(i) => write!(f, "value at index {i} is NaN or infinite"),
            Error::BadChannelSet => write!(
                f,
                "feature spec needs 1..=5 projections and 1..=4 distinct transforms"
            ),
            Error::UnknownName => write!(f, "unknown name"),
        }
    }
}

impl core::error::Error for Error {}

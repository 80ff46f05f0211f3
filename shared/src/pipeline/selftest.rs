//! The weight file's self-test: a fixed, synthetic stretch of readings that
//! the host runs through the pipeline when it exports, storing the exact
//! position the model gives; the board runs the same readings before it
//! uses the weights (as MCUboot tests an image before confirming it) and
//! refuses them unless it gets the same bits. It catches weights that
//! decode but compute something else on the board (a build whose kernels
//! differ, flash that reads back wrong).

use crate::format::weights::Weights;
use crate::pipeline::locator::Locator;
use crate::pipeline::reading::Reading;

/// What the host stored (a section of the weight file).
pub use crate::format::weights::SelfTest;

/// Why the self-test failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum SelfTestError {
    /// The weights carry no self-test.
    Missing,
    /// No position came out of the readings.
    NoFix,
    /// Another position came out (its bits).
    Mismatch {
        /// The bits the host stored.
        expect: [u32; 2],
        /// The bits computed here.
        got: [u32; 2],
    },
}

impl core::fmt::Display for SelfTestError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SelfTestError::Missing => write!(f, "self-test: the weights carry none"),
            SelfTestError::NoFix => write!(f, "self-test: no position came out"),
            SelfTestError::Mismatch { expect, got } => write!(
                f,
                "self-test: position bits {:08x} {:08x}, the file expects {:08x} {:08x}",
                got[0], got[1], expect[0], expect[1]
            ),
        }
    }
}

impl core::error::Error for SelfTestError {}

/// The `k`-th synthetic reading: a device turning slowly while walking
/// through a field that varies, so that every part of the pipeline works.
pub fn reading(k: u32) -> Reading {
    let t = k as f32 * 0.02;
    Reading {
        acc: [
            0.4 * libm::sinf(11.0 * t),
            0.3 * libm::cosf(7.0 * t),
            9.8 + 0.5 * libm::sinf(13.0 * t),
        ],
        gyro: [0.02 * libm::sinf(t), -0.01, 0.15 * libm::cosf(0.5 * t)],
        mag: [
            22.0 + 6.0 * libm::sinf(0.9 * t),
            -4.0 + 5.0 * libm::cosf(1.7 * t),
            -41.0 + 3.0 * libm::sinf(0.4 * t),
        ],
    }
}

/// Readings the self-test pushes: enough for three windows.
pub fn readings_for(w: &Weights<'_>) -> u32 {
    (w.features.window_len + 2 * w.features.step) as u32
}

/// Runs the readings through `loc` (reset before and after) from the
/// weights' output mean; returns the last position's bits.
pub fn run<const A: usize, const B: usize, const C: usize, const D: usize, const E: usize>(
    loc: &mut Locator<'_, A, B, C, D, E>,
    readings: u32,
) -> Option<[u32; 2]> {
    loc.reset();
    let start = loc.weights().output.mean;
    loc.set_start(start);
    let mut last = None;
    for k in 0..readings {
        if let Ok(Some(f)) = loc.push(reading(k)) {
            last = Some([f.position[0].to_bits(), f.position[1].to_bits()]);
        }
    }
    loc.reset();
    last
}

/// Checks the weights' self-test on `loc` (built from those weights).
///
/// # Errors
/// [`SelfTestError`].
pub fn check<const A: usize, const B: usize, const C: usize, const D: usize, const E: usize>(
    loc: &mut Locator<'_, A, B, C, D, E>,
) -> Result<(), SelfTestError> {
    let t = loc.weights().self_test.ok_or(SelfTestError::Missing)?;
    let got = run(loc, t.readings).ok_or(SelfTestError::NoFix)?;
    if got == t.expect {
        Ok(())
    } else {
        Err(SelfTestError::Mismatch {
            expect: t.expect,
            got,
        })
    }
}

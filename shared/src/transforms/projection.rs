//! Projections of a 3-axis magnetic reading onto one scalar.

use crate::{Error, Real};

/// One scalar view of the field `m = (m_x, m_y, m_z)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    /// `m_x` (east, in the global frame).
    X,
    /// `m_y` (north).
    Y,
    /// `m_z` (up).
    Z,
    /// `|m_xy| = sqrt(m_x^2 + m_y^2)`, the horizontal intensity.
    Xy,
    /// `|m| = sqrt(m_x^2 + m_y^2 + m_z^2)`.
    Xyz,
}

impl Projection {
    /// Every projection, in a fixed order.
    pub const ALL: [Projection; 5] = [
        Projection::X,
        Projection::Y,
        Projection::Z,
        Projection::Xy,
        Projection::Xyz,
    ];

    /// The scalar this projection takes from `m`.
    #[inline]
    pub fn apply<F: Real>(self, m: [F; 3]) -> F {
        match self {
            Projection::X => m[0],
            Projection::Y => m[1],
            Projection::Z => m[2],
            Projection::Xy => (m[0] * m[0] + m[1] * m[1]).sqrt(),
            Projection::Xyz => (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt(),
        }
    }

    /// The name used in configs and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Projection::X => "x",
            Projection::Y => "y",
            Projection::Z => "z",
            Projection::Xy => "xy",
            Projection::Xyz => "xyz",
        }
    }

    /// Parses [`Projection::name`].
    ///
    /// # Errors
    /// [`Error::UnknownName`].
    pub fn from_name(name: &str) -> Result<Self, Error> {
        Projection::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or(Error::UnknownName)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magnitudes() {
        let m = [3.0f32, 4.0, 12.0];
        assert_eq!(Projection::Xy.apply(m), 5.0);
        assert_eq!(Projection::Xyz.apply(m), 13.0);
        assert_eq!(Projection::Z.apply(m), 12.0);
    }

    #[test]
    fn libm_sqrt_is_correctly_rounded_where_micromath_is_not() {
        // micromath's fast sqrt is about 6% off at 2.0; the transforms use libm's.
        let exact = core::f64::consts::SQRT_2 as f32;
        assert_eq!(Projection::Xy.apply([1.0f32, 1.0, 0.0]), exact);
    }
}

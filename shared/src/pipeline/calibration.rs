//! Hard- and soft-iron correction of magnetometer readings:
//! `m_corrected = W (m - b)`, with `b` the hard-iron offset (the field of
//! magnetised parts that turn with the sensor) and `W` the soft-iron matrix
//! (scale factors, cross-axis coupling, the distortion of induced fields).
//! The host fits `b` and `W` (`magloc calibrate`); both sides apply them here.

use serde::{Deserialize, Serialize};

/// A magnetometer calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Calibration {
    /// Hard-iron offset `b`, in the reading's unit.
    pub offset: [f32; 3],
    /// Soft-iron matrix `W`, row-major.
    pub matrix: [[f32; 3]; 3],
}

impl Default for Calibration {
    fn default() -> Self {
        Calibration::IDENTITY
    }
}

impl Calibration {
    /// No correction.
    pub const IDENTITY: Calibration = Calibration {
        offset: [0.0; 3],
        matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    };

    /// `W (m - b)`.
    pub fn apply(&self, m: [f32; 3]) -> [f32; 3] {
        let d = [
            m[0] - self.offset[0],
            m[1] - self.offset[1],
            m[2] - self.offset[2],
        ];
        let w = &self.matrix;
        [
            w[0][0] * d[0] + w[0][1] * d[1] + w[0][2] * d[2],
            w[1][0] * d[0] + w[1][1] * d[1] + w[1][2] * d[2],
            w[2][0] * d[0] + w[2][1] * d[1] + w[2][2] * d[2],
        ]
    }

    /// True when every coefficient is finite.
    pub fn is_finite(&self) -> bool {
        self.offset
            .iter()
            .chain(self.matrix.iter().flatten())
            .all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_changes_nothing_and_offset_is_removed_first() {
        let m = [12.5, -3.0, 40.0];
        assert_eq!(Calibration::IDENTITY.apply(m), m);
        let c = Calibration {
            offset: [1.0, 2.0, 3.0],
            matrix: [[2.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.5]],
        };
        assert_eq!(c.apply([3.0, 2.0, 7.0]), [4.0, 0.0, 2.0]);
    }
}

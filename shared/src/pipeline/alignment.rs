//! Alignment of one sensor's world-frame field onto another's (the sensor the
//! map was recorded with): linear, `m' = scale R m + offset`, or a small
//! fully connected network. Fitted by the host (`magloc align`), stored in
//! the weight file, applied by the pipeline to every reading, on the host and
//! on the board alike.

use serde::{Deserialize, Serialize};

use crate::nn::quant::f32_at;

/// The widest hidden layer a deep alignment may have.
pub const MAX_ALIGN_HIDDEN: usize = 64;

/// `m' = scale R m + offset`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Linear {
    /// Rotation `R` (in SO(3)), row-major.
    pub rotation: [[f32; 3]; 3],
    /// Scale.
    pub scale: f32,
    /// Offset, in the field's unit.
    pub offset: [f32; 3],
}

impl Linear {
    /// No change.
    pub const IDENTITY: Linear = Linear {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        scale: 1.0,
        offset: [0.0; 3],
    };

    /// `scale R m + offset`.
    pub fn apply(&self, m: [f32; 3]) -> [f32; 3] {
        let r = &self.rotation;
        let mut out = [0.0f32; 3];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.scale * (r[i][0] * m[0] + r[i][1] * m[1] + r[i][2] * m[2]) + self.offset[i];
        }
        out
    }

    /// Every value finite, scale positive.
    pub fn is_valid(&self) -> bool {
        self.rotation.iter().flatten().all(|v| v.is_finite())
            && self.offset.iter().all(|v| v.is_finite())
            && self.scale.is_finite()
            && self.scale > 0.0
    }
}

/// A 3-layer fully connected network, `f32`: `x = (m - in_mean) / in_scale`,
/// two hidden layers of `hidden` with ReLU, a linear output `y`, then
/// `m' = out_mean + out_scale y`. Weights row-major `[out][in]`, all
/// little-endian `f32` bytes borrowed from the weight file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Deep<'a> {
    /// Input standardisation.
    pub in_mean: [f32; 3],
    /// Input standardisation (positive).
    pub in_scale: [f32; 3],
    /// Output de-standardisation.
    pub out_mean: [f32; 3],
    /// Output de-standardisation.
    pub out_scale: [f32; 3],
    /// Hidden width `H` (at most [`MAX_ALIGN_HIDDEN`]).
    pub hidden: u16,
    /// `H x 3`.
    #[serde(borrow)]
    pub w1: &'a [u8],
    /// `H`.
    #[serde(borrow)]
    pub b1: &'a [u8],
    /// `H x H`.
    #[serde(borrow)]
    pub w2: &'a [u8],
    /// `H`.
    #[serde(borrow)]
    pub b2: &'a [u8],
    /// `3 x H`.
    #[serde(borrow)]
    pub w3: &'a [u8],
    /// `3`.
    #[serde(borrow)]
    pub b3: &'a [u8],
}

fn layer(w: &[u8], b: &[u8], x: &[f32], out: &mut [f32], relu: bool) {
    let n = x.len();
    for (o, y) in out.iter_mut().enumerate() {
        let mut acc = f32_at(b, o);
        for (i, v) in x.iter().enumerate() {
            acc += f32_at(w, o * n + i) * v;
        }
        *y = if relu { acc.max(0.0) } else { acc };
    }
}

impl Deep<'_> {
    /// True when every slice has its shape's length and `hidden` fits.
    pub fn is_consistent(&self) -> bool {
        let h = self.hidden as usize;
        (1..=MAX_ALIGN_HIDDEN).contains(&h)
            && self.w1.len() == 4 * h * 3
            && self.b1.len() == 4 * h
            && self.w2.len() == 4 * h * h
            && self.b2.len() == 4 * h
            && self.w3.len() == 4 * 3 * h
            && self.b3.len() == 4 * 3
            && self.in_scale.iter().all(|s| s.is_finite() && *s > 0.0)
    }

    /// The network on one reading.
    ///
    /// # Panics
    /// If not [`Deep::is_consistent`] (the decoder checks).
    pub fn apply(&self, m: [f32; 3]) -> [f32; 3] {
        let h = self.hidden as usize;
        let x = [0, 1, 2].map(|i| (m[i] - self.in_mean[i]) / self.in_scale[i]);
        let mut a = [0.0f32; MAX_ALIGN_HIDDEN];
        let mut b = [0.0f32; MAX_ALIGN_HIDDEN];
        layer(self.w1, self.b1, &x, &mut a[..h], true);
        layer(self.w2, self.b2, &a[..h], &mut b[..h], true);
        let mut y = [0.0f32; 3];
        layer(self.w3, self.b3, &b[..h], &mut y, false);
        [0, 1, 2].map(|i| self.out_mean[i] + self.out_scale[i] * y[i])
    }
}

/// Where an alignment applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Frame {
    /// To the sensor's own readings (after calibration, before the
    /// attitude): what a robot's own footprint needs, since its hard-iron
    /// offset and its misalignment turn with it.
    Device,
    /// To the world-frame field (after the attitude): for readings already
    /// in a fixed frame.
    World,
}

/// An alignment and where it applies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Aligned<'a> {
    /// Where.
    pub frame: Frame,
    /// The map.
    #[serde(borrow)]
    pub map: Alignment<'a>,
}

/// Either alignment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Alignment<'a> {
    /// Rotation, scale, offset.
    Linear(Linear),
    /// The network.
    #[serde(borrow)]
    Deep(Deep<'a>),
}

impl Alignment<'_> {
    /// Maps one world-frame reading.
    pub fn apply(&self, m: [f32; 3]) -> [f32; 3] {
        match self {
            Alignment::Linear(l) => l.apply(m),
            Alignment::Deep(d) => d.apply(m),
        }
    }

    /// Shapes and values usable.
    pub fn is_valid(&self) -> bool {
        match self {
            Alignment::Linear(l) => l.is_valid(),
            Alignment::Deep(d) => d.is_consistent(),
        }
    }
}

//! int8 kernels: the arithmetic of the quantized networks, the same on the
//! host and on the board.
//!
//! The scheme is mixed, chosen for a Cortex-M4F:
//!
//! - weights are int8, symmetric, with one `f32` scale per output channel;
//!   biases are int32 in the scale of `weight scale x input scale` (as in
//!   TFLite and CMSIS-NN);
//! - activations are int8, affine (`real = scale * (q - zero)`), one scale
//!   and zero point per tensor, fixed by post-training calibration;
//! - products are accumulated in `i32`; requantization multiplies the
//!   accumulator by one `f32` factor per output channel and rounds half away
//!   from zero, where TFLite uses a Q31 multiplier and a shift.
//!
//! Why `f32` requantization: the M4F has a single-precision FPU, on which
//! `vcvt` + `vmul` + `vcvt` per output costs a few cycles, while the Q31
//! fixed-point multiply with rounding needs `smull` and a rounding shift
//! sequence; the accumulation (the inner loop, where the time goes) is the
//! same `i32` code either way. The `f32` factor also keeps a layer whose
//! inputs have several scales (the embedding's image features and its
//! levels) in one pass: one accumulator per input segment, summed in `f32`.
//! IEEE-754 single precision `* / +` are correctly rounded on x86-64 (SSE)
//! and on the M4F alike, Rust never fuses them into FMAs on its own, and
//! the transcendental functions come from `libm` (software, the same code on
//! both), so results are bit-identical across the two targets.
//!
//! The GRU keeps its hidden state in `f32` (it is bounded to `[-1, 1]` and
//! small: 64 values) and quantizes it to int8 with the fixed scale `1/127`
//! for its matrix products; gates are computed in `f32`.

use serde::{Deserialize, Serialize};

/// An affine int8 quantization: `real = scale * (q - zero)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct QParams {
    /// Real value of one step; finite and positive.
    pub scale: f32,
    /// The code of real 0.
    pub zero: i8,
}

impl QParams {
    /// The symmetric quantization of `[-1, 1]` (GRU hidden states).
    pub const UNIT: QParams = QParams {
        scale: 1.0 / 127.0,
        zero: 0,
    };

    /// The quantization covering `[lo, hi]` (widened to hold 0), as the
    /// calibration sets it: 255 steps over the range, 0 exactly representable.
    pub fn covering(lo: f32, hi: f32) -> QParams {
        let lo = lo.min(0.0);
        let hi = hi.max(0.0);
        let range = hi - lo;
        if range.is_nan() || range <= 1e-12 {
            return QParams {
                scale: 1.0,
                zero: 0,
            };
        }
        let scale = range / 255.0;
        let zero = round(-128.0 - lo / scale).clamp(-128.0, 127.0) as i8;
        QParams { scale, zero }
    }

    /// Whether the parameters are usable (finite positive scale).
    pub fn is_valid(&self) -> bool {
        self.scale.is_finite() && self.scale > 0.0
    }

    /// `x` to its code, saturating; NaN gives the zero point.
    pub fn quantize(&self, x: f32) -> i8 {
        let v = round(x / self.scale) + self.zero as f32;
        if v.is_nan() {
            return self.zero;
        }
        v.clamp(-128.0, 127.0) as i8
    }

    /// A code back to its real value.
    pub fn dequantize(&self, q: i8) -> f32 {
        self.scale * (q as i32 - self.zero as i32) as f32
    }
}

/// Rounds half away from zero (`libm::roundf`, the same on both targets).
pub fn round(x: f32) -> f32 {
    libm::roundf(x)
}

/// The logistic function.
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// Reads the `i`-th little-endian `f32` of `bytes`.
///
/// # Panics
/// If `bytes` is shorter than `4 * (i + 1)`; the decoder checks every
/// length before a kernel runs.
#[inline]
pub fn f32_at(bytes: &[u8], i: usize) -> f32 {
    let b = &bytes[4 * i..4 * i + 4];
    f32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// Reads the `i`-th little-endian `i32` of `bytes`.
///
/// # Panics
/// As [`f32_at`].
#[inline]
pub fn i32_at(bytes: &[u8], i: usize) -> i32 {
    let b = &bytes[4 * i..4 * i + 4];
    i32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// A weight matrix `[outputs][inputs]` of int8 (stored as the bytes of two's
/// complement values) with an int32 bias and an `f32` scale per output, all
/// borrowed from the weight file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Matrix<'a> {
    /// Columns (input values).
    pub inputs: u16,
    /// Rows (output values).
    pub outputs: u16,
    /// `outputs * inputs` int8 weights, row-major.
    #[serde(borrow)]
    pub weights: &'a [u8],
    /// `outputs` int32 biases, little-endian, in units of
    /// `scales[o] * (scale of the first input segment)`.
    #[serde(borrow)]
    pub bias: &'a [u8],
    /// `outputs` `f32` weight scales, little-endian.
    #[serde(borrow)]
    pub scales: &'a [u8],
}

impl Matrix<'static> {
    /// No layer: the embedding of a weight file without a network (the
    /// localiser alone).
    pub const EMPTY: Matrix<'static> = Matrix {
        inputs: 0,
        outputs: 0,
        weights: &[],
        bias: &[],
        scales: &[],
    };
}

impl Matrix<'_> {
    /// True when every slice has the length its shape asks for.
    pub fn is_consistent(&self) -> bool {
        let (i, o) = (self.inputs as usize, self.outputs as usize);
        self.weights.len() == i * o && self.bias.len() == 4 * o && self.scales.len() == 4 * o
    }

    /// True when every scale is finite and non-negative.
    pub fn scales_valid(&self) -> bool {
        (0..self.outputs as usize).all(|o| {
            let s = f32_at(self.scales, o);
            s.is_finite() && s >= 0.0
        })
    }
}

/// A 3 x 3 convolution, stride 1, zero padding 1 (`same`), followed by ReLU.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Conv<'a> {
    /// Weights `[out][in * 9]` (`in`, then row, then column).
    #[serde(borrow)]
    pub kernel: Matrix<'a>,
    /// Quantization of the output.
    pub out: QParams,
}

impl Conv<'_> {
    /// Input channels.
    pub fn in_channels(&self) -> usize {
        self.kernel.inputs as usize / 9
    }
    /// Output channels.
    pub fn out_channels(&self) -> usize {
        self.kernel.outputs as usize
    }
}

/// Values of a `channels x side x side` image stored padded: each plane
/// with a one-pixel border, `(side + 2)^2` codes.
pub const fn padded_len(channels: usize, side: usize) -> usize {
    channels * (side + 2) * (side + 2)
}

/// Sets the border of every padded plane of `buf` to `zero` (the code of
/// real 0, what `same` padding adds).
///
/// # Panics
/// If `buf` is shorter than [`padded_len`].
pub fn pad_border(buf: &mut [i8], channels: usize, side: usize, zero: i8) {
    let p = side + 2;
    for plane in buf[..padded_len(channels, side)].chunks_exact_mut(p * p) {
        plane[..p].fill(zero);
        plane[(p - 1) * p..].fill(zero);
        for y in 1..p - 1 {
            plane[y * p] = zero;
            plane[y * p + p - 1] = zero;
        }
    }
}

/// `input` (`C_in` padded planes of `side x side` codes in `in_q`, border
/// at the zero point: see [`padded_len`], [`pad_border`]) through `conv`
/// and ReLU into `out` (`C_out x side x side` codes in `conv.out`, not
/// padded).
///
/// With the border at the zero point every pixel takes all nine taps, so
/// `sum w (x - z)` is computed as `sum w x - z sum w`, with the weights' sum
/// taken once per output channel: the inner loop is loads and
/// multiply-adds only.
///
/// # Panics
/// If the slices are shorter than the shapes say; callers check shapes once
/// ([`crate::pipeline::locator::Locator::new`]).
pub fn conv3x3_relu(conv: &Conv<'_>, in_q: QParams, side: usize, input: &[i8], out: &mut [i8]) {
    let cin = conv.in_channels();
    let s = side;
    let p = s + 2;
    let zin = in_q.zero as i32;
    let floor = conv.out.zero as f32; // ReLU: real 0
    let input = &input[..padded_len(cin, s)];
    for o in 0..conv.out_channels() {
        let m = f32_at(conv.kernel.scales, o) * in_q.scale / conv.out.scale;
        let w = &conv.kernel.weights[o * cin * 9..(o + 1) * cin * 9];
        let wsum: i32 = w.iter().map(|&v| v as i8 as i32).sum();
        // A file's bias can be any i32: saturate, never wrap (the products
        // of one channel are bounded by 9 * 127 * 128).
        let base = i32_at(conv.kernel.bias, o).saturating_sub(zin * wsum);
        let plane_out = &mut out[o * s * s..(o + 1) * s * s];
        for y in 0..s {
            for x in 0..s {
                let mut acc = base;
                let i0 = y * p + x;
                for (k, plane) in w.chunks_exact(9).zip(input.chunks_exact(p * p)) {
                    let r0 = &plane[i0..i0 + 3];
                    let r1 = &plane[i0 + p..i0 + p + 3];
                    let r2 = &plane[i0 + 2 * p..i0 + 2 * p + 3];
                    let t = |kk: u8, v: i8| (kk as i8 as i32) * (v as i32);
                    let c = t(k[0], r0[0])
                        + t(k[1], r0[1])
                        + t(k[2], r0[2])
                        + t(k[3], r1[0])
                        + t(k[4], r1[1])
                        + t(k[5], r1[2])
                        + t(k[6], r2[0])
                        + t(k[7], r2[1])
                        + t(k[8], r2[2]);
                    acc = acc.saturating_add(c);
                }
                let v = round(acc as f32 * m) + conv.out.zero as f32;
                plane_out[y * s + x] = v.clamp(floor, 127.0) as i8;
            }
        }
    }
}

/// 2 x 2 max pooling, stride 2 (floor), per channel: `C x S x S` to
/// `C x S/2 x S/2`, written padded when `padded` (the next convolution's
/// input; the border is left to [`pad_border`]). Exact on codes (the
/// quantization is monotonic).
///
/// # Panics
/// If the slices are shorter than the shapes say.
pub fn maxpool2(channels: usize, side: usize, input: &[i8], out: &mut [i8], padded: bool) {
    let h = side / 2;
    let (q, off) = if padded { (h + 2, 1) } else { (h, 0) };
    for c in 0..channels {
        let plane = &input[c * side * side..(c + 1) * side * side];
        let dst = &mut out[c * q * q..(c + 1) * q * q];
        for y in 0..h {
            for x in 0..h {
                let a = plane[2 * y * side + 2 * x];
                let b = plane[2 * y * side + 2 * x + 1];
                let d = plane[(2 * y + 1) * side + 2 * x];
                let e = plane[(2 * y + 1) * side + 2 * x + 1];
                dst[(y + off) * q + x + off] = a.max(b).max(d).max(e);
            }
        }
    }
}

/// One run of a layer's input: codes and their quantization.
#[derive(Debug, Clone, Copy)]
pub struct Segment<'s> {
    /// The codes.
    pub codes: &'s [i8],
    /// Their quantization.
    pub q: QParams,
}

/// `out[o] = scales[o] * (sum over segments of scale_s * acc_s[o])` in `f32`,
/// where `acc_s[o]` is the `i32` dot product of row `o`'s columns for
/// segment `s` with that segment's centred codes, and the bias joins the
/// first segment's accumulator. The segments, in order, are the matrix's
/// columns.
///
/// # Panics
/// If the segments' lengths do not add up to `m.inputs` or `out` is shorter
/// than `m.outputs`.
pub fn dense(m: &Matrix<'_>, segments: &[Segment<'_>], out: &mut [f32]) {
    let n_in = m.inputs as usize;
    let n_out = m.outputs as usize;
    let covered: usize = segments.iter().map(|s| s.codes.len()).sum();
    assert_eq!(covered, n_in, "segments cover the matrix's columns");
    // The codes, centred once (and packed two to a word for the M4F's
    // SMLAD, `super::dsp`): every row reuses them.
    let mut centred = [0i16; DENSE_COLUMNS];
    let mut packed = [0u32; DENSE_COLUMNS / 2];
    let mut col = 0;
    for (k, seg) in segments.iter().enumerate() {
        let z = seg.q.zero as i16;
        let mut done = 0;
        while done < seg.codes.len() {
            let n = (seg.codes.len() - done).min(DENSE_COLUMNS);
            for (c, x) in centred.iter_mut().zip(&seg.codes[done..done + n]) {
                *c = *x as i16 - z;
            }
            let n4 = n / 4 * 4;
            super::dsp::pack(&centred[..n4], &mut packed);
            let first = k == 0 && done == 0;
            for (o, y) in out.iter_mut().enumerate().take(n_out) {
                let row = &m.weights[o * n_in + col + done..o * n_in + col + done + n];
                let bias = if first { i32_at(m.bias, o) } else { 0 };
                // The dot product of a chunk is bounded (127 * 255 * 512); a
                // bias read from a file is not: saturate rather than wrap.
                let sum = super::dsp::dot(&row[..n4], &packed[..n4 / 2])
                    + dot(&row[n4..], &centred[n4..n]);
                let acc = bias.saturating_add(sum);
                let part = seg.q.scale * acc as f32;
                *y = if first { part } else { *y + part };
            }
            done += n;
        }
        col += seg.codes.len();
    }
    for (o, y) in out.iter_mut().enumerate().take(n_out) {
        *y *= f32_at(m.scales, o);
    }
}

/// Columns centred at a time by [`dense`] (a stack buffer of `i16`).
const DENSE_COLUMNS: usize = 512;

/// `sum w x` over int8 weights (as bytes) and centred codes, four at a time.
#[inline]
fn dot(w: &[u8], x: &[i16]) -> i32 {
    let mut acc = 0i32;
    let mut wc = w.chunks_exact(4);
    let mut xc = x.chunks_exact(4);
    for (a, b) in (&mut wc).zip(&mut xc) {
        acc += (a[0] as i8 as i32) * (b[0] as i32)
            + (a[1] as i8 as i32) * (b[1] as i32)
            + (a[2] as i8 as i32) * (b[2] as i32)
            + (a[3] as i8 as i32) * (b[3] as i32);
    }
    for (a, b) in wc.remainder().iter().zip(xc.remainder()) {
        acc += (*a as i8 as i32) * (*b as i32);
    }
    acc
}

/// [`dense`], then ReLU and quantization into `out_q`.
///
/// # Panics
/// As [`dense`]; `scratch` holds at least `m.outputs` values.
pub fn dense_relu_q(
    m: &Matrix<'_>,
    segments: &[Segment<'_>],
    out_q: QParams,
    scratch: &mut [f32],
    out: &mut [i8],
) {
    let n = m.outputs as usize;
    dense(m, segments, &mut scratch[..n]);
    for (q, v) in out.iter_mut().zip(&scratch[..n]) {
        *q = out_q.quantize(v.max(0.0));
    }
}

/// One GRU layer (burn's `Gru` with `reset_after = true`): gates in the
/// order reset, update, new.
///
/// `r = s(W_ir x + b_ir + W_hr h + b_hr)`, `z = s(W_iz x + b_iz + W_hz h +
/// b_hz)`, `n = tanh(W_in x + b_in + r (W_hn h + b_hn))`, `h' = (1 - z) n +
/// z h`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GruLayer<'a> {
    /// Input weights `[3 H][inputs]`.
    #[serde(borrow)]
    pub input: Matrix<'a>,
    /// Hidden weights `[3 H][H]`, applied to the hidden state quantized with
    /// [`QParams::UNIT`].
    #[serde(borrow)]
    pub hidden: Matrix<'a>,
}

impl GruLayer<'_> {
    /// Hidden size `H`.
    pub fn hidden_size(&self) -> usize {
        self.hidden.inputs as usize
    }
}

/// Scratch of one GRU step: `6 H` values and `H` codes.
#[derive(Debug)]
pub struct GruScratch<'s> {
    /// `3 H` input-gate values.
    pub gi: &'s mut [f32],
    /// `3 H` hidden-gate values.
    pub gh: &'s mut [f32],
    /// `H` codes of the hidden state.
    pub hq: &'s mut [i8],
}

/// One step of `layer`: `h` (`H` values) is updated in place from the input
/// `segments`.
///
/// # Panics
/// If the shapes disagree (checked by the decoder).
pub fn gru_step(layer: &GruLayer<'_>, segments: &[Segment<'_>], h: &mut [f32], s: GruScratch<'_>) {
    let hs = layer.hidden_size();
    for (q, v) in s.hq.iter_mut().zip(h.iter()) {
        *q = QParams::UNIT.quantize(*v);
    }
    dense(&layer.input, segments, s.gi);
    dense(
        &layer.hidden,
        &[Segment {
            codes: &s.hq[..hs],
            q: QParams::UNIT,
        }],
        s.gh,
    );
    for (j, hj) in h.iter_mut().enumerate().take(hs) {
        let r = sigmoid(s.gi[j] + s.gh[j]);
        let z = sigmoid(s.gi[hs + j] + s.gh[hs + j]);
        let n = libm::tanhf(s.gi[2 * hs + j] + r * s.gh[2 * hs + j]);
        *hj = (1.0 - z) * n + z * *hj;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    fn bytes_f32(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }
    fn bytes_i32(v: &[i32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn quantize_round_trip_and_saturation() {
        let q = QParams::covering(-1.0, 3.0);
        assert_eq!(q.quantize(0.0), q.zero);
        assert!((q.dequantize(q.quantize(1.234)) - 1.234).abs() <= q.scale / 2.0 + 1e-6);
        assert_eq!(q.quantize(100.0), 127);
        assert_eq!(q.quantize(-100.0), -128);
        assert_eq!(q.quantize(f32::NAN), q.zero);
        // A post-ReLU range puts real 0 at -128.
        assert_eq!(QParams::covering(0.0, 5.0).zero, -128);
        assert_eq!(round(2.5), 3.0);
        assert_eq!(round(-2.5), -3.0);
    }

    /// The int8 dense layer against the same product in f64 on the
    /// dequantized operands: they differ only by the output rounding.
    #[test]
    fn dense_matches_dequantized_product() {
        let w: Vec<i8> = (0..12).map(|k| (k * 37 % 255 - 127) as i8).collect();
        let wb: Vec<u8> = w.iter().map(|&v| v as u8).collect();
        let scales = [0.01f32, 0.02, 0.005];
        let bias = [100i32, -50, 7];
        let (sb, bb) = (bytes_f32(&scales), bytes_i32(&bias));
        let m = Matrix {
            inputs: 4,
            outputs: 3,
            weights: &wb,
            bias: &bb,
            scales: &sb,
        };
        assert!(m.is_consistent() && m.scales_valid());
        let qa = QParams {
            scale: 0.1,
            zero: -3,
        };
        let qb = QParams {
            scale: 0.03,
            zero: 5,
        };
        let a = [10i8, -20];
        let b = [100i8, -128];
        let mut out = [0.0f32; 3];
        dense(
            &m,
            &[Segment { codes: &a, q: qa }, Segment { codes: &b, q: qb }],
            &mut out,
        );
        for o in 0..3 {
            let x = [
                qa.dequantize(a[0]),
                qa.dequantize(a[1]),
                qb.dequantize(b[0]),
                qb.dequantize(b[1]),
            ];
            let mut expect = bias[o] as f64 * scales[o] as f64 * qa.scale as f64;
            for i in 0..4 {
                expect += w[o * 4 + i] as f64 * scales[o] as f64 * x[i] as f64;
            }
            assert!(
                (out[o] as f64 - expect).abs() < 1e-4,
                "{o}: {} {expect}",
                out[o]
            );
        }
    }

    /// A convolution whose kernel picks one neighbour shifts the image, with
    /// zeros coming in at the border, and ReLU clips the negative side.
    #[test]
    fn conv_shifts_and_pads_with_zero() {
        let mut k = [0u8; 9];
        k[3] = 1; // row 1, column 0: out(y, x) = in(y, x - 1)
        let (sb, bb) = (bytes_f32(&[1.0]), bytes_i32(&[0]));
        let conv = Conv {
            kernel: Matrix {
                inputs: 9,
                outputs: 1,
                weights: &k,
                bias: &bb,
                scales: &sb,
            },
            out: QParams {
                scale: 1.0,
                zero: -10,
            },
        };
        let inq = QParams {
            scale: 1.0,
            zero: 4,
        };
        let input: Vec<i8> = (0..9).map(|v| v as i8).collect(); // real v - 4
        let mut padded = [0i8; 25];
        pad_border(&mut padded, 1, 3, inq.zero);
        for y in 0..3 {
            padded[(y + 1) * 5 + 1..(y + 1) * 5 + 4].copy_from_slice(&input[y * 3..y * 3 + 3]);
        }
        let mut out = [0i8; 9];
        conv3x3_relu(&conv, inq, 3, &padded, &mut out);
        let real: Vec<i32> = out.iter().map(|&q| q as i32 + 10).collect();
        // Column 0 gets padding (0); others in(y, x-1) - 4, clipped at 0.
        assert_eq!(real, [0, 0, 0, 0, 0, 0, 0, 2, 3]);
        let mut pooled = [0i8; 1];
        maxpool2(1, 3, &out, &mut pooled, false);
        assert_eq!(pooled[0], out[0].max(out[1]).max(out[3]).max(out[4]));
    }

    /// The direct sum of a pixel, skipping the taps on the padding.
    fn border_pixel(
        w: &[u8],
        input: &[i8],
        s: usize,
        y: usize,
        x: usize,
        zin: i32,
        bias: i32,
    ) -> i32 {
        let mut acc = bias;
        for (k, plane) in w.chunks_exact(9).zip(input.chunks_exact(s * s)) {
            for ky in 0..3 {
                let iy = y + ky;
                if iy == 0 || iy > s {
                    continue; // padding: real 0 contributes nothing
                }
                let row = &plane[(iy - 1) * s..iy * s];
                for kx in 0..3 {
                    let ix = x + kx;
                    if ix == 0 || ix > s {
                        continue;
                    }
                    acc += (k[ky * 3 + kx] as i8 as i32) * (row[ix - 1] as i32 - zin);
                }
            }
        }
        acc
    }

    /// The padded shortcut gives the integer the direct sum gives, at the
    /// border too.
    #[test]
    fn conv_equals_direct_sum() {
        let (cin, cout, s) = (3usize, 2usize, 6usize);
        let w: Vec<u8> = (0..cout * cin * 9).map(|k| (k * 97 % 256) as u8).collect();
        let input: Vec<i8> = (0..cin * s * s)
            .map(|k| (k * 53 % 256) as u8 as i8)
            .collect();
        let (sb, bb) = (bytes_f32(&[0.01, 0.02]), bytes_i32(&[37, -90]));
        let conv = Conv {
            kernel: Matrix {
                inputs: (cin * 9) as u16,
                outputs: cout as u16,
                weights: &w,
                bias: &bb,
                scales: &sb,
            },
            out: QParams {
                scale: 0.5,
                zero: -128,
            },
        };
        let inq = QParams {
            scale: 0.05,
            zero: 7,
        };
        let mut padded = vec![0i8; padded_len(cin, s)];
        pad_border(&mut padded, cin, s, inq.zero);
        for c in 0..cin {
            for y in 0..s {
                let at = c * (s + 2) * (s + 2) + (y + 1) * (s + 2) + 1;
                padded[at..at + s]
                    .copy_from_slice(&input[c * s * s + y * s..c * s * s + y * s + s]);
            }
        }
        let mut out = vec![0i8; cout * s * s];
        conv3x3_relu(&conv, inq, s, &padded, &mut out);
        for o in 0..cout {
            let m = 0.01 * (o + 1) as f32 * inq.scale / 0.5;
            for y in 0..s {
                for x in 0..s {
                    let acc = border_pixel(
                        &w[o * cin * 9..(o + 1) * cin * 9],
                        &input,
                        s,
                        y,
                        x,
                        7,
                        i32_at(&bb, o),
                    );
                    let want = (round(acc as f32 * m) - 128.0).clamp(-128.0, 127.0) as i8;
                    assert_eq!(out[o * s * s + y * s + x], want, "{o} {y} {x}");
                }
            }
        }
    }

    /// A GRU step against the float equations on the dequantized weights.
    #[test]
    fn gru_step_matches_equations() {
        let hs = 2;
        let wi: Vec<u8> = (0..6).map(|k| ((k * 29) % 200) as i8 as u8).collect();
        let wh: Vec<u8> = (0..12).map(|k| ((k * 53 + 11) % 256) as u8).collect();
        let si = bytes_f32(&[0.01; 6]);
        let sh = bytes_f32(&[0.02; 6]);
        let bi = bytes_i32(&[10, -20, 30, 0, 5, -5]);
        let bh = bytes_i32(&[3, 1, -4, 1, -5, 9]);
        let layer = GruLayer {
            input: Matrix {
                inputs: 1,
                outputs: 6,
                weights: &wi,
                bias: &bi,
                scales: &si,
            },
            hidden: Matrix {
                inputs: 2,
                outputs: 6,
                weights: &wh,
                bias: &bh,
                scales: &sh,
            },
        };
        let xq = QParams {
            scale: 0.05,
            zero: 0,
        };
        let x = [37i8];
        let mut h = [0.3f32, -0.6];
        let h0 = h;
        let (mut gi, mut gh, mut hq) = ([0.0f32; 6], [0.0f32; 6], [0i8; 2]);
        gru_step(
            &layer,
            &[Segment { codes: &x, q: xq }],
            &mut h,
            GruScratch {
                gi: &mut gi,
                gh: &mut gh,
                hq: &mut hq,
            },
        );
        let xi = xq.dequantize(x[0]) as f64;
        let hqv: Vec<f64> = h0
            .iter()
            .map(|v| QParams::UNIT.dequantize(QParams::UNIT.quantize(*v)) as f64)
            .collect();
        let g = |r: usize, input: bool| -> f64 {
            if input {
                let w = wi[r] as i8 as f64 * 0.01;
                w * xi + i32_at(&bi, r) as f64 * 0.01 * 0.05
            } else {
                let mut s = i32_at(&bh, r) as f64 * 0.02 / 127.0;
                for c in 0..hs {
                    s += wh[r * hs + c] as i8 as f64 * 0.02 * hqv[c];
                }
                s
            }
        };
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        for j in 0..hs {
            let r = sig(g(j, true) + g(j, false));
            let z = sig(g(hs + j, true) + g(hs + j, false));
            let n = (g(2 * hs + j, true) + r * g(2 * hs + j, false)).tanh();
            let expect = (1.0 - z) * n + z * h0[j] as f64;
            assert!(
                (h[j] as f64 - expect).abs() < 1e-5,
                "{j}: {} {expect}",
                h[j]
            );
        }
    }
}

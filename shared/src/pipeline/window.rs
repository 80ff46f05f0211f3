//! The network's stages at a window's end, as the locator calls them: the
//! window's buffers in the work area, the images (each projection's
//! transforms, quantized into the padded planes, and the two convolutions
//! over them) and the level channels. The embedding and the heads follow
//! in [`crate::pipeline::locator`] and [`crate::pipeline::heads`].

use crate::format::weights::{Images, Levels, Weights};
use crate::nn::quant;
use crate::transforms::levels as level_channels;
use crate::{Error, FeatureSpec};

/// The window's buffers' sizes in `f32` words: the window's readings, the
/// transforms' scratch, one image plane, the padded image codes, two
/// activation buffers (the codes and activations four `i8` a word).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sizes {
    linear: usize,
    scratch: usize,
    planes: usize,
    codes: usize,
    act_a: usize,
    act_b: usize,
}

impl Sizes {
    /// What the model of `w` needs.
    pub(crate) fn of(w: &Weights<'_>) -> Self {
        let f = &w.features;
        let s = f.image_size;
        let (mut planes, mut codes, mut act_a, mut act_b) = (0, 0, 0, 0);
        if let Some(im) = &w.images {
            let [c1, c2] = [im.conv[0].out_channels(), im.conv[1].out_channels()];
            planes = s * s;
            codes = quant::padded_len(f.channels(), s).div_ceil(4);
            act_a = (c1 * s * s).max(c2 * (s / 2) * (s / 2)).div_ceil(4);
            act_b = quant::padded_len(c1, s / 2)
                .max(c2 * (s / 4) * (s / 4))
                .div_ceil(4);
        }
        Sizes {
            linear: 3 * f.window_len,
            scratch: f.scratch_len(),
            planes,
            codes,
            act_a,
            act_b,
        }
    }

    /// Words in all.
    pub(crate) fn total(&self) -> usize {
        self.linear + self.scratch + self.planes + self.codes + self.act_a + self.act_b
    }
}

/// The window's buffers but the window's own copy.
pub(crate) struct Buffers<'a> {
    /// The transforms' scratch (and the levels' series).
    pub(crate) scratch: &'a mut [f32],
    planes: &'a mut [f32],
    codes: &'a mut [i8],
    act_a: &'a mut [i8],
    /// The second convolution's pooled output, the embedding's input.
    pub(crate) act_b: &'a mut [i8],
}

impl<'a> Buffers<'a> {
    /// The buffers laid out from the start of `work` (at least
    /// [`Sizes::total`] words): the window's copy, and the rest.
    #[inline(always)]
    pub(crate) fn of(work: &'a mut [f32], sizes: Sizes) -> (&'a mut [[f32; 3]], Self) {
        let (linear, rest) = work.split_at_mut(sizes.linear);
        let (scratch, rest) = rest.split_at_mut(sizes.scratch);
        let (planes, rest) = rest.split_at_mut(sizes.planes);
        let (codes, rest) = rest.split_at_mut(sizes.codes);
        let (act_a, rest) = rest.split_at_mut(sizes.act_a);
        let act_b = &mut rest[..sizes.act_b];
        let buffers = Buffers {
            scratch,
            planes,
            codes: bytemuck::cast_slice_mut(codes),
            act_a: bytemuck::cast_slice_mut(act_a),
            act_b: bytemuck::cast_slice_mut(act_b),
        };
        (bytemuck::cast_slice_mut(linear), buffers)
    }
}

/// The images' stage: every projection's transforms of `window`, quantized
/// into the padded planes, then the two convolutions (the flattened output
/// in `b.act_b`). Returns its length and the ticks of `tick` (a
/// down-counter) inside the convolutions, not yet masked.
///
/// # Errors
/// A transform's ([`FeatureSpec::compute_channel`]).
#[inline(always)]
pub(crate) fn images(
    f: &FeatureSpec,
    im: &Images<'_>,
    window: &[[f32; 3]],
    b: &mut Buffers<'_>,
    tick: impl Fn() -> u32,
) -> Result<(usize, u32), Error> {
    let s = f.image_size;
    let codes = &mut *b.codes;
    let s2 = s * s;
    let n_proj = f.projections.len();
    for pi in 0..n_proj {
        for ti in 0..f.transforms.len() {
            let plane = &mut b.planes[..s2];
            f.compute_channel(pi, ti, window, b.scratch, plane)?;
            // Padded planes: the first convolution's input.
            let at = (ti * n_proj + pi) * (s + 2) * (s + 2);
            for (y, row) in plane.chunks_exact(s).enumerate() {
                let r = at + (y + 1) * (s + 2) + 1;
                for (c, v) in codes[r..r + s].iter_mut().zip(row.iter()) {
                    *c = im.input.quantize(*v);
                }
            }
        }
    }
    let tc = tick();
    let (c1, c2) = (&im.conv[0], &im.conv[1]);
    let (n1, n2) = (c1.out_channels(), c2.out_channels());
    let (act_a, act_b) = (&mut *b.act_a, &mut *b.act_b);
    quant::pad_border(codes, f.channels(), s, im.input.zero);
    quant::conv3x3_relu(c1, im.input, s, codes, act_a);
    quant::maxpool2(n1, s, act_a, act_b, true);
    quant::pad_border(act_b, n1, s / 2, c1.out.zero);
    quant::conv3x3_relu(c2, c1.out, s / 2, act_b, act_a);
    quant::maxpool2(n2, s / 2, act_a, act_b, false);
    Ok((n2 * (s / 4) * (s / 4), tc.wrapping_sub(tick())))
}

/// The levels' stage: the window's level channels (`series` their
/// scratch), normalised into `values` and quantized into `codes`.
///
/// # Errors
/// The levels' ([`level_channels::levels`]).
#[inline(always)]
pub(crate) fn levels(
    l: &Levels,
    window: &[[f32; 3]],
    s: usize,
    series: &mut [f32],
    values: &mut [f32],
    codes: &mut [i8],
) -> Result<(), Error> {
    level_channels::levels(window, s, series, values)?;
    l.norm.apply(values, s);
    for (c, v) in codes.iter_mut().zip(values.iter()) {
        *c = l.q.quantize(*v);
    }
    Ok(())
}

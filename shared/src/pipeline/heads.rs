//! The network heads' arithmetic that the locator calls at a window's end:
//! the two GRU layers' step and its scratch (`GruPair`), the carried GRU's
//! pair of instances restarted in turn ([`pair_age`], `carried_step`), and
//! the FC heads' last layer (`fc_scores`). Functions of their arguments
//! alone: the buffers are the locator's, lent for the call.

use crate::nn::quant::{self, GruScratch, QParams, Segment};

/// The largest GRU hidden size.
pub const MAX_HIDDEN: usize = 64;

/// The scratch of the two GRU layers' steps (kept across the steps of one
/// window).
pub(crate) struct GruPair {
    gi: [f32; 3 * MAX_HIDDEN],
    gh: [f32; 3 * MAX_HIDDEN],
    hq: [i8; MAX_HIDDEN],
    h1q: [i8; MAX_HIDDEN],
}

impl GruPair {
    pub(crate) fn new() -> Self {
        GruPair {
            gi: [0.0; 3 * MAX_HIDDEN],
            gh: [0.0; 3 * MAX_HIDDEN],
            hq: [0; MAX_HIDDEN],
            h1q: [0; MAX_HIDDEN],
        }
    }

    /// One step of both layers: `input` into the first layer's state `h1`,
    /// its codes into the second's, `h2`.
    pub(crate) fn step(
        &mut self,
        layers: &[quant::GruLayer<'_>; 2],
        input: &[Segment<'_>],
        h1: &mut [f32],
        h2: &mut [f32],
    ) {
        let (h1n, h2n) = (h1.len(), h2.len());
        quant::gru_step(
            &layers[0],
            input,
            h1,
            GruScratch {
                gi: &mut self.gi[..3 * h1n],
                gh: &mut self.gh[..3 * h1n],
                hq: &mut self.hq[..h1n],
            },
        );
        for (c, v) in self.h1q[..h1n].iter_mut().zip(h1.iter()) {
            *c = QParams::UNIT.quantize(*v);
        }
        let input = [Segment {
            codes: &self.h1q[..h1n],
            q: QParams::UNIT,
        }];
        quant::gru_step(
            &layers[1],
            &input,
            h2,
            GruScratch {
                gi: &mut self.gi[..3 * h2n],
                gh: &mut self.gh[..3 * h2n],
                hq: &mut self.hq[..h2n],
            },
        );
    }

    /// The second layer's state `h2` as codes, the output layer's input.
    pub(crate) fn codes(&mut self, h2: &[f32]) -> Segment<'_> {
        for (c, v) in self.hq[..h2.len()].iter_mut().zip(h2) {
            *c = QParams::UNIT.quantize(*v);
        }
        Segment {
            codes: &self.hq[..h2.len()],
            q: QParams::UNIT,
        }
    }
}

/// The GRU pair restarted in turn every `restart` windows, `restart / 2`
/// apart: at the trial's window `t` (from 0), the older state's age in
/// windows, which are the windows its output covers (the re-run GRU over
/// them gives the same bits). None for `restart = 0`: one state for the
/// whole trial.
pub fn pair_age(t: u32, restart: u16) -> Option<u32> {
    let [a, b] = pair_ages(t, restart)?;
    Some(a.max(b))
}

/// The pair's two states' ages in windows at the trial's window `t`, this
/// window counted (1: restarted at it; 0: the second not started yet, before
/// window `restart / 2`); None for `restart = 0`.
fn pair_ages(t: u32, restart: u16) -> Option<[u32; 2]> {
    let r = u32::from(restart);
    if r == 0 {
        return None;
    }
    let half = r / 2;
    let b = if t >= half { (t - half) % r + 1 } else { 0 };
    Some([t % r + 1, b])
}

/// One window of a carried GRU ([`crate::format::weights::Head::GruCarried`]) at the trial's window
/// `t`: `state` holds one instance (`restart = 0`) or two, each the first
/// layer's state then the second's; an instance due for its restart starts
/// from zero. The instance whose output the window gives (the older) takes
/// `input` now; returns where in `state` its second-layer state is, and
/// the younger instance, which must take the same input with
/// [`instance_step`] before the next window.
pub(crate) fn carried_step(
    layers: &[quant::GruLayer<'_>; 2],
    restart: u16,
    t: u32,
    state: &mut [f32],
    input: &[Segment<'_>],
    gru: &mut GruPair,
) -> (core::ops::Range<usize>, Option<usize>) {
    let one = layers[0].hidden_size() + layers[1].hidden_size();
    let (older, younger) = match pair_ages(t, restart) {
        None => (0, None),
        Some(ages) => {
            for (i, age) in ages.into_iter().enumerate() {
                if age == 1 {
                    state[i * one..(i + 1) * one].fill(0.0);
                }
            }
            match ages {
                [_, 0] => (0, None),
                [a, b] if a >= b => (0, Some(1)),
                _ => (1, Some(0)),
            }
        }
    };
    instance_step(layers, state, older, input, gru);
    let at = older * one + layers[0].hidden_size();
    (at..(older + 1) * one, younger)
}

/// One step of a carried GRU's instance `i` in `state` (its first layer's
/// state, then its second's).
pub(crate) fn instance_step(
    layers: &[quant::GruLayer<'_>; 2],
    state: &mut [f32],
    i: usize,
    input: &[Segment<'_>],
    gru: &mut GruPair,
) {
    let (h1n, h2n) = (layers[0].hidden_size(), layers[1].hidden_size());
    let s = &mut state[i * (h1n + h2n)..(i + 1) * (h1n + h2n)];
    let (h1, h2) = s.split_at_mut(h1n);
    gru.step(layers, input, h1, h2);
}

/// The FC heads' last layer on the hidden codes.
pub(crate) fn fc_scores(out: &quant::Matrix<'_>, hidden: &[i8], q: QParams, values: &mut [f32]) {
    quant::dense(out, &[Segment { codes: hidden, q }], values);
}

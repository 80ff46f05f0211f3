//! Alignment of one sensor's field onto another's (`magloc align`): pairs of
//! world-frame readings matched by position (the paper's knnUnique), the
//! best rotation (Kabsch / orthogonal Procrustes on nalgebra's SVD, det +1)
//! with an offset and a scale where the data ask for them, or a 3-layer
//! fully connected network in burn (SGD, cyclic learning rate). The result
//! goes into a weight file (`magloc_shared::pipeline::alignment`), which the pipeline
//! applies to every reading, on the host and on the board.

use anyhow::{bail, Result};
use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::optim::momentum::MomentumConfig;
use burn::optim::{GradientsParams, SgdConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use magloc_shared::pipeline::alignment::{Deep, Linear as LinearMap};
use nalgebra::{Matrix3, Vector3};

use crate::import::OwnedTrace;

/// One matched pair: the same place seen by both sensors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// The target sensor's world-frame field.
    pub target: [f32; 3],
    /// The reference sensor's.
    pub reference: [f32; 3],
}

/// Which target readings form the common segment (the rest is held out).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// Seconds from each target trace's start.
    Time(f32, f32),
    /// A rectangle `x0, y0, x1, y1` in metres.
    Region([f32; 4]),
}

impl Segment {
    fn contains(&self, t: f32, p: [f32; 2]) -> bool {
        match *self {
            Segment::Time(a, b) => t >= a && t < b,
            Segment::Region([x0, y0, x1, y1]) => p[0] >= x0 && p[0] < x1 && p[1] >= y0 && p[1] < y1,
        }
    }
}

/// A sample with a position: its time, position, world-frame field and
/// device-to-world attitude `[w, x, y, z]`.
pub type Located = (f32, [f32; 2], [f32; 3], [f32; 4]);

/// Each sample with a position (the shared Mahony filter, as the pipeline
/// runs it; identity for a world-frame trace).
pub fn located_fields(t: &OwnedTrace) -> Vec<Located> {
    let qs = crate::attitude::orientations(
        t,
        magloc_shared::pipeline::attitude::MahonyConfig::default(),
        true,
    );
    t.samples
        .iter()
        .zip(qs)
        .filter_map(|(s, q)| {
            let w = magloc_shared::pipeline::attitude::rotate(
                magloc_shared::pipeline::attitude::quat(q),
                s.mag,
            );
            s.position.map(|p| (s.t, p, w, q))
        })
        .collect()
}

/// Pairs by position: each target reading with the nearest still unused of
/// its `k` nearest reference readings within `epsilon` metres (knnUnique).
/// In the `Device` frame a pair is the target's own reading and the
/// reference's world-frame field turned into the target's device frame (by
/// the target's attitude); in the `World` frame, both world-frame fields.
/// Returns the pairs of the common segment and those of the rest.
pub fn pairs(
    reference: &[OwnedTrace],
    target: &[OwnedTrace],
    segment: Segment,
    k: usize,
    epsilon: f32,
    frame: magloc_shared::pipeline::alignment::Frame,
) -> (Vec<Pair>, Vec<Pair>) {
    use magloc_shared::pipeline::attitude::{quat, rotate};
    let refs: Vec<([f32; 2], [f32; 3])> = reference
        .iter()
        .flat_map(located_fields)
        .map(|(_, p, m, _)| (p, m))
        .collect();
    let cell = epsilon.max(1e-3);
    let key = |p: [f32; 2]| ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = Default::default();
    for (i, (p, _)) in refs.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i);
    }
    let mut used = vec![false; refs.len()];
    let (mut common, mut rest) = (Vec::new(), Vec::new());
    for t in target {
        for (time, p, m, q) in located_fields(t) {
            let (cx, cy) = key(p);
            let mut near: Vec<(f32, usize)> = Vec::new();
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for &i in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                        let q = refs[i].0;
                        let d = (q[0] - p[0]).hypot(q[1] - p[1]);
                        if d <= epsilon {
                            near.push((d, i));
                        }
                    }
                }
            }
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            let Some(&(_, i)) = near.iter().take(k).find(|(_, i)| !used[*i]) else {
                continue;
            };
            used[i] = true;
            let pair = match frame {
                magloc_shared::pipeline::alignment::Frame::World => Pair {
                    target: m,
                    reference: refs[i].1,
                },
                magloc_shared::pipeline::alignment::Frame::Device => {
                    let to_device = quat(q).inverse();
                    Pair {
                        target: rotate(to_device, m),
                        reference: rotate(to_device, refs[i].1),
                    }
                }
            };
            if segment.contains(time, p) {
                common.push(pair);
            } else {
                rest.push(pair);
            }
        }
    }
    (common, rest)
}

/// Root-mean-square distance between the reference and `f(target)`.
pub fn residual(pairs: &[Pair], f: impl Fn([f32; 3]) -> [f32; 3]) -> f64 {
    if pairs.is_empty() {
        return f64::NAN;
    }
    let s: f64 = pairs
        .iter()
        .map(|p| {
            let m = f(p.target);
            (0..3)
                .map(|i| ((m[i] - p.reference[i]) as f64).powi(2))
                .sum::<f64>()
        })
        .sum();
    (s / pairs.len() as f64).sqrt()
}

/// The linear variants, in order of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// `R m`.
    Rotation,
    /// `R m + b` (the hard-iron offset).
    RotationOffset,
    /// `s R m + b` (a sensor in other units).
    Similarity,
}

/// The best map of `variant` (Kabsch; Umeyama's scale for the similarity).
pub fn fit_linear(pairs: &[Pair], variant: Variant) -> LinearMap {
    let v = |a: [f32; 3]| Vector3::new(a[0] as f64, a[1] as f64, a[2] as f64);
    let n = pairs.len().max(1) as f64;
    let (mt, mr) = if variant == Variant::Rotation {
        (Vector3::zeros(), Vector3::zeros())
    } else {
        pairs
            .iter()
            .fold((Vector3::zeros(), Vector3::zeros()), |(a, b), p| {
                (a + v(p.target) / n, b + v(p.reference) / n)
            })
    };
    let mut h = Matrix3::<f64>::zeros();
    let mut var_t = 0.0;
    for p in pairs {
        let (t, r) = (v(p.target) - mt, v(p.reference) - mr);
        h += t * r.transpose();
        var_t += t.norm_squared();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u.expect("u"), svd.v_t.expect("v_t"));
    let d = (vt.transpose() * u.transpose()).determinant().signum();
    let fix = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, if d < 0.0 { -1.0 } else { 1.0 }));
    let rot = vt.transpose() * fix * u.transpose();
    let scale = if variant == Variant::Similarity && var_t > 0.0 {
        let s = svd.singular_values;
        (s[0] + s[1] + fix[(2, 2)] * s[2]) / var_t
    } else {
        1.0
    };
    let offset = mr - rot * mt * scale;
    let mut rotation = [[0.0f32; 3]; 3];
    for (i, row) in rotation.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = rot[(i, j)] as f32;
        }
    }
    LinearMap {
        rotation,
        scale: scale as f32,
        offset: [offset[0] as f32, offset[1] as f32, offset[2] as f32],
    }
}

/// Every variant fitted on four fifths of `pairs`, scored on the rest; the
/// best is refitted on all of them. Returns it with each variant's score.
pub fn choose_linear(pairs: &[Pair]) -> (Variant, LinearMap, Vec<(Variant, f64)>) {
    let (fit, val): (Vec<Pair>, Vec<Pair>) = {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for (i, p) in pairs.iter().enumerate() {
            if i % 5 == 4 {
                b.push(*p)
            } else {
                a.push(*p)
            }
        }
        (a, b)
    };
    let scores: Vec<(Variant, f64)> = [
        Variant::Rotation,
        Variant::RotationOffset,
        Variant::Similarity,
    ]
    .into_iter()
    .map(|v| {
        let m = fit_linear(&fit, v);
        (v, residual(&val, |x| m.apply(x)))
    })
    .collect();
    // A variant with more freedom must earn it: 2% lower validation residual.
    let mut best = scores[0];
    for &s in &scores[1..] {
        if s.1 < best.1 * 0.98 {
            best = s;
        }
    }
    (best.0, fit_linear(pairs, best.0), scores)
}

/// The deep alignment's network.
#[derive(Module, Debug)]
pub struct AlignNet {
    l1: Linear,
    l2: Linear,
    l3: Linear,
}

impl AlignNet {
    fn new(hidden: usize, device: &Device) -> Self {
        AlignNet {
            l1: LinearConfig::new(3, hidden).init(device),
            l2: LinearConfig::new(hidden, hidden).init(device),
            l3: LinearConfig::new(hidden, 3).init(device),
        }
    }
    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        self.l3
            .forward(relu(self.l2.forward(relu(self.l1.forward(x)))))
    }
}

/// A trained deep alignment, owned (see [`DeepOwned::view`]).
#[derive(Debug, Clone)]
pub struct DeepOwned {
    /// Standardisation of inputs and outputs.
    pub norm: [[f32; 3]; 4],
    /// Hidden width.
    pub hidden: u16,
    /// Layers as little-endian `f32` bytes: w1, b1, w2, b2, w3, b3.
    pub bytes: [Vec<u8>; 6],
}

impl DeepOwned {
    /// The shared type, borrowing from `self`.
    pub fn view(&self) -> Deep<'_> {
        Deep {
            in_mean: self.norm[0],
            in_scale: self.norm[1],
            out_mean: self.norm[2],
            out_scale: self.norm[3],
            hidden: self.hidden,
            w1: &self.bytes[0],
            b1: &self.bytes[1],
            w2: &self.bytes[2],
            b2: &self.bytes[3],
            w3: &self.bytes[4],
            b3: &self.bytes[5],
        }
    }
}

fn mean_std(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let n = v.len().max(1) as f64;
    let mut m = [0.0f64; 3];
    let mut q = [0.0f64; 3];
    for x in v {
        for i in 0..3 {
            m[i] += x[i] as f64 / n;
            q[i] += (x[i] as f64).powi(2) / n;
        }
    }
    let sd = [0, 1, 2].map(|i| ((q[i] - m[i] * m[i]).max(0.0).sqrt() as f32).max(1e-3));
    (m.map(|x| x as f32), sd)
}

/// Trains the network on `pairs`: standardised inputs and outputs, MSE,
/// SGD (momentum 0.9) with a triangular cyclic learning rate between `lr` / 10 and `lr`
/// (half-cycle of 100 steps), batches of 32, `epochs` passes.
///
/// # Errors
/// Fewer than 32 pairs.
pub fn fit_deep(
    pairs: &[Pair],
    hidden: usize,
    epochs: usize,
    lr: f64,
    seed: u64,
) -> Result<DeepOwned> {
    if pairs.len() < 32 {
        bail!(
            "{} pairs: the deep alignment needs at least 32",
            pairs.len()
        );
    }
    let device = Device::default().autodiff();
    device.seed(seed);
    let tv: Vec<[f32; 3]> = pairs.iter().map(|p| p.target).collect();
    let rv: Vec<[f32; 3]> = pairs.iter().map(|p| p.reference).collect();
    let (im, is) = mean_std(&tv);
    let (om, os) = mean_std(&rv);
    let std = |v: &[f32; 3], m: &[f32; 3], s: &[f32; 3]| [0, 1, 2].map(|i| (v[i] - m[i]) / s[i]);
    let x: Vec<f32> = tv.iter().flat_map(|v| std(v, &im, &is)).collect();
    let y: Vec<f32> = rv.iter().flat_map(|v| std(v, &om, &os)).collect();
    let mut net = AlignNet::new(hidden, &device);
    let mut opt = SgdConfig::new()
        .with_momentum(Some(MomentumConfig::new()))
        .init();
    let mut rng = crate::sim::rng::Rng::new(seed);
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    let mut step = 0usize;
    for _ in 0..epochs {
        for i in (1..order.len()).rev() {
            let j = (rng.uniform() * (i + 1) as f64) as usize;
            order.swap(i, j.min(i));
        }
        for batch in order.chunks(32) {
            let bx: Vec<f32> = batch
                .iter()
                .flat_map(|&i| x[3 * i..3 * i + 3].to_vec())
                .collect();
            let by: Vec<f32> = batch
                .iter()
                .flat_map(|&i| y[3 * i..3 * i + 3].to_vec())
                .collect();
            let tx = Tensor::<2>::from_data(TensorData::new(bx, [batch.len(), 3]), &device);
            let ty = Tensor::<2>::from_data(TensorData::new(by, [batch.len(), 3]), &device);
            let loss = (net.forward(tx) - ty).powf_scalar(2.0).mean();
            let grads = GradientsParams::from_grads(loss.backward(), &net);
            // Triangular cycle: lr/10 -> lr -> lr/10 over 200 steps.
            let phase = (step % 200) as f64 / 100.0;
            let tri = if phase < 1.0 { phase } else { 2.0 - phase };
            let rate = lr / 10.0 + (lr - lr / 10.0) * tri;
            net = opt.step(rate, net, grads);
            step += 1;
        }
    }
    let net = net.valid();
    let bytes_of = |t: Vec<f32>| -> Vec<u8> { t.iter().flat_map(|v| v.to_le_bytes()).collect() };
    let rows = |l: &Linear| -> (Vec<u8>, Vec<u8>) {
        let dims = l.weight.val().shape().dims::<2>();
        let w = l.weight.val().into_data().try_to_vec::<f32>().expect("f32");
        let (ni, no) = (dims[0], dims[1]);
        let t: Vec<f32> = (0..no)
            .flat_map(|o| (0..ni).map(move |i| (o, i)))
            .map(|(o, i)| w[i * no + o])
            .collect();
        let b = l
            .bias
            .as_ref()
            .map(|b| b.val().into_data().try_to_vec::<f32>().expect("f32"))
            .unwrap_or(vec![0.0; no]);
        (bytes_of(t), bytes_of(b))
    };
    let (w1, b1) = rows(&net.l1);
    let (w2, b2) = rows(&net.l2);
    let (w3, b3) = rows(&net.l3);
    Ok(DeepOwned {
        norm: [im, is, om, os],
        hidden: hidden as u16,
        bytes: [w1, b1, w2, b2, w3, b3],
    })
}

/// How [`align_weights`] maps the target's field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// A rotation, with an offset and a scale where the held-back pairs ask
    /// for them ([`choose_linear`]).
    Linear,
    /// The 3-layer network ([`fit_deep`]).
    Deep {
        /// Hidden width.
        hidden: usize,
        /// Epochs.
        epochs: usize,
        /// Peak of the cyclic learning rate.
        lr: f64,
    },
}

/// A weight file with an alignment in it, and what the fit measured.
#[derive(Debug, Clone)]
pub struct AlignedWeights {
    /// The new weight file (its self-test recomputed).
    pub bytes: Vec<u8>,
    /// The map's name: `linear (Similarity)`, `deep (3 layers, ...)`.
    pub what: String,
    /// The frame it applies in.
    pub frame: magloc_shared::pipeline::alignment::Frame,
    /// Pairs in the common segment (fitted) and held out.
    pub common: usize,
    /// Pairs held out.
    pub held_out: usize,
    /// RMS field residual (common, held out) before the map.
    pub before: (f64, f64),
    /// ... and after it.
    pub after: (f64, f64),
}

/// Fits `method` on the pairs of `targets` against `references` (the map's
/// sensor) in `segment`, and returns `weights` with the map in it (what
/// `magloc align` writes). A robot's footprint (offset, misalignment) turns
/// with it: the map applies in the device frame, unless the targets'
/// readings already are in a fixed frame.
///
/// # Errors
/// Fewer than 10 pairs in the common segment; the deep fit's and the
/// self-test's errors.
pub fn align_weights(
    weights: &magloc_shared::format::weights::Weights<'_>,
    references: &[OwnedTrace],
    targets: &[OwnedTrace],
    segment: Segment,
    k: usize,
    epsilon: f32,
    method: Method,
) -> Result<AlignedWeights> {
    use magloc_shared::pipeline::alignment::{Aligned, Alignment, Frame};
    let frame = if targets
        .iter()
        .all(|t| t.frame == magloc_shared::format::trace::Frame::World)
    {
        Frame::World
    } else {
        Frame::Device
    };
    eprintln!("aligning in the {frame:?} frame");
    let (common, rest) = pairs(references, targets, segment, k, epsilon, frame);
    eprintln!(
        "{} pairs within {epsilon} m in the common segment, {} held out",
        common.len(),
        rest.len()
    );
    anyhow::ensure!(
        common.len() >= 10,
        "only {} pairs in the common segment: widen it, or raise --epsilon",
        common.len()
    );
    let before = (residual(&common, |m| m), residual(&rest, |m| m));
    let deep_owned;
    let (alignment, what) = match method {
        Method::Linear => {
            let (v, m, scores) = choose_linear(&common);
            eprintln!("validation residuals (uT): {scores:?}; chosen {v:?}");
            (Alignment::Linear(m), format!("linear ({v:?})"))
        }
        Method::Deep { hidden, epochs, lr } => {
            deep_owned = fit_deep(&common, hidden, epochs, lr, 1)?;
            (
                Alignment::Deep(deep_owned.view()),
                format!("deep (3 layers, hidden {hidden}, {epochs} epochs)"),
            )
        }
    };
    let after = (
        residual(&common, |m| alignment.apply(m)),
        residual(&rest, |m| alignment.apply(m)),
    );
    let mut out = weights.clone();
    out.alignment = Some(Aligned {
        frame,
        map: alignment,
    });
    // The self-test is recomputed: the alignment changes the positions.
    let bytes = crate::quantize::with_self_test(out)?;
    Ok(AlignedWeights {
        bytes,
        what,
        frame,
        common: common.len(),
        held_out: rest.len(),
        before,
        after,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(map: impl Fn([f32; 3]) -> [f32; 3]) -> Vec<Pair> {
        (0..400)
            .map(|k| {
                let a = k as f32 * 0.1;
                let t = [
                    20.0 * a.sin(),
                    15.0 * (0.7 * a).cos(),
                    -40.0 + 5.0 * (1.3 * a).sin(),
                ];
                Pair {
                    target: t,
                    reference: map(t),
                }
            })
            .collect()
    }

    #[test]
    fn kabsch_recovers_a_rotation_offset_and_scale() {
        let (c, s) = (0.3f32.cos(), 0.3f32.sin());
        let truth = LinearMap {
            rotation: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            scale: 1.5,
            offset: [3.0, -2.0, 1.0],
        };
        let pairs = synthetic(|m| truth.apply(m));
        let fit = fit_linear(&pairs, Variant::Similarity);
        assert!(residual(&pairs, |m| fit.apply(m)) < 1e-3);
        assert!((fit.scale - 1.5).abs() < 1e-4);
        let (v, best, _) = choose_linear(&pairs);
        assert_eq!(v, Variant::Similarity);
        assert!(residual(&pairs, |m| best.apply(m)) < 1e-3);
        // A proper rotation: det +1 even when a reflection would fit better.
        let mirror = synthetic(|m| [m[0], m[1], -m[2]]);
        let r = fit_linear(&mirror, Variant::Rotation).rotation;
        let m = Matrix3::from_fn(|i, j| r[i][j] as f64);
        assert!((m.determinant() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn deep_alignment_learns_a_nonlinear_map() {
        let pairs = synthetic(|m| [m[0] + 0.01 * m[1] * m[1], m[1] * 0.9, m[2] + 4.0]);
        let before = residual(&pairs, |m| m);
        let d = fit_deep(&pairs, 32, 150, 1e-2, 1).unwrap();
        let after = residual(&pairs, |m| d.view().apply(m));
        assert!(d.view().is_consistent());
        assert!(after < 0.3 * before, "{before} -> {after}");
    }
}

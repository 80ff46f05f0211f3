//! Post-training quantization (`magloc export`): activation ranges
//! calibrated on training windows with the float network, weights quantized
//! per output channel, all written as the shared weight file
//! (`magloc_shared::format::weights`).

use anyhow::{bail, Context, Result};
use burn::nn::conv::Conv2d;
use burn::nn::Linear;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};
use magloc_shared::format::weights::{self, Attitude, Head, Images, Levels, Output, Weights};
use magloc_shared::nn::quant::{Conv, GruLayer, Matrix, QParams};

use crate::dataset::{AttitudeSource, Dataset};
use crate::inference::Model;
use crate::model::Trained;

/// Activation ranges seen on the calibration windows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ranges {
    /// Image values.
    pub images: [f32; 2],
    /// Largest output of each convolution (after ReLU).
    pub conv: [f32; 2],
    /// Largest embedding value (after ReLU).
    pub embedding: f32,
    /// Standardised levels.
    pub levels: [f32; 2],
    /// GRU step inputs besides the embedding: standardised positions and cues.
    pub prev: [f32; 2],
    /// Largest FC hidden value (after ReLU).
    pub hidden: f32,
}

fn max_of(t: Tensor<2>) -> f32 {
    t.max().into_data().try_to_vec::<f32>().expect("f32")[0]
}
fn min_of(t: Tensor<2>) -> f32 {
    t.min().into_data().try_to_vec::<f32>().expect("f32")[0]
}
fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().expect("f32 tensor")
}

/// Runs the float network over up to `max_windows` windows of `ds` (evenly
/// spread) and records every quantized tensor's range.
pub fn calibrate(model: &Model, ds: &Dataset, max_windows: usize) -> Ranges {
    let device = Device::default();
    let meta = &model.saved.meta;
    let n = ds.windows.len();
    let take = max_windows.clamp(1, n.max(1));
    let idx: Vec<usize> = (0..take).map(|k| k * n / take).collect();
    let mut r = Ranges {
        images: [f32::INFINITY, f32::NEG_INFINITY],
        conv: [0.0; 2],
        embedding: 0.0,
        levels: [f32::INFINITY, f32::NEG_INFINITY],
        prev: [f32::INFINITY, f32::NEG_INFINITY],
        hidden: 0.0,
    };
    let encoder = match &model.net {
        Trained::Fc(n) | Trained::Landmarks(n) => &n.encoder,
        Trained::Gru(n) => &n.encoder,
    };
    for chunk in idx.chunks(256) {
        let (im, lv) = crate::model::inputs(ds, chunk, meta, &device);
        if let Some(x) = &im {
            let flat = x.clone().flatten::<2>(0, 3);
            r.images = [
                r.images[0].min(min_of(flat.clone())),
                r.images[1].max(max_of(flat)),
            ];
        }
        if let Some(l) = &lv {
            r.levels = [
                r.levels[0].min(min_of(l.clone())),
                r.levels[1].max(max_of(l.clone())),
            ];
        }
        if let (Some(c1), Some(c2), Some(x)) = (&encoder.conv1, &encoder.conv2, im.clone()) {
            let a1 = relu(c1.forward(x));
            r.conv[0] = r.conv[0].max(max_of(a1.clone().flatten::<2>(0, 3)));
            let a2 = relu(c2.forward(encoder.pool.forward(a1)));
            r.conv[1] = r.conv[1].max(max_of(a2.flatten::<2>(0, 3)));
        }
        let e = encoder.forward(im, lv);
        r.embedding = r.embedding.max(max_of(e.clone()));
        if let Trained::Fc(n) | Trained::Landmarks(n) = &model.net {
            r.hidden = r.hidden.max(max_of(relu(n.hidden.forward(e))));
        }
    }
    if matches!(model.net, Trained::Gru(_)) {
        let c = meta.shape.cues;
        for w in &ds.windows {
            let p = [
                (w.target[0] - meta.pos_mean[0]) / meta.pos_scale,
                (w.target[1] - meta.pos_mean[1]) / meta.pos_scale,
            ];
            for v in p.iter().chain(&w.cues[..c]) {
                r.prev = [r.prev[0].min(*v), r.prev[1].max(*v)];
            }
        }
        // Deployed, the previous position is the model's own estimate, which
        // can stray past the training area: a quarter more room.
        r.prev = [r.prev[0] * 1.25, r.prev[1] * 1.25];
    }
    r
}

/// A matrix with its buffers, before it is borrowed into a [`Matrix`].
#[derive(Debug, Clone)]
struct Owned {
    inputs: u16,
    outputs: u16,
    weights: Vec<u8>,
    bias: Vec<u8>,
    scales: Vec<u8>,
}

impl Owned {
    fn view(&self) -> Matrix<'_> {
        Matrix {
            inputs: self.inputs,
            outputs: self.outputs,
            weights: &self.weights,
            bias: &self.bias,
            scales: &self.scales,
        }
    }
}

/// Quantizes `rows` (`outputs` rows of `inputs` weights) per row,
/// symmetric, and `bias` in the scale `row scale * in_scale`.
fn quantize_rows(rows: &[Vec<f32>], bias: &[f32], in_scale: f32) -> Result<Owned> {
    let inputs = rows.first().map_or(0, |r| r.len());
    let (ni, no) = (
        u16::try_from(inputs).context("layer too wide")?,
        u16::try_from(rows.len()).context("layer too tall")?,
    );
    let mut out = Owned {
        inputs: ni,
        outputs: no,
        weights: Vec::with_capacity(inputs * rows.len()),
        bias: Vec::new(),
        scales: Vec::new(),
    };
    for (row, b) in rows.iter().zip(bias) {
        let peak = row.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let scale = if peak > 0.0 { peak / 127.0 } else { 1.0 };
        for v in row {
            out.weights
                .push(magloc_shared::nn::quant::round(v / scale).clamp(-127.0, 127.0) as i8 as u8);
        }
        let q = (*b as f64 / (scale as f64 * in_scale as f64)).round();
        let q = q.clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        out.bias.extend(q.to_le_bytes());
        out.scales.extend(scale.to_le_bytes());
    }
    Ok(out)
}

/// A burn `Linear` (`[in][out]`) as rows `[out][in]`, and its bias.
fn linear_rows(l: &Linear) -> (Vec<Vec<f32>>, Vec<f32>) {
    let dims = l.weight.val().shape().dims::<2>();
    let w = values(l.weight.val());
    let (ni, no) = (dims[0], dims[1]);
    let rows = (0..no)
        .map(|o| (0..ni).map(|i| w[i * no + o]).collect())
        .collect();
    let bias = l.bias.as_ref().map_or(vec![0.0; no], |b| values(b.val()));
    (rows, bias)
}

fn conv_rows(c: &Conv2d) -> (Vec<Vec<f32>>, Vec<f32>) {
    let dims = c.weight.val().shape().dims::<4>();
    let w = values(c.weight.val());
    let per = dims[1] * dims[2] * dims[3];
    let rows = w.chunks(per).map(|r| r.to_vec()).collect();
    let bias = c
        .bias
        .as_ref()
        .map_or(vec![0.0; dims[0]], |b| values(b.val()));
    (rows, bias)
}

/// Rows `[out][in]` and biases of a layer.
type Rows = (Vec<Vec<f32>>, Vec<f32>);

/// The three gates' `Linear`s of a burn GRU stacked in the order reset,
/// update, new: (input rows and biases, hidden rows and biases).
fn gru_rows(g: &burn::nn::Gru) -> (Rows, Rows) {
    let (mut input, mut hidden): (Rows, Rows) = Default::default();
    for gate in [&g.reset_gate, &g.update_gate, &g.new_gate] {
        let (r, b) = linear_rows(&gate.input_transform);
        input.0.extend(r);
        input.1.extend(b);
        let (r, b) = linear_rows(&gate.hidden_transform);
        hidden.0.extend(r);
        hidden.1.extend(b);
    }
    (input, hidden)
}

/// The weight file of `model`, with activations quantized to `ranges`, and
/// the path filter's map when one is given (the board then fuses the
/// network's output with it at every window).
///
/// # Errors
/// A model the format cannot hold (a layer wider than 65535), or one that
/// fails the shared decoder's checks.
pub fn export(
    model: &Model,
    ranges: &Ranges,
    path_map: Option<magloc_shared::pipeline::pathfilter::PathMap<'_>>,
) -> Result<Vec<u8>> {
    export_with(model, ranges, path_map, None)
}

/// How a place recogniser's scores are folded into its last layer, so
/// that the board's scores are the regions' tempered log-likelihoods
/// ([`crate::recognise`]): `(z_r / temperature - log_prior[r]) * weight`.
#[derive(Debug, Clone, PartialEq)]
pub struct Fold {
    /// The temperature.
    pub temperature: f32,
    /// Each region's prior, as a natural logarithm.
    pub log_prior: Vec<f32>,
    /// The observation's exponent.
    pub weight: f32,
    /// At every how many windows' ends it looks ([`Weights::recognise_every`]).
    pub every: u16,
    /// Its likelihood's floor ([`Weights::recognise_floor`]).
    pub floor: f32,
    /// The belief's share at which it is not weighed ([`Weights::recognise_sure`]).
    pub sure: f32,
}

/// [`export`] of a landmark head that recognises the places of
/// `place_map` (its scores folded by `fold`), the map in the file beside
/// it.
///
/// # Errors
/// As [`export`]; a network that is not a landmark head, or a fold of
/// another number of regions.
pub fn export_recogniser(
    model: &Model,
    ranges: &Ranges,
    place_map: magloc_shared::pipeline::placefilter::PlaceMap<'_>,
    fold: &Fold,
) -> Result<Vec<u8>> {
    anyhow::ensure!(
        matches!(model.net, Trained::Landmarks(_))
            && fold.log_prior.len() == model.saved.meta.landmarks.len(),
        "a place recogniser is a landmark head with one prior a region"
    );
    export_with(model, ranges, None, Some((place_map, fold)))
}

fn export_with(
    model: &Model,
    ranges: &Ranges,
    path_map: Option<magloc_shared::pipeline::pathfilter::PathMap<'_>>,
    place: Option<(magloc_shared::pipeline::placefilter::PlaceMap<'_>, &Fold)>,
) -> Result<Vec<u8>> {
    let s = &model.saved;
    let meta = &s.meta;
    let encoder = match &model.net {
        Trained::Fc(n) | Trained::Landmarks(n) => &n.encoder,
        Trained::Gru(n) => &n.encoder,
    };
    let relu_q = |hi: f32| QParams::covering(0.0, hi);
    let image_q = QParams::covering(ranges.images[0], ranges.images[1]);
    let conv_q = [relu_q(ranges.conv[0]), relu_q(ranges.conv[1])];
    let convs = match (&encoder.conv1, &encoder.conv2) {
        (Some(c1), Some(c2)) if s.images => {
            let (r1, b1) = conv_rows(c1);
            let (r2, b2) = conv_rows(c2);
            Some([
                quantize_rows(&r1, &b1, image_q.scale)?,
                quantize_rows(&r2, &b2, conv_q[0].scale)?,
            ])
        }
        _ => None,
    };
    let levels = meta.level_norm.map(|norm| Levels {
        norm,
        q: QParams::covering(ranges.levels[0], ranges.levels[1]),
    });
    let first_scale = match (&convs, &levels) {
        (Some(_), _) => conv_q[1].scale,
        (None, Some(l)) => l.q.scale,
        (None, None) => bail!("the model has neither images nor levels"),
    };
    let (er, eb) = linear_rows(&encoder.dense);
    let embedding = quantize_rows(&er, &eb, first_scale)?;
    let embedding_q = relu_q(ranges.embedding);
    let hidden_q = relu_q(ranges.hidden);
    let prev_q = QParams::covering(ranges.prev[0], ranges.prev[1]);
    let mut owned_head: Vec<Owned> = Vec::new();
    let mut positions: Vec<u8> = Vec::new();
    match &model.net {
        Trained::Fc(n) | Trained::Landmarks(n) => {
            let (hr, hb) = linear_rows(&n.hidden);
            owned_head.push(quantize_rows(&hr, &hb, embedding_q.scale)?);
            let (mut or, mut ob) = linear_rows(&n.out);
            if let Some((_, f)) = place {
                let k = f.weight / f.temperature;
                for ((row, b), lp) in or.iter_mut().zip(ob.iter_mut()).zip(&f.log_prior) {
                    row.iter_mut().for_each(|v| *v *= k);
                    *b = (*b / f.temperature - lp) * f.weight;
                }
            }
            owned_head.push(quantize_rows(&or, &ob, hidden_q.scale)?);
            for p in &meta.landmarks {
                positions.extend(p[0].to_le_bytes());
                positions.extend(p[1].to_le_bytes());
            }
        }
        Trained::Gru(n) => {
            for (g, in_scale) in [(&n.gru1, embedding_q.scale), (&n.gru2, QParams::UNIT.scale)] {
                let ((ir, ib), (hr, hb)) = gru_rows(g);
                owned_head.push(quantize_rows(&ir, &ib, in_scale)?);
                owned_head.push(quantize_rows(&hr, &hb, QParams::UNIT.scale)?);
            }
            let (or, ob) = linear_rows(&n.out);
            owned_head.push(quantize_rows(&or, &ob, QParams::UNIT.scale)?);
        }
    }
    let head = match &model.net {
        Trained::Fc(_) => Head::Fc {
            hidden: owned_head[0].view(),
            hidden_q,
            out: owned_head[1].view(),
        },
        Trained::Landmarks(_) => Head::Landmarks {
            hidden: owned_head[0].view(),
            hidden_q,
            out: owned_head[1].view(),
            positions: &positions,
        },
        Trained::Gru(_) => {
            let layers = [
                GruLayer {
                    input: owned_head[0].view(),
                    hidden: owned_head[1].view(),
                },
                GruLayer {
                    input: owned_head[2].view(),
                    hidden: owned_head[3].view(),
                },
            ];
            let (cues, out) = (meta.shape.cues as u8, owned_head[4].view());
            if meta.model.carry || meta.model.restart > 0 {
                Head::GruCarried {
                    restart: if meta.model.carry {
                        0
                    } else {
                        u16::try_from(meta.model.restart).context("model.restart")?
                    },
                    cues,
                    prev_q,
                    layers,
                    out,
                }
            } else {
                Head::Gru {
                    max_steps: u16::try_from(meta.model.max_steps).context("max_steps")?,
                    cues,
                    prev_q,
                    layers,
                    out,
                }
            }
        }
    };
    let mut w = Weights {
        version: weights::VERSION,
        name: &s.name,
        sample_rate_hz: s.rate as f32,
        features: s.features.clone(),
        attitude: match s.attitude {
            _ if s.world_frame => Attitude::World,
            AttitudeSource::Mahony => {
                Attitude::Mahony(magloc_shared::pipeline::attitude::MahonyConfig::default())
            }
            AttitudeSource::Phone => bail!(
                "the model was trained with attitude = \"phone\" (the recording phone's own \
                 orientation), which a board does not have; train with attitude = \"mahony\""
            ),
        },
        calibration: None,
        alignment: None,
        images: convs.as_ref().map(|c| Images {
            input: image_q,
            conv: [
                Conv {
                    kernel: c[0].view(),
                    out: conv_q[0],
                },
                Conv {
                    kernel: c[1].view(),
                    out: conv_q[1],
                },
            ],
        }),
        levels,
        embedding: embedding.view(),
        embedding_q,
        head,
        output: Output {
            mean: meta.pos_mean,
            scale: meta.pos_scale,
        },
        origin: s.origin,
        start: None,
        path_map,
        floor_map: None,
        self_test: None,
        site: None,
        place_map: place.map(|(m, _)| m),
        floors: None,
        storeys: None,
        climb: None,
        connectors: None,
        recognise_every: place.map_or(0, |(_, f)| f.every),
        recognise_floor: place.map_or(0.0, |(_, f)| f.floor),
        recognise_sure: place.map_or(0.0, |(_, f)| f.sure),
    };
    w.version = w.layout_version();
    let bytes = w.to_bytes().context("encoding the weight file")?;
    let decoded = Weights::from_bytes(&bytes).context("the exported file does not decode")?;
    with_self_test(decoded)
}

/// A weight file with no network: the localiser alone (a path filter's map,
/// a floor map or a place filter's map), with the config's windows (their step is the fixes'
/// cadence), the Mahony attitude with gains `mahony`, and the survey
/// positions' mean as the default start.
///
/// # Errors
/// Two maps, or weights the decoder refuses.
#[allow(clippy::too_many_arguments)]
pub fn export_localiser(
    name: &str,
    sample_rate_hz: f32,
    features: magloc_shared::FeatureSpec,
    origin: Option<magloc_shared::format::trace::Geodetic>,
    mean: [f32; 2],
    path_map: Option<magloc_shared::pipeline::pathfilter::PathMap<'_>>,
    floor_map: Option<magloc_shared::pipeline::floormap::FloorMap<'_>>,
    place_map: Option<magloc_shared::pipeline::placefilter::PlaceMap<'_>>,
    mahony: magloc_shared::pipeline::attitude::MahonyConfig,
) -> Result<Vec<u8>> {
    let empty = magloc_shared::nn::quant::Matrix::EMPTY;
    let mut w = Weights {
        version: weights::VERSION,
        name,
        sample_rate_hz,
        features,
        attitude: Attitude::Mahony(mahony),
        calibration: None,
        alignment: None,
        images: None,
        levels: None,
        embedding: empty,
        embedding_q: QParams::UNIT,
        head: Head::None,
        output: Output { mean, scale: 1.0 },
        origin,
        start: None,
        path_map,
        floor_map,
        self_test: None,
        site: None,
        place_map,
        floors: None,
        storeys: None,
        climb: None,
        connectors: None,
        recognise_every: 0,
        recognise_floor: 0.0,
        recognise_sure: 0.0,
    };
    w.version = w.layout_version();
    let bytes = w.to_bytes().context("encoding the weight file")?;
    let decoded = Weights::from_bytes(&bytes).context("the exported file does not decode")?;
    with_self_test(decoded)
}

/// What `magloc budget` and `magloc qemu` say of a file [`board_takes`]
/// refuses, after its path.
pub const BOARD_REFUSES: &str = "a board built from this code would refuse it (it passes over a slot whose self-test fails, and waits for weights): export it again with this build";

/// Whether a board built from this code takes `w`: the self-test it runs
/// before it uses a slot (`magloc_shared::pipeline::selftest::check`),
/// run here on the shared pipeline, which computes what the board does bit
/// for bit. A file exported by another build whose pipeline computes
/// otherwise fails it, and the board passes over its slot and waits for
/// weights.
///
/// # Errors
/// Weights the pipeline refuses, or whose self-test fails (what it got
/// against what the file expects).
pub fn board_takes(w: &Weights<'_>) -> Result<()> {
    use magloc_shared::pipeline::selftest;
    let mut loc = Box::new(
        magloc_shared::pipeline::locator::HostLocator::new(w.clone())
            .context("the pipeline refuses the weights")?,
    );
    selftest::check(&mut loc).map_err(|e| anyhow::anyhow!("{e}"))
}

/// The weights with their self-test (see `magloc_shared::pipeline::selftest`)
/// computed by the shared pipeline, re-encoded.
///
/// # Errors
/// Weights the host's pipeline refuses, or that give no position.
pub fn with_self_test(w: Weights<'_>) -> Result<Vec<u8>> {
    use magloc_shared::pipeline::selftest;
    let readings = selftest::readings_for(&w);
    let mut loc = Box::new(
        magloc_shared::pipeline::locator::HostLocator::new(w.clone())
            .context("the pipeline refuses the weights")?,
    );
    let expect = selftest::run(&mut loc, readings)
        .ok_or_else(|| anyhow::anyhow!("the self-test readings gave no position"))?;
    let mut out = w;
    out.self_test = Some(selftest::SelfTest { readings, expect });
    let bytes = out.to_bytes().context("encoding the weight file")?;
    Weights::from_bytes(&bytes).context("the exported file does not decode")?;
    Ok(bytes)
}

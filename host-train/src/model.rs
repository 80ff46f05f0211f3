//! The networks, in burn: a small CNN that embeds one window (its images and
//! its level channels), and two heads on it: fully connected (CNN+FC, position
//! regression or landmark classification) and two GRU layers (CNN+GRU).
//!
//! Sizes are kept for a microcontroller: with the defaults (9 channels of
//! 16 x 16, levels) the CNN+GRU has 71,778 parameters, 70 KiB as int8.

use burn::module::Module;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Gru, GruConfig, Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, LevelNorm};

/// What follows the CNN: written `gru`, `fc` or `landmarks` in configs,
/// saved models and on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum ModelKind {
    /// CNN+GRU regression.
    Gru,
    /// CNN+FC regression.
    Fc,
    /// CNN+FC classification of the nearest landmark (the AMID baseline).
    Landmarks,
}

impl ModelKind {
    /// The name configs use.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Gru => "gru",
            ModelKind::Fc => "fc",
            ModelKind::Landmarks => "landmarks",
        }
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [ModelKind::Gru, ModelKind::Fc, ModelKind::Landmarks]
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| format!("model.kind = {s:?}: expected gru, fc or landmarks"))
    }
}

impl TryFrom<String> for ModelKind {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl From<ModelKind> for String {
    fn from(k: ModelKind) -> String {
        k.name().into()
    }
}

/// Architecture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The head.
    pub kind: ModelKind,
    /// Output channels of the two 3 x 3 convolutions.
    #[serde(default = "default_conv")]
    pub conv: [usize; 2],
    /// Size of a window's embedding.
    #[serde(default = "default_embedding")]
    pub embedding: usize,
    /// GRU hidden size (both layers).
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Longest GRU input sequence (the paper: 10-20); with `carry`, the
    /// length of the sequences training back-propagates through.
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    /// The GRU carries its state from window to window: one step an update
    /// on the board, trained on whole walks with the state carried (the
    /// paper's GRU, `false`, re-runs the last `max_steps` windows from a
    /// zero state at every window).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub carry: bool,
    /// A GRU trained as the paper's, deployed as a pair of carried states
    /// restarted in turn every `restart` windows (`restart / 2` apart; the
    /// older one's output): the re-run GRU over the last `restart / 2 + 1`
    /// to `restart` windows, for two steps an update. 0: re-run the last
    /// `max_steps` windows at every update.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub restart: usize,
}

fn is_zero(v: &usize) -> bool {
    *v == 0
}

fn default_conv() -> [usize; 2] {
    [8, 16]
}
fn default_embedding() -> usize {
    64
}
fn default_hidden() -> usize {
    64
}
fn default_max_steps() -> usize {
    16
}

/// Shapes of the inputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputShape {
    /// Image channels (0: no images).
    pub channels: usize,
    /// Image side.
    pub size: usize,
    /// Level values per window (0: no levels).
    pub levels: usize,
    /// Motion cues per GRU step (0: none).
    #[serde(default)]
    pub cues: usize,
}

/// The window encoder: two conv + ReLU + 2x2 max-pool blocks, flattened,
/// the standardised levels appended, one dense layer + ReLU.
#[derive(Module, Debug)]
pub struct Encoder {
    /// First 3 x 3 convolution (None without images).
    pub conv1: Option<Conv2d>,
    /// Second 3 x 3 convolution.
    pub conv2: Option<Conv2d>,
    /// 2 x 2 max pooling after each convolution.
    pub pool: MaxPool2d,
    /// Flattened features and levels to the embedding.
    pub dense: Linear,
}

impl Encoder {
    /// A fresh encoder.
    pub fn new(cfg: &ModelConfig, shape: InputShape, device: &Device) -> Self {
        let conv = |i: usize, o: usize| {
            Conv2dConfig::new([i, o], [3, 3])
                .with_padding(PaddingConfig2d::Same)
                .init(device)
        };
        let (conv1, conv2, flat) = if shape.channels > 0 {
            let side = shape.size / 4;
            (
                Some(conv(shape.channels, cfg.conv[0])),
                Some(conv(cfg.conv[0], cfg.conv[1])),
                cfg.conv[1] * side * side,
            )
        } else {
            (None, None, 0)
        };
        Encoder {
            conv1,
            conv2,
            pool: MaxPool2dConfig::new([2, 2]).init(),
            dense: LinearConfig::new(flat + shape.levels, cfg.embedding).init(device),
        }
    }

    /// `images` `[N, C, S, S]` (None without images), `levels` `[N, L]` (None
    /// without levels) to `[N, E]`.
    pub fn forward(&self, images: Option<Tensor<4>>, levels: Option<Tensor<2>>) -> Tensor<2> {
        let mut parts = Vec::new();
        if let (Some(c1), Some(c2), Some(x)) = (&self.conv1, &self.conv2, images) {
            let h = self.pool.forward(relu(c1.forward(x)));
            let h = self.pool.forward(relu(c2.forward(h)));
            parts.push(h.flatten::<2>(1, 3));
        }
        if let Some(l) = levels {
            parts.push(l);
        }
        relu(self.dense.forward(Tensor::cat(parts, 1)))
    }
}

/// CNN + fully connected layers: `outputs` values per window (2 for a
/// position, the number of landmarks for classification).
#[derive(Module, Debug)]
pub struct FcNet {
    /// The encoder.
    pub encoder: Encoder,
    /// Hidden dense layer.
    pub hidden: Linear,
    /// Output layer.
    pub out: Linear,
}

impl FcNet {
    /// A fresh network.
    pub fn new(cfg: &ModelConfig, shape: InputShape, outputs: usize, device: &Device) -> Self {
        FcNet {
            encoder: Encoder::new(cfg, shape, device),
            hidden: LinearConfig::new(cfg.embedding, cfg.embedding).init(device),
            out: LinearConfig::new(cfg.embedding, outputs).init(device),
        }
    }

    /// `[N, outputs]`.
    pub fn forward(&self, images: Option<Tensor<4>>, levels: Option<Tensor<2>>) -> Tensor<2> {
        let e = self.encoder.forward(images, levels);
        self.out.forward(relu(self.hidden.forward(e)))
    }
}

/// CNN + 2 GRU layers: each step's input is the window's embedding, the
/// previous position (standardised) and, optionally, the motion cues; the
/// output of the last step is the position.
#[derive(Module, Debug)]
pub struct GruNet {
    /// The encoder.
    pub encoder: Encoder,
    /// First GRU layer.
    pub gru1: Gru,
    /// Second GRU layer.
    pub gru2: Gru,
    /// Output layer.
    pub out: Linear,
}

impl GruNet {
    /// A fresh network.
    pub fn new(cfg: &ModelConfig, shape: InputShape, device: &Device) -> Self {
        GruNet {
            encoder: Encoder::new(cfg, shape, device),
            gru1: GruConfig::new(cfg.embedding + 2 + shape.cues, cfg.hidden, true).init(device),
            gru2: GruConfig::new(cfg.hidden, cfg.hidden, true).init(device),
            out: LinearConfig::new(cfg.hidden, 2).init(device),
        }
    }

    /// The carried GRU: `embeddings` `[B, K, E]` and `prev` `[B, K, 2 +
    /// cues]` from the layers' states `state` (`[B, H]` each; None: zero)
    /// to the position at every step `[B, K, 2]` and each layer's state
    /// after every step `[B, K, H]`.
    pub fn forward_carried(
        &self,
        embeddings: Tensor<3>,
        prev: Tensor<3>,
        state: Option<[Tensor<2>; 2]>,
    ) -> (Tensor<3>, Tensor<3>, Tensor<3>) {
        let [b, k, _] = embeddings.shape().dims();
        let x = Tensor::cat(vec![embeddings, prev], 2);
        let [s1, s2] = match state {
            Some([a, c]) => [Some(a), Some(c)],
            None => [None, None],
        };
        let h1 = self.gru1.forward(x, s1);
        let h2 = self.gru2.forward(h1.clone(), s2);
        let [_, _, hn] = h2.shape().dims();
        let out = self
            .out
            .forward(h2.clone().reshape([b * k, hn]))
            .reshape([b, k, 2]);
        (out, h1, h2)
    }

    /// `embeddings` `[B, K, E]`, `prev` `[B, K, 2 + cues]` (previous position,
    /// then the step's cues) to the position at the last step `[B, 2]`.
    pub fn forward_embedded(&self, embeddings: Tensor<3>, prev: Tensor<3>) -> Tensor<2> {
        let [_, k, _] = embeddings.shape().dims();
        let x = Tensor::cat(vec![embeddings, prev], 2);
        let h = self.gru2.forward(self.gru1.forward(x, None), None);
        let last = h.narrow(1, k - 1, 1).squeeze_dim::<2>(1);
        self.out.forward(last)
    }
}

/// Everything a trained model needs besides its weights.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelMeta {
    /// Architecture.
    pub model: ModelConfig,
    /// Input shapes.
    pub shape: InputShape,
    /// Level standardisation (when levels are used).
    pub level_norm: Option<LevelNorm>,
    /// Mean of the training positions, metres.
    pub pos_mean: [f32; 2],
    /// Scale of the positions, metres.
    pub pos_scale: f32,
    /// Landmark positions, metres (the landmark classifier's classes).
    #[serde(default)]
    pub landmarks: Vec<[f32; 2]>,
}

impl ModelMeta {
    pub(crate) fn norm(&self, p: [f32; 2]) -> [f32; 2] {
        [
            (p[0] - self.pos_mean[0]) / self.pos_scale,
            (p[1] - self.pos_mean[1]) / self.pos_scale,
        ]
    }
    pub(crate) fn denorm(&self, p: [f32; 2]) -> [f32; 2] {
        [
            p[0] * self.pos_scale + self.pos_mean[0],
            p[1] * self.pos_scale + self.pos_mean[1],
        ]
    }
}

/// The tensors of a set of windows.
pub(crate) fn inputs(
    ds: &Dataset,
    idx: &[usize],
    meta: &ModelMeta,
    device: &Device,
) -> (Option<Tensor<4>>, Option<Tensor<2>>) {
    let s = meta.shape;
    let images = (s.channels > 0).then(|| {
        let mut v = Vec::with_capacity(idx.len() * s.channels * s.size * s.size);
        for &i in idx {
            v.extend_from_slice(&ds.windows[i].images);
        }
        Tensor::<4>::from_data(
            TensorData::new(v, [idx.len(), s.channels, s.size, s.size]),
            device,
        )
    });
    let levels = meta.level_norm.as_ref().map(|n| {
        let mut v = Vec::with_capacity(idx.len() * s.levels);
        for &i in idx {
            v.extend(crate::dataset::standardised(
                n,
                &ds.windows[i].levels,
                s.size,
            ));
        }
        Tensor::<2>::from_data(TensorData::new(v, [idx.len(), s.levels]), device)
    });
    (images, levels)
}

pub(crate) fn to_vec2(t: Tensor<2>) -> Vec<[f32; 2]> {
    let v = t.into_data().try_to_vec::<f32>().expect("f32 tensor");
    v.chunks(2).map(|c| [c[0], c[1]]).collect()
}

/// A trained network.
#[allow(clippy::large_enum_variant)] // one per model, never in a collection
pub enum Trained {
    /// CNN+FC regression.
    Fc(FcNet),
    /// CNN+GRU regression.
    Gru(GruNet),
    /// CNN+FC classification of the nearest landmark (AMID).
    Landmarks(FcNet),
}

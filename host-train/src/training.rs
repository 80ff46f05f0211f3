//! Loading a config's recordings, and training.

use anyhow::{Context, Result};

use crate::config::Config;
use crate::import::{self, Format, OwnedTrace};

/// The training and test traces of a config, imported in memory (one origin
/// for both, so that they share a frame).
///
/// # Errors
/// The split's or the importer's.
pub fn load_split(cfg: &Config) -> Result<(Vec<OwnedTrace>, Vec<OwnedTrace>)> {
    if cfg.data.format == "sim" && cfg.data.sim.as_deref() == Some("robots") {
        let sim = crate::sim::simulate(&crate::sim::Config {
            seed: cfg.data.seed.unwrap_or(1),
            shared_route: true,
            ..Default::default()
        });
        let (mut train, mut test) = (Vec::new(), Vec::new());
        for t in sim.traces {
            match t.recording.as_str() {
                "robot00-rep01" | "robot00-rep02" => train.push(t),
                "robot01-rep03" => test.push(t),
                _ => {}
            }
        }
        return Ok((train, test));
    }
    if cfg.data.format == "sim" {
        let sim = crate::sim::simulate(&crate::sim::Config {
            seed: cfg.data.seed.unwrap_or(1),
            ..Default::default()
        });
        let walks: Vec<OwnedTrace> = sim
            .traces
            .into_iter()
            .filter(|t| t.recording.starts_with("walk"))
            .collect();
        // The last pass over each route is the test.
        let (test, train): (Vec<_>, Vec<_>) = walks
            .into_iter()
            .partition(|t| t.recording.ends_with("rep03"));
        return Ok((train, test));
    }
    let format: Format = cfg.data.format.parse()?;
    let (train, test) = cfg.split()?;
    let opts = import::Options {
        rate: cfg.data.rate,
        ..Default::default()
    };
    let parse = |paths: &[std::path::PathBuf]| -> Result<Vec<import::Recording>> {
        paths
            .iter()
            .map(|p| import::parse(format, p, &opts))
            .collect()
    };
    let (tr, te) = (parse(&train)?, parse(&test)?);
    let origin = tr.iter().chain(&te).find_map(|r| r.default_origin());
    let to_traces = |recs: Vec<import::Recording>| -> Result<Vec<OwnedTrace>> {
        recs.into_iter()
            .map(|r| {
                r.to_trace(cfg.data.rate, origin)
                    .with_context(|| r.name.clone())
            })
            .collect()
    };
    Ok((to_traces(tr)?, to_traces(te)?))
}

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::dataset::{Dataset, LevelNorm, WindowSpec};
use crate::eval::Errors;
use crate::model::{FcNet, GruNet, InputShape, ModelConfig, ModelKind};
use crate::sim::rng::Rng;

/// How to train.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Passes over the training windows.
    pub epochs: usize,
    /// Windows (FC) or sequences (GRU) per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// `mse`, `mae` or `huber`.
    pub loss: String,
    /// Seed of initialisation, shuffling and noise.
    pub seed: u64,
    /// Probability of feeding the true previous position while training (GRU).
    pub p_teach: f64,
    /// Standard deviation of the start position's noise, metres (GRU; the
    /// paper's stand-in for a Wi-Fi fix).
    pub start_noise_m: f64,
    /// Standard deviation of an offset added to all previous positions of a
    /// training sequence, metres (GRU): it stands for the drift the model
    /// meets when it runs on its own predictions, and teaches it to correct
    /// towards what the field says. One sequence in five gets four times as much.
    #[serde(default = "default_prev_noise")]
    pub prev_noise_m: f64,
    /// Add every training trace walked backwards (data augmentation).
    #[serde(default)]
    pub reverse: bool,
}

fn default_prev_noise() -> f64 {
    2.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 30,
            batch: 32,
            lr: 1e-3,
            loss: "mse".into(),
            seed: 1,
            p_teach: 0.5,
            start_noise_m: 3.0,
            prev_noise_m: default_prev_noise(),
            reverse: false,
        }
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
    fn norm(&self, p: [f32; 2]) -> [f32; 2] {
        [
            (p[0] - self.pos_mean[0]) / self.pos_scale,
            (p[1] - self.pos_mean[1]) / self.pos_scale,
        ]
    }
    fn denorm(&self, p: [f32; 2]) -> [f32; 2] {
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

fn loss_of(kind: &str, pred: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    let d = pred - target;
    match kind {
        "mae" => d.abs().mean(),
        "huber" => {
            // delta = 1 (in standardised units)
            let a = d.abs();
            let quad = a.clone().clamp_max(1.0);
            (quad.clone().powf_scalar(2.0).mul_scalar(0.5) + (a - quad)).mean()
        }
        _ => d.powf_scalar(2.0).mean(),
    }
}

fn to_vec2(t: Tensor<2>) -> Vec<[f32; 2]> {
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

/// The result of a training run.
pub struct Outcome {
    /// The network (in evaluation mode).
    pub net: Trained,
    /// Its metadata.
    pub meta: ModelMeta,
    /// Seconds spent training.
    pub seconds: f64,
}

/// Predictions in the deployable mode: only each trace's start is known
/// (with noise); every later step runs on the model's own predictions. With
/// `restart_from_truth` the previous positions are the true ones instead: a
/// diagnostic only, never a result.
pub fn predict(
    net: &Trained,
    meta: &ModelMeta,
    ds: &Dataset,
    start_noise_m: f64,
    seed: u64,
    restart_from_truth: bool,
    device: &Device,
) -> Vec<[f32; 2]> {
    let mut out = vec![[0.0f32; 2]; ds.windows.len()];
    match net {
        Trained::Fc(n) => {
            let all: Vec<usize> = (0..ds.windows.len()).collect();
            for chunk in all.chunks(256) {
                let (im, lv) = inputs(ds, chunk, meta, device);
                for (i, p) in chunk.iter().zip(to_vec2(n.forward(im, lv))) {
                    out[*i] = meta.denorm(p);
                }
            }
        }
        Trained::Landmarks(n) => {
            let all: Vec<usize> = (0..ds.windows.len()).collect();
            for chunk in all.chunks(256) {
                let (im, lv) = inputs(ds, chunk, meta, device);
                let classes = n.forward(im, lv).argmax(1).into_data();
                let classes: Vec<i64> = classes
                    .convert::<i64>()
                    .try_to_vec::<i64>()
                    .expect("int tensor");
                for (i, c) in chunk.iter().zip(classes) {
                    out[*i] = meta.landmarks[c as usize];
                }
            }
        }
        Trained::Gru(n) => {
            return predict_gru_with(
                n,
                meta,
                ds,
                start_noise_m,
                seed,
                restart_from_truth,
                device,
                |_, _, p| p,
            );
        }
    }
    out
}

/// Each trace's start in the deployable mode: its first window's true
/// position plus Gaussian noise, two draws per trace with windows, in
/// order, from `seed` (`None` for a trace without windows). The GRU and the
/// path filter start from these, so both see the same starts.
pub fn noisy_starts(ds: &Dataset, start_noise_m: f64, seed: u64) -> Vec<Option<[f32; 2]>> {
    let mut rng = Rng::new(seed ^ 0x5eed);
    ds.traces
        .iter()
        .map(|tw| {
            let t0 = ds.windows[*tw.windows.first()?].target;
            Some([
                t0[0] + (rng.normal() * start_noise_m) as f32,
                t0[1] + (rng.normal() * start_noise_m) as f32,
            ])
        })
        .collect()
}

/// The GRU's deployable loop, with `feedback(trace, step, p)` turning the
/// network's prediction `p` at a trace's window `step` into the position
/// reported and fed back at the next step (the plain model returns `p`; the
/// path filter fuses it with its belief). `trace` indexes `ds.traces`; each
/// trace starts at its [`noisy_starts`] position.
#[allow(clippy::too_many_arguments)]
pub fn predict_gru_with(
    n: &GruNet,
    meta: &ModelMeta,
    ds: &Dataset,
    start_noise_m: f64,
    seed: u64,
    restart_from_truth: bool,
    device: &Device,
    mut feedback: impl FnMut(usize, usize, [f32; 2]) -> [f32; 2],
) -> Vec<[f32; 2]> {
    let mut out = vec![[0.0f32; 2]; ds.windows.len()];
    let starts = noisy_starts(ds, start_noise_m, seed);
    for ((ti, tw), start) in ds.traces.iter().enumerate().zip(starts) {
        let idx = &tw.windows;
        let Some(start) = start else {
            continue;
        };
        let (im, lv) = inputs(ds, idx, meta, device);
        let emb = n.encoder.forward(im, lv); // [T, E]
        let e = meta.model.embedding;
        let mut preds: Vec<[f32; 2]> = Vec::with_capacity(idx.len());
        for t in 0..idx.len() {
            let k = (t + 1).min(meta.model.max_steps);
            let first = t + 1 - k;
            let mut prev = Vec::with_capacity(k * 2);
            for j in first..=t {
                let p = if j == 0 {
                    start
                } else if restart_from_truth {
                    ds.windows[idx[j - 1]].target
                } else {
                    preds[j - 1]
                };
                prev.extend(meta.norm(p));
                prev.extend_from_slice(&ds.windows[idx[j]].cues[..meta.shape.cues]);
            }
            let seq = emb.clone().narrow(0, first, k).reshape([1, k, e]);
            let prev =
                Tensor::<3>::from_data(TensorData::new(prev, [1, k, 2 + meta.shape.cues]), device);
            let p = meta.denorm(to_vec2(n.forward_embedded(seq, prev))[0]);
            preds.push(feedback(ti, t, p));
        }
        for (i, p) in idx.iter().zip(preds) {
            out[*i] = p;
        }
    }
    out
}

/// Trains a network on `train`, reporting progress; `test` is only used for
/// the per-epoch validation line.
///
/// # Errors
/// An unknown model kind or loss.
#[allow(clippy::too_many_arguments)]
pub fn train(
    model: &ModelConfig,
    tc: &TrainConfig,
    spec: &WindowSpec,
    levels: bool,
    motion: bool,
    train: &Dataset,
    test: &Dataset,
    progress: bool,
    checkpoint: Option<&std::path::Path>,
    resume: bool,
    landmarks: &[[f32; 2]],
) -> Result<Outcome> {
    anyhow::ensure!(
        ["mse", "mae", "huber"].contains(&tc.loss.as_str()),
        "train.loss = {:?}: expected mse, mae or huber",
        tc.loss
    );
    anyhow::ensure!(
        train.windows.len() > 1,
        "no training windows with ground truth"
    );
    let start = std::time::Instant::now();
    let f = &spec.features;
    let shape = InputShape {
        channels: if f.transforms.is_empty() {
            0
        } else {
            f.channels()
        },
        size: f.image_size,
        levels: if levels {
            crate::dataset::LEVELS.len() * f.image_size
        } else {
            0
        },
        cues: if motion && model.kind == ModelKind::Gru {
            magloc_shared::motion::CUES
        } else {
            0
        },
    };
    let n = train.windows.len() as f32;
    let mean = train.windows.iter().fold([0.0f32; 2], |a, w| {
        [a[0] + w.target[0] / n, a[1] + w.target[1] / n]
    });
    let var = train
        .windows
        .iter()
        .map(|w| (w.target[0] - mean[0]).powi(2) + (w.target[1] - mean[1]).powi(2))
        .sum::<f32>()
        / (2.0 * n);
    let meta = ModelMeta {
        model: model.clone(),
        shape,
        level_norm: levels.then(|| crate::dataset::fit_level_norm(train, f.image_size)),
        pos_mean: mean,
        pos_scale: var.sqrt().max(1e-3),
        landmarks: landmarks.to_vec(),
    };
    let classify = model.kind == ModelKind::Landmarks;
    anyhow::ensure!(
        !classify || landmarks.len() >= 2,
        "fewer than 2 landmarks found in the training traces"
    );
    let wrap = |n: FcNet| {
        if classify {
            Trained::Landmarks(n)
        } else {
            Trained::Fc(n)
        }
    };
    let device = Device::default().autodiff();
    device.seed(tc.seed);
    let mut rng = Rng::new(tc.seed);
    let mut opt = AdamConfig::new().init();
    let bar = progress.then(|| {
        let b = indicatif::ProgressBar::new(tc.epochs as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] epoch {pos}/{len} {msg} eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b.set_prefix(model.kind.name());
        b
    });
    let net = match model.kind {
        ModelKind::Fc | ModelKind::Landmarks => {
            let outputs = if classify { landmarks.len() } else { 2 };
            let mut net = FcNet::new(model, shape, outputs, &device);
            let mut order: Vec<usize> = (0..train.windows.len()).collect();
            let mut first = 0;
            if let Some(ck) = Checkpoint::resume(checkpoint, resume)? {
                let st = ck.restore(&mut net, &mut opt, &mut rng, &bar)?;
                order = st.order;
                first = st.epoch;
            }
            for epoch in first..tc.epochs {
                shuffle(&mut order, &mut rng);
                let mut total = 0.0;
                for chunk in order.chunks(tc.batch) {
                    let (im, lv) = inputs(train, chunk, &meta, &device);
                    let out = net.forward(im, lv);
                    let loss = if classify {
                        // Cross-entropy against the nearest landmark.
                        let mut onehot = vec![0.0f32; chunk.len() * outputs];
                        for (r, &i) in chunk.iter().enumerate() {
                            onehot[r * outputs
                                + crate::landmarks::nearest(landmarks, train.windows[i].target)] =
                                1.0;
                        }
                        let onehot = Tensor::<2>::from_data(
                            TensorData::new(onehot, [chunk.len(), outputs]),
                            &device,
                        );
                        (burn::tensor::activation::log_softmax(out, 1) * onehot)
                            .sum_dim(1)
                            .mean()
                            .neg()
                    } else {
                        let tg: Vec<f32> = chunk
                            .iter()
                            .flat_map(|&i| meta.norm(train.windows[i].target))
                            .collect();
                        let tg =
                            Tensor::<2>::from_data(TensorData::new(tg, [chunk.len(), 2]), &device);
                        loss_of(&tc.loss, out, tg)
                    };
                    total += loss.clone().into_data().try_to_vec::<f32>().unwrap()[0] as f64
                        * chunk.len() as f64;
                    let grads = GradientsParams::from_grads(loss.backward(), &net);
                    net = opt.step(tc.lr, net, grads);
                }
                report(&bar, epoch, total / order.len() as f64, || {
                    validation_mean(
                        &wrap(net.valid()),
                        &meta,
                        test,
                        0.0,
                        tc.seed,
                        &device.clone().inner(),
                    )
                });
                if let Some(dir) = checkpoint {
                    let state = CheckpointState {
                        epoch: epoch + 1,
                        rng: rng.state(),
                        order: order.clone(),
                        ends: Vec::new(),
                        cache: Vec::new(),
                    };
                    Checkpoint::save(dir, net.clone().into_record(), &opt, &state)?;
                }
            }
            wrap(net.valid())
        }
        ModelKind::Gru => {
            let mut net = GruNet::new(model, shape, &device);
            // Last epoch's prediction for every training window: fed back as the
            // previous position when teacher forcing is not drawn.
            let mut cache: Vec<[f32; 2]> = train
                .windows
                .iter()
                .map(|w| {
                    [
                        w.target[0] + (rng.normal() * tc.start_noise_m) as f32,
                        w.target[1] + (rng.normal() * tc.start_noise_m) as f32,
                    ]
                })
                .collect();
            // (trace, position in trace) of every sequence end.
            let mut ends: Vec<(usize, usize)> = Vec::new();
            for (ti, tw) in train.traces.iter().enumerate() {
                for t in 0..tw.windows.len() {
                    ends.push((ti, t));
                }
            }
            let mut first = 0;
            if let Some(ck) = Checkpoint::resume(checkpoint, resume)? {
                let st = ck.restore(&mut net, &mut opt, &mut rng, &bar)?;
                ends = st.ends;
                cache = st.cache;
                first = st.epoch;
            }
            for epoch in first..tc.epochs {
                // Bucket by sequence length so that a batch has one length.
                shuffle(&mut ends, &mut rng);
                let mut buckets: std::collections::BTreeMap<usize, Vec<(usize, usize)>> =
                    Default::default();
                for &(ti, t) in &ends {
                    buckets
                        .entry((t + 1).min(model.max_steps))
                        .or_default()
                        .push((ti, t));
                }
                let mut batches: Vec<(usize, Vec<(usize, usize)>)> = Vec::new();
                for (k, b) in buckets {
                    for c in b.chunks(tc.batch) {
                        batches.push((k, c.to_vec()));
                    }
                }
                shuffle(&mut batches, &mut rng);
                let starts: Vec<[f32; 2]> = train
                    .traces
                    .iter()
                    .map(|tw| {
                        let t0 = tw
                            .windows
                            .first()
                            .map(|&i| train.windows[i].target)
                            .unwrap_or([0.0; 2]);
                        [
                            t0[0] + (rng.normal() * tc.start_noise_m) as f32,
                            t0[1] + (rng.normal() * tc.start_noise_m) as f32,
                        ]
                    })
                    .collect();
                let mut total = 0.0;
                for (k, batch) in &batches {
                    let k = *k;
                    let mut idx = Vec::with_capacity(batch.len() * k);
                    let mut prev = Vec::with_capacity(batch.len() * k * 2);
                    let mut tg = Vec::with_capacity(batch.len() * 2);
                    for &(ti, t) in batch {
                        let w = &train.traces[ti].windows;
                        let scale = if rng.uniform() < 0.2 { 4.0 } else { 1.0 } * tc.prev_noise_m;
                        let offset = [(rng.normal() * scale) as f32, (rng.normal() * scale) as f32];
                        for j in (t + 1 - k)..=t {
                            idx.push(w[j]);
                            let p = if j == 0 {
                                starts[ti]
                            } else {
                                let p = if rng.uniform() < tc.p_teach {
                                    train.windows[w[j - 1]].target
                                } else {
                                    cache[w[j - 1]]
                                };
                                [p[0] + offset[0], p[1] + offset[1]]
                            };
                            prev.extend(meta.norm(p));
                            prev.extend_from_slice(&train.windows[w[j]].cues[..meta.shape.cues]);
                        }
                        tg.extend(meta.norm(train.windows[w[t]].target));
                    }
                    let (im, lv) = inputs(train, &idx, &meta, &device);
                    let emb =
                        net.encoder
                            .forward(im, lv)
                            .reshape([batch.len(), k, model.embedding]);
                    let prev = Tensor::<3>::from_data(
                        TensorData::new(prev, [batch.len(), k, 2 + meta.shape.cues]),
                        &device,
                    );
                    let tg = Tensor::<2>::from_data(TensorData::new(tg, [batch.len(), 2]), &device);
                    let pred = net.forward_embedded(emb, prev);
                    for (&(ti, t), p) in batch.iter().zip(to_vec2(pred.clone().detach())) {
                        cache[train.traces[ti].windows[t]] = meta.denorm(p);
                    }
                    let loss = loss_of(&tc.loss, pred, tg);
                    total += loss.clone().into_data().try_to_vec::<f32>().unwrap()[0] as f64
                        * batch.len() as f64;
                    let grads = GradientsParams::from_grads(loss.backward(), &net);
                    net = opt.step(tc.lr, net, grads);
                }
                report(&bar, epoch, total / ends.len() as f64, || {
                    validation_mean(
                        &Trained::Gru(net.valid()),
                        &meta,
                        test,
                        tc.start_noise_m,
                        tc.seed,
                        &device.clone().inner(),
                    )
                });
                if let Some(dir) = checkpoint {
                    let state = CheckpointState {
                        epoch: epoch + 1,
                        rng: rng.state(),
                        order: Vec::new(),
                        ends: ends.clone(),
                        cache: cache.clone(),
                    };
                    Checkpoint::save(dir, net.clone().into_record(), &opt, &state)?;
                }
            }
            Trained::Gru(net.valid())
        }
    };
    if let Some(b) = bar {
        b.finish();
    }
    Ok(Outcome {
        net,
        meta,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The deployable mean error on `test`, for the per-epoch progress line.
fn validation_mean(
    net: &Trained,
    meta: &ModelMeta,
    test: &Dataset,
    start_noise_m: f64,
    seed: u64,
    device: &Device,
) -> f64 {
    let p = predict(net, meta, test, start_noise_m, seed, false, device);
    Errors::of(
        &p,
        &test.windows.iter().map(|w| w.target).collect::<Vec<_>>(),
    )
    .mean
}

fn report(
    bar: &Option<indicatif::ProgressBar>,
    epoch: usize,
    loss: f64,
    validate: impl FnOnce() -> f64,
) {
    let val = validate();
    match bar {
        // A bar on a terminal; a line per epoch otherwise (a log, a pipe).
        Some(b) if !b.is_hidden() => {
            b.set_message(format!("loss {loss:.4} val mean {val:.2} m"));
            b.inc(1);
        }
        _ => eprintln!(
            "epoch {}: loss {loss:.4}, validation mean error {val:.2} m",
            epoch + 1
        ),
    }
}

fn shuffle<T>(v: &mut [T], rng: &mut Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.below(i + 1);
        v.swap(i, j);
    }
}

/// What a checkpoint holds besides the weights and the optimizer.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CheckpointState {
    /// Epochs completed.
    epoch: usize,
    /// The shuffling/noise generator.
    rng: u64,
    /// FC: the window order (shuffled in place every epoch).
    order: Vec<usize>,
    /// GRU: the sequence ends (shuffled in place every epoch).
    ends: Vec<(usize, usize)>,
    /// GRU: the last epoch's predictions.
    cache: Vec<[f32; 2]>,
}

/// A checkpoint directory: `model.bpk`, `optim.bin`, `state.json`, written
/// into `checkpoint.new` and swapped in whole, so an interruption leaves the
/// previous checkpoint intact.
struct Checkpoint {
    record: burn::store::ModuleRecord,
    optim: burn::tensor::Bytes,
    state: CheckpointState,
}

impl Checkpoint {
    fn save(
        dir: &std::path::Path,
        record: burn::store::ModuleRecord,
        opt: &burn::optim::ModuleOptimizer,
        state: &CheckpointState,
    ) -> Result<()> {
        let new = dir.with_extension("new");
        let old = dir.with_extension("old");
        let _ = std::fs::remove_dir_all(&new);
        std::fs::create_dir_all(&new).with_context(|| format!("creating {}", new.display()))?;
        record
            .save(new.join("model.bpk"))
            .map_err(|e| anyhow::anyhow!("writing checkpoint: {e:?}"))?;
        let bytes = opt
            .into_bytes()
            .map_err(|e| anyhow::anyhow!("checkpoint optimizer: {e:?}"))?;
        std::fs::write(new.join("optim.bin"), &bytes[..])
            .with_context(|| format!("writing {}", new.display()))?;
        std::fs::write(new.join("state.json"), serde_json::to_vec(state)?)
            .with_context(|| format!("writing {}", new.display()))?;
        let _ = std::fs::remove_dir_all(&old);
        if dir.exists() {
            std::fs::rename(dir, &old).with_context(|| format!("replacing {}", dir.display()))?;
        }
        std::fs::rename(&new, dir).with_context(|| format!("replacing {}", dir.display()))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    /// Puts the weights, the optimizer's state and the generator back, moves
    /// the progress bar to the epoch reached; returns the rest of the state.
    fn restore<M: Module>(
        self,
        net: &mut M,
        opt: &mut burn::optim::ModuleOptimizer,
        rng: &mut Rng,
        bar: &Option<indicatif::ProgressBar>,
    ) -> Result<CheckpointState> {
        *net = net.clone().load_record(self.record);
        *opt = std::mem::replace(opt, AdamConfig::new().init())
            .from_bytes(self.optim)
            .map_err(|e| anyhow::anyhow!("checkpoint optimizer: {e:?}"))?;
        *rng = Rng::from_state(self.state.rng);
        if let Some(b) = bar {
            b.set_position(self.state.epoch as u64);
        }
        Ok(self.state)
    }

    /// The checkpoint to resume from: `dir`, or its `.old` copy when an
    /// interruption fell between the two renames of [`Checkpoint::save`].
    fn resume(dir: Option<&std::path::Path>, resume: bool) -> Result<Option<Self>> {
        let Some(dir) = dir.filter(|_| resume) else {
            return Ok(None);
        };
        let dir = if dir.join("state.json").exists() {
            dir.to_path_buf()
        } else {
            dir.with_extension("old")
        };
        if !dir.join("state.json").exists() {
            return Ok(None);
        }
        let state: CheckpointState =
            serde_json::from_slice(&std::fs::read(dir.join("state.json"))?)
                .with_context(|| format!("parsing {}", dir.join("state.json").display()))?;
        let record = burn::store::ModuleRecord::load(dir.join("model.bpk"))
            .map_err(|e| anyhow::anyhow!("reading {}: {e:?}", dir.display()))?;
        let optim = burn::tensor::Bytes::from_bytes_vec(
            std::fs::read(dir.join("optim.bin"))
                .with_context(|| format!("reading {}", dir.display()))?,
        );
        Ok(Some(Checkpoint {
            record,
            optim,
            state,
        }))
    }
}

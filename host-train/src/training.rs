//! Training: the FC, landmark and GRU loops, their losses, the validation
//! during training and the checkpoints they write.

use anyhow::Result;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};

use crate::checkpoint::{Checkpoint, CheckpointState};
use crate::config::TrainConfig;
use crate::dataset::{Dataset, WindowSpec};
use crate::eval::Errors;
use crate::inference::{predict, Deploy};
use crate::model::{
    inputs, to_vec2, FcNet, GruNet, InputShape, ModelConfig, ModelKind, ModelMeta, Trained,
};
use crate::sim::rng::Rng;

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

/// The result of a training run.
pub struct Outcome {
    /// The network (in evaluation mode).
    pub net: Trained,
    /// Its metadata.
    pub meta: ModelMeta,
    /// Seconds spent training.
    pub seconds: f64,
}

/// A batch's loss, or an error when it is not finite (the weights
/// diverged, or were resumed from a checkpoint that holds non-finite ones):
/// training stops there, before the optimizer steps and before anything is
/// saved.
fn finite_loss(loss: &Tensor<1>, epoch: usize) -> Result<f64> {
    let v = loss
        .clone()
        .into_data()
        .try_to_vec::<f32>()
        .map_err(|e| anyhow::anyhow!("reading the loss: {e:?}"))?[0];
    anyhow::ensure!(
        v.is_finite(),
        "epoch {}: the training loss is {v} (the weights diverged: a smaller train.lr, or a checkpoint with non-finite weights); training stopped, nothing saved",
        epoch + 1
    );
    Ok(v as f64)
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
            magloc_shared::pipeline::motion::CUES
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
    // What a checkpoint of this run must be of to be resumed.
    let run = {
        let mut t = tc.clone();
        t.epochs = 0;
        crate::checkpoint::run_of(&[
            ("model", serde_json::to_value(model)?),
            ("shape", serde_json::to_value(shape)?),
            ("features", serde_json::to_value(f)?),
            ("train", serde_json::to_value(&t)?),
            ("windows", train.windows.len().into()),
        ])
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
    let validation = Validation {
        meta: &meta,
        test,
        seed: tc.seed,
        device: device.clone().inner(),
    };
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
            if let Some(ck) = Checkpoint::resume(checkpoint, resume, &run)? {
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
                    total += finite_loss(&loss, epoch)? * chunk.len() as f64;
                    let grads = GradientsParams::from_grads(loss.backward(), &net);
                    net = opt.step(tc.lr, net, grads);
                }
                report(&bar, epoch, total / order.len() as f64, || {
                    validation.mean(&wrap(net.valid()), 0.0)
                });
                if let Some(dir) = checkpoint {
                    let state = CheckpointState {
                        run: Some(run.clone()),
                        ..CheckpointState::fc(epoch + 1, rng.state(), &order)
                    };
                    Checkpoint::save(dir, net.clone().into_record(), &opt, &state)?;
                }
            }
            wrap(net.valid())
        }
        ModelKind::Gru if model.carry => {
            let mut net = GruNet::new(model, shape, &device);
            let mut carried = Carried::new(train, &meta, tc, &mut rng);
            let mut first = 0;
            if let Some(ck) = Checkpoint::resume(checkpoint, resume, &run)? {
                let st = ck.restore(&mut net, &mut opt, &mut rng, &bar)?;
                anyhow::ensure!(
                    st.cache.len() == carried.cache.len()
                        && st.states.len() == carried.states.len(),
                    "the checkpoint is not a carried GRU's of these training windows"
                );
                carried.cache = st.cache;
                carried.states = st.states;
                first = st.epoch;
            }
            for epoch in first..tc.epochs {
                carried.refresh(&net.valid(), &validation.device, &mut rng);
                let mut total = 0.0;
                for (k, batch) in carried.batches(tc, &mut rng) {
                    let (loss, n) = carried.step(&net, k, &batch, &device, &mut rng);
                    total += finite_loss(&loss, epoch)? * n as f64;
                    let grads = GradientsParams::from_grads(loss.backward(), &net);
                    net = opt.step(tc.lr, net, grads);
                }
                report(&bar, epoch, total / train.windows.len() as f64, || {
                    validation.mean(&Trained::Gru(net.valid()), tc.start_noise_m)
                });
                if let Some(dir) = checkpoint {
                    let state = CheckpointState {
                        run: Some(run.clone()),
                        ..CheckpointState::carried(
                            epoch + 1,
                            rng.state(),
                            &carried.cache,
                            &carried.states,
                        )
                    };
                    Checkpoint::save(dir, net.clone().into_record(), &opt, &state)?;
                }
            }
            Trained::Gru(net.valid())
        }
        ModelKind::Gru => {
            let mut net = GruNet::new(model, shape, &device);
            // Last epoch's prediction for every training window: fed back as the
            // previous position when teacher forcing is not drawn.
            let mut cache = noisy_targets(train, tc.start_noise_m, &mut rng);
            // (trace, position in trace) of every sequence end.
            let mut ends: Vec<(usize, usize)> = Vec::new();
            for (ti, tw) in train.traces.iter().enumerate() {
                for t in 0..tw.windows.len() {
                    ends.push((ti, t));
                }
            }
            let mut first = 0;
            if let Some(ck) = Checkpoint::resume(checkpoint, resume, &run)? {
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
                        rng.around(t0, tc.start_noise_m)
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
                        let fed = Fed {
                            train,
                            walk: w,
                            start: starts[ti],
                            offset: sequence_offset(tc.prev_noise_m, &mut rng),
                            p_teach: tc.p_teach,
                            cache: &cache,
                        };
                        for (j, &wi) in w.iter().enumerate().take(t + 1).skip(t + 1 - k) {
                            idx.push(wi);
                            prev.extend(meta.norm(fed.at(j, &mut rng)));
                            prev.extend_from_slice(&train.windows[wi].cues[..meta.shape.cues]);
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
                    total += finite_loss(&loss, epoch)? * batch.len() as f64;
                    let grads = GradientsParams::from_grads(loss.backward(), &net);
                    net = opt.step(tc.lr, net, grads);
                }
                report(&bar, epoch, total / ends.len() as f64, || {
                    validation.mean(&Trained::Gru(net.valid()), tc.start_noise_m)
                });
                if let Some(dir) = checkpoint {
                    let state = CheckpointState {
                        run: Some(run.clone()),
                        ..CheckpointState::gru(epoch + 1, rng.state(), &ends, &cache)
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

/// A training sequence's offset on all its previous positions (beyond the
/// paper: the drift the model meets when it runs on its own predictions):
/// Gaussian, of `prev_noise_m`, four times that for one sequence in five.
fn sequence_offset(prev_noise_m: f64, rng: &mut Rng) -> [f32; 2] {
    let scale = if rng.uniform() < 0.2 { 4.0 } else { 1.0 } * prev_noise_m;
    [(rng.normal() * scale) as f32, (rng.normal() * scale) as f32]
}

/// What a GRU in training is fed as the previous position, along one walk.
struct Fed<'a> {
    train: &'a Dataset,
    /// The walk's windows.
    walk: &'a [usize],
    /// Its noisy start.
    start: [f32; 2],
    /// The sequence's [`sequence_offset`].
    offset: [f32; 2],
    p_teach: f64,
    /// Each training window's last prediction.
    cache: &'a [[f32; 2]],
}

impl Fed<'_> {
    /// At the walk's window `j`: the start at its first; else the truth
    /// before it (teacher forcing, `p_teach`) or the last prediction there,
    /// with the offset.
    fn at(&self, j: usize, rng: &mut Rng) -> [f32; 2] {
        if j == 0 {
            return self.start;
        }
        let before = self.walk[j - 1];
        let p = if rng.uniform() < self.p_teach {
            self.train.windows[before].target
        } else {
            self.cache[before]
        };
        [p[0] + self.offset[0], p[1] + self.offset[1]]
    }
}

/// Every training window's target with [`noisy`] noise: the GRU's first
/// cache of predictions.
fn noisy_targets(train: &Dataset, sigma_m: f64, rng: &mut Rng) -> Vec<[f32; 2]> {
    train
        .windows
        .iter()
        .map(|w| rng.around(w.target, sigma_m))
        .collect()
}

/// The carried GRU's training: every epoch, each training walk is cut into
/// sequences of `max_steps` windows at a random phase, and each sequence
/// starts from the states the last epoch left after the window before it
/// (zero at a walk's start), so that the network learns to run on from its
/// own state as the board does; the loss is over every step. The previous
/// position fed at each step is the truth (teacher forcing, `p_teach`) or the
/// last epoch's prediction, with a per-sequence offset of `prev_noise_m`;
/// a walk's first window gets its noisy start.
struct Carried<'a> {
    train: &'a Dataset,
    meta: &'a ModelMeta,
    /// Each training window's last prediction, metres.
    cache: Vec<[f32; 2]>,
    /// Each training window's states after it: layer 1, then layer 2.
    states: Vec<f32>,
    hidden: usize,
    p_teach: f64,
    prev_noise_m: f64,
    start_noise_m: f64,
    loss: String,
}

impl<'a> Carried<'a> {
    fn new(train: &'a Dataset, meta: &'a ModelMeta, tc: &TrainConfig, rng: &mut Rng) -> Self {
        let hidden = meta.model.hidden;
        let cache = noisy_targets(train, tc.start_noise_m, rng);
        Carried {
            train,
            meta,
            cache,
            states: vec![0.0; train.windows.len() * 2 * hidden],
            hidden,
            p_teach: tc.p_teach,
            prev_noise_m: tc.prev_noise_m,
            start_noise_m: tc.start_noise_m,
            loss: tc.loss.clone(),
        }
    }

    /// The caches as the board would leave them: each training walk run
    /// through `net` as deployed (from a noisy start, its own predictions
    /// fed back, the state carried), so that a sequence starts from a state
    /// the network reaches on its own, not one teacher forcing led it to.
    fn refresh(&mut self, net: &GruNet, device: &Device, rng: &mut Rng) {
        let (meta, train, h) = (self.meta, self.train, self.hidden);
        let (e, cues) = (meta.model.embedding, meta.shape.cues);
        for tw in &train.traces {
            let idx = &tw.windows;
            let Some(&w0) = idx.first() else {
                continue;
            };
            let (im, lv) = inputs(train, idx, meta, device);
            let emb = net.encoder.forward(im, lv);
            let mut p = rng.around(train.windows[w0].target, self.start_noise_m);
            let mut state: Option<[Tensor<2>; 2]> = None;
            for (t, &wi) in idx.iter().enumerate() {
                let mut prev = meta.norm(p).to_vec();
                prev.extend_from_slice(&train.windows[wi].cues[..cues]);
                let prev = Tensor::<3>::from_data(TensorData::new(prev, [1, 1, 2 + cues]), device);
                let seq = emb.clone().narrow(0, t, 1).reshape([1, 1, e]);
                let (out, h1, h2) = net.forward_carried(seq, prev, state.take());
                let (h1, h2) = (h1.reshape([1, h]), h2.reshape([1, h]));
                let at = wi * 2 * h;
                for (r, t) in [(at, &h1), (at + h, &h2)] {
                    let v = t
                        .clone()
                        .into_data()
                        .try_to_vec::<f32>()
                        .expect("f32 tensor");
                    self.states[r..r + h].copy_from_slice(&v);
                }
                p = meta.denorm(to_vec2(out.reshape([1, 2]))[0]);
                self.cache[wi] = p;
                state = Some([h1, h2]);
            }
        }
    }

    /// This epoch's batches: `(length, [(trace, first window, noisy
    /// start)])`, one length a batch, in random order.
    #[allow(clippy::type_complexity)]
    fn batches(
        &self,
        tc: &TrainConfig,
        rng: &mut Rng,
    ) -> Vec<(usize, Vec<(usize, usize, [f32; 2])>)> {
        let l = self.meta.model.max_steps.max(1);
        let mut buckets: std::collections::BTreeMap<usize, Vec<(usize, usize, [f32; 2])>> =
            Default::default();
        for (ti, tw) in self.train.traces.iter().enumerate() {
            let n = tw.windows.len();
            let Some(&w0) = tw.windows.first() else {
                continue;
            };
            let start = rng.around(self.train.windows[w0].target, self.start_noise_m);
            let phase = (rng.uniform() * l as f64) as usize % l;
            let mut a = 0;
            let mut b = if phase == 0 { l } else { phase };
            while a < n {
                let e = b.min(n);
                buckets.entry(e - a).or_default().push((ti, a, start));
                a = e;
                b = e + l;
            }
        }
        let mut batches = Vec::new();
        for (k, mut v) in buckets {
            shuffle(&mut v, rng);
            for c in v.chunks(tc.batch.max(1)) {
                batches.push((k, c.to_vec()));
            }
        }
        shuffle(&mut batches, rng);
        batches
    }

    /// The loss of one batch of sequences of `k` windows (and how many
    /// windows it covers); the caches take the batch's predictions and
    /// states.
    fn step(
        &mut self,
        net: &GruNet,
        k: usize,
        batch: &[(usize, usize, [f32; 2])],
        device: &Device,
        rng: &mut Rng,
    ) -> (Tensor<1>, usize) {
        let (meta, train, h) = (self.meta, self.train, self.hidden);
        let cues = meta.shape.cues;
        let b = batch.len();
        let mut idx = Vec::with_capacity(b * k);
        let mut prev = Vec::with_capacity(b * k * (2 + cues));
        let mut tg = Vec::with_capacity(b * k * 2);
        let mut s1 = Vec::with_capacity(b * h);
        let mut s2 = Vec::with_capacity(b * h);
        for &(ti, a, start) in batch {
            let w = &train.traces[ti].windows;
            let fed = Fed {
                train,
                walk: w,
                start,
                offset: sequence_offset(self.prev_noise_m, rng),
                p_teach: self.p_teach,
                cache: &self.cache,
            };
            for (j, &wi) in w.iter().enumerate().skip(a).take(k) {
                idx.push(wi);
                prev.extend(meta.norm(fed.at(j, rng)));
                prev.extend_from_slice(&train.windows[wi].cues[..cues]);
                tg.extend(meta.norm(train.windows[wi].target));
            }
            if a == 0 {
                s1.extend(std::iter::repeat_n(0.0, h));
                s2.extend(std::iter::repeat_n(0.0, h));
            } else {
                let at = w[a - 1] * 2 * h;
                s1.extend_from_slice(&self.states[at..at + h]);
                s2.extend_from_slice(&self.states[at + h..at + 2 * h]);
            }
        }
        let (im, lv) = inputs(train, &idx, meta, device);
        let emb = net
            .encoder
            .forward(im, lv)
            .reshape([b, k, meta.model.embedding]);
        let prev = Tensor::<3>::from_data(TensorData::new(prev, [b, k, 2 + cues]), device);
        let state = [
            Tensor::<2>::from_data(TensorData::new(s1, [b, h]), device),
            Tensor::<2>::from_data(TensorData::new(s2, [b, h]), device),
        ];
        let (out, h1, h2) = net.forward_carried(emb, prev, Some(state));
        let out = out.reshape([b * k, 2]);
        let values = |t: Tensor<3>| -> Vec<f32> {
            t.detach()
                .into_data()
                .try_to_vec::<f32>()
                .expect("f32 tensor")
        };
        let (h1v, h2v) = (values(h1), values(h2));
        for (r, (&wi, p)) in idx.iter().zip(to_vec2(out.clone().detach())).enumerate() {
            self.cache[wi] = meta.denorm(p);
            let at = wi * 2 * h;
            self.states[at..at + h].copy_from_slice(&h1v[r * h..(r + 1) * h]);
            self.states[at + h..at + 2 * h].copy_from_slice(&h2v[r * h..(r + 1) * h]);
        }
        let tg = Tensor::<2>::from_data(TensorData::new(tg, [b * k, 2]), device);
        (loss_of(&self.loss, out, tg), b * k)
    }
}

/// The validation set of the per-epoch progress line.
struct Validation<'a> {
    meta: &'a ModelMeta,
    test: &'a Dataset,
    seed: u64,
    device: Device,
}

impl Validation<'_> {
    /// The deployable mean error of `net` on the validation set, from
    /// starts with `start_noise_m` of noise.
    fn mean(&self, net: &Trained, start_noise_m: f64) -> f64 {
        let p = predict(
            net,
            self.meta,
            self.test,
            Deploy {
                start_noise_m,
                seed: self.seed,
                restart_from_truth: false,
            },
            &self.device,
        );
        Errors::of(
            &p,
            &self
                .test
                .windows
                .iter()
                .map(|w| w.target)
                .collect::<Vec<_>>(),
        )
        .mean
    }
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

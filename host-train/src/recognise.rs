//! A place recogniser: the paper's CNN over a window's images (and level
//! channels), trained on the survey to say in which *region* of the map of
//! places the window ends, and weighed by the place filter as an
//! observation (`magloc recognise`).
//!
//! - Regions: the survey's places covered greedily in the survey's order, a
//!   place becoming a region's centre when no centre is within
//!   `region_m`; a place's region is its nearest centre's (a Voronoi cell),
//!   the same rule on the board ([`magloc_shared::pipeline::placefilter::PlaceMap::recognise`]).
//! - The network: the landmark head's CNN+FC with a softmax over the
//!   regions, trained by cross-entropy on the survey's windows (each
//!   labelled with the region of its end position), with each walk played
//!   backwards too (a corridor walked the other way is the same place).
//! - Calibration: the survey's walks in two folds, a network trained on
//!   each and scored on the other; one temperature `T` fitted on those
//!   held-out scores by their log-likelihood, and a reliability table of
//!   the held-out windows' top score (confidence against accuracy) before
//!   and after it.
//! - The observation: the region's likelihood, `p(r | window) / p(r)`, the
//!   survey's share of windows in each region as the prior, raised to
//!   `every * step / window` (the recogniser looks at every `every`-th
//!   window's end; those windows overlap `window / (every * step)` others,
//!   so each reading is counted once), at most 1. As scores
//!   (log-likelihoods): `(z_r / T - ln p(r)) * weight`.

use std::collections::HashMap;

use anyhow::{ensure, Result};
use burn::tensor::Device;

use crate::dataset::{Dataset, WindowSpec};
use crate::import::OwnedTrace;
use crate::model::{ModelConfig, ModelKind, ModelMeta, Trained};

use crate::places::Places;

/// The regions' centres: the places of `map` covered in the survey's order,
/// a place a centre when no centre is within `region_m`.
pub fn regions(map: &Places, region_m: f32) -> Vec<[f32; 2]> {
    let r2 = region_m * region_m;
    let mut centres: Vec<[f32; 2]> = Vec::new();
    for &(_, _, place) in &map.walks {
        let Some(p) = map.places.get(place as usize) else {
            continue;
        };
        let near = centres
            .iter()
            .any(|c| (c[0] - p.pos[0]).powi(2) + (c[1] - p.pos[1]).powi(2) < r2);
        if !near {
            centres.push(p.pos);
        }
    }
    centres
}

/// The region of `at`: its nearest centre.
pub fn region_of(centres: &[[f32; 2]], at: [f32; 2]) -> usize {
    crate::landmarks::nearest(centres, at)
}

/// Every window's raw scores (logits), one a region.
pub fn logits(net: &Trained, meta: &ModelMeta, ds: &Dataset) -> Vec<Vec<f32>> {
    let Trained::Landmarks(n) = net else {
        return Vec::new();
    };
    let device = Device::default();
    let classes = meta.landmarks.len();
    let all: Vec<usize> = (0..ds.windows.len()).collect();
    let mut out = Vec::with_capacity(all.len());
    for chunk in all.chunks(256) {
        let (im, lv) = crate::model::inputs(ds, chunk, meta, &device);
        let v = n
            .forward(im, lv)
            .into_data()
            .try_to_vec::<f32>()
            .expect("f32 tensor");
        out.extend(v.chunks(classes).map(<[f32]>::to_vec));
    }
    out
}

/// `z / t` as probabilities (softmax).
pub fn softmax(z: &[f32], t: f32) -> Vec<f64> {
    let top = z.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
    let e: Vec<f64> = z.iter().map(|v| f64::from((v - top) / t).exp()).collect();
    let s: f64 = e.iter().sum();
    e.into_iter().map(|v| v / s).collect()
}

/// The mean negative log-likelihood of the true regions at temperature `t`.
fn nll(scored: &[(Vec<f32>, usize)], t: f32) -> f64 {
    scored
        .iter()
        .map(|(z, r)| -softmax(z, t)[*r].max(1e-12).ln())
        .sum::<f64>()
        / scored.len().max(1) as f64
}

/// The temperature that maximises the likelihood of `scored`'s true
/// regions: golden-section search of `ln T` over [-3, 3].
pub fn fit_temperature(scored: &[(Vec<f32>, usize)]) -> f32 {
    let (mut a, mut b) = (-3.0f64, 3.0f64);
    let g = (5.0f64.sqrt() - 1.0) / 2.0;
    let f = |x: f64| nll(scored, x.exp() as f32);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..40 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    ((a + b) / 2.0).exp() as f32
}

/// One bin of a reliability table: windows whose top probability falls in
/// `[lo, hi)`, their mean top probability and the share whose top region
/// is the true one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    /// Lower edge.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Windows in it.
    pub n: usize,
    /// Mean confidence (top probability).
    pub confidence: f64,
    /// Share right.
    pub accuracy: f64,
}

/// How well `scored`'s scores at temperature `t` do: top-1 and top-5
/// accuracy, the mean log-likelihood ratio of the true region against the
/// prior's (nats; > 0: the scores know something), and the reliability
/// table (ten bins) with its expected calibration error (the windows'
/// weighted mean |accuracy - confidence|).
#[derive(Debug, Clone, PartialEq)]
pub struct Skill {
    /// Windows scored.
    pub n: usize,
    /// Share of windows whose top region is the true one.
    pub top1: f64,
    /// ... among the five top.
    pub top5: f64,
    /// Mean `ln p(true) - ln prior(true)`, nats.
    pub gain_nats: f64,
    /// The reliability table.
    pub bins: Vec<Bin>,
    /// Expected calibration error, 0-1.
    pub ece: f64,
}

impl Skill {
    /// The skill of `scored` at `t` against `prior` (each region's share).
    pub fn of(scored: &[(Vec<f32>, usize)], t: f32, prior: &[f64]) -> Skill {
        let mut bins: Vec<Bin> = (0..10)
            .map(|k| Bin {
                lo: k as f64 / 10.0,
                hi: (k + 1) as f64 / 10.0,
                n: 0,
                confidence: 0.0,
                accuracy: 0.0,
            })
            .collect();
        let (mut top1, mut top5, mut gain) = (0usize, 0usize, 0.0f64);
        for (z, r) in scored {
            let p = softmax(z, t);
            let mut order: Vec<usize> = (0..p.len()).collect();
            order.sort_by(|a, b| p[*b].total_cmp(&p[*a]));
            let right = order.first() == Some(r);
            top1 += usize::from(right);
            top5 += usize::from(order.iter().take(5).any(|c| c == r));
            gain += p[*r].max(1e-12).ln() - prior.get(*r).copied().unwrap_or(1e-12).ln();
            let c = p[order[0]];
            let b = &mut bins[((c * 10.0) as usize).min(9)];
            b.n += 1;
            b.confidence += c;
            b.accuracy += f64::from(u8::from(right));
        }
        let n = scored.len().max(1);
        let mut ece = 0.0;
        for b in &mut bins {
            if b.n > 0 {
                b.confidence /= b.n as f64;
                b.accuracy /= b.n as f64;
                ece += b.n as f64 / n as f64 * (b.accuracy - b.confidence).abs();
            }
        }
        Skill {
            n: scored.len(),
            top1: top1 as f64 / n as f64,
            top5: top5 as f64 / n as f64,
            gain_nats: gain / n as f64,
            bins,
            ece,
        }
    }
}

/// A trained recogniser: the network, its regions, the temperature and
/// the prior, and the observation's weight.
pub struct Recogniser {
    /// The network (a landmark head whose landmarks are the centres) and
    /// what it was trained on.
    pub model: crate::inference::Model,
    /// The regions' centres.
    pub centres: Vec<[f32; 2]>,
    /// The temperature fitted on held-out survey walks.
    pub temperature: f32,
    /// Each region's share of the survey's windows.
    pub prior: Vec<f64>,
    /// The observation's exponent, chosen on the held-out survey walks
    /// (0: the recogniser does not help there, and is not used).
    pub weight: f32,
    /// The likelihood's floor: a region's factor is `floor + (1 - floor)
    /// exp(score - max)` (the recogniser wrong with that chance, and then
    /// saying nothing), chosen with the weight.
    pub floor: f32,
    /// The belief's share within its mode radius at which the recogniser
    /// is not weighed (1: always), chosen with the weight.
    pub sure: f32,
    /// Each `(weight, floor, sure)` tried, with the held-out walks' mean
    /// error with a start and without one, metres.
    pub tried: Vec<Tried>,
    /// At every how many windows' ends it looks.
    pub every: u16,
    /// Seconds spent training (the two folds and the final network).
    pub seconds: f64,
    /// The held-out skill before and after the temperature.
    pub held_out: [Skill; 2],
}

impl Recogniser {
    /// The scores [`magloc_shared::pipeline::placefilter::PlaceMap::recognise`]
    /// weighs a window by, from its logits.
    pub fn scores(&self, z: &[f32]) -> Vec<f32> {
        scores(z, self.temperature, &self.prior, self.weight)
    }

    /// What it sees on the walks `traces` (their windows `ds`, `logits`
    /// its logits for them).
    pub fn looks(&self, traces: &[OwnedTrace], ds: &Dataset, logits: &[Vec<f32>]) -> Looks {
        Looks::new(
            traces,
            ds,
            logits,
            self.every,
            |z| self.scores(z),
            &self.centres,
            self.floor,
            self.sure,
        )
    }

    /// Every window's logits.
    pub fn logits(&self, ds: &Dataset) -> Vec<Vec<f32>> {
        logits(&self.model.net, &self.model.saved.meta, ds)
    }

    /// The weight file of the place filter `place` with this recogniser
    /// weighing it: the network quantized (calibrated on up to 2,000 of
    /// the survey `tr`'s windows, as `magloc export`), its scores folded
    /// into its last layer, stamped with the survey's site.
    ///
    /// # Errors
    /// Quantization's, the site's.
    pub fn weight_file(
        &self,
        cfg: &crate::config::Config,
        tr: &[OwnedTrace],
        place: &crate::placefilter::PlaceFilter,
    ) -> Result<Vec<u8>> {
        let ds = Dataset::build(tr, &self.spec())?;
        let ranges = crate::quantize::calibrate(&self.model, &ds, 2000);
        let fold = crate::quantize::Fold {
            temperature: self.temperature,
            log_prior: self
                .prior
                .iter()
                .map(|p| p.max(1e-12).ln() as f32)
                .collect(),
            weight: self.weight,
            floor: self.floor,
            sure: self.sure,
            every: self.every,
        };
        let bytes = crate::quantize::export_recogniser(&self.model, &ranges, place.view(), &fold)?;
        let site = crate::site::SiteInfo::of_survey(tr)?.in_building(cfg, tr)?;
        crate::site::stamp(&bytes, &site)
    }

    fn spec(&self) -> WindowSpec {
        WindowSpec {
            features: self.model.saved.features.clone(),
            attitude: self.model.saved.attitude,
        }
    }
}

/// A window's scores from its logits `z`: `(z_r / temperature - ln
/// prior_r) * weight`, the regions' tempered log-likelihoods.
pub fn scores(z: &[f32], temperature: f32, prior: &[f64], weight: f32) -> Vec<f32> {
    z.iter()
        .zip(prior)
        .map(|(v, p)| (v / temperature - p.max(1e-12).ln() as f32) * weight)
        .collect()
}

/// What a recogniser sees on some walks: the scores of each walk's
/// first window and every `every`-th after it (as the board looks), by
/// the walk's recording and the window's end sample, with the regions'
/// centres, the floor and the gate they are weighed with.
pub struct Looks {
    scores: HashMap<(String, usize), Vec<f32>>,
    centres: Vec<f32>,
    floor: f32,
    sure: f32,
}

impl Looks {
    /// The looks at the windows `ds` of `traces`, `logits` a window,
    /// scored by `score`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        traces: &[OwnedTrace],
        ds: &Dataset,
        logits: &[Vec<f32>],
        every: u16,
        score: impl Fn(&[f32]) -> Vec<f32>,
        centres: &[[f32; 2]],
        floor: f32,
        sure: f32,
    ) -> Looks {
        let mut scores = HashMap::new();
        for (tw, t) in ds.traces.iter().zip(traces) {
            for (k, &i) in tw.windows.iter().enumerate() {
                if k % usize::from(every.max(1)) == 0 {
                    scores.insert((t.recording.clone(), ds.windows[i].end), score(&logits[i]));
                }
            }
        }
        Looks {
            scores,
            centres: centres.iter().flat_map(|c| [c[0], c[1]]).collect(),
            floor,
            sure,
        }
    }
}

/// The place filter `map`'s deployable predictions at every window of
/// `ds` (built from `traces`), weighed by `looks` where given, from each
/// walk's noisy start (`start_noise_m`, `seed`) or, with `no_start`, from
/// none ([`crate::pathfilter::predict_with`]).
///
/// # Errors
/// As [`crate::placefilter::PlaceFilter::locate`].
pub fn locate(
    map: &crate::placefilter::PlaceFilter,
    traces: &[OwnedTrace],
    ds: &Dataset,
    looks: Option<&Looks>,
    start_noise_m: f64,
    seed: u64,
    no_start: bool,
) -> Result<Vec<[f32; 2]>> {
    let Some(l) = looks else {
        return crate::placefilter::predict(map, traces, ds, start_noise_m, seed, no_start);
    };
    crate::pathfilter::predict_with(
        traces,
        ds,
        start_noise_m,
        seed,
        no_start,
        |t, from, start, at| {
            let scores = |q: usize| l.scores.get(&(t.recording.clone(), q)).map(Vec::as_slice);
            let seeing = crate::placefilter::Seeing {
                scores: &scores,
                centres: &l.centres,
                floor: l.floor,
                sure: l.sure,
            };
            map.locate_seeing(t, from, start, at, &seeing)
        },
    )
}

/// What to train.
#[derive(Debug, Clone)]
pub struct Options {
    /// The config: its network's architecture (its kind set to
    /// landmarks), training, features.
    pub cfg: crate::config::Config,
    /// Region spacing, metres.
    pub region_m: f32,
    /// The place filter the recogniser weighs (its places are what the
    /// regions cover; the weight is chosen with it).
    pub places: crate::placefilter::PlaceConfig,
    /// At every how many windows' ends the recogniser looks.
    pub every: u16,
    /// The weight in units of `every * step / window`, set by the user
    /// (None: chosen on the survey's folds).
    pub weight: Option<f32>,
    /// Train on each window once more with its level channels offset, as
    /// a walk of another day reads the field (`|m_h|` and `m_z` each moved
    /// within the place filter's `bias_max`).
    pub offsets: bool,
}

impl Options {
    fn spec(&self) -> Result<WindowSpec> {
        Ok(WindowSpec {
            features: self.cfg.feature_spec()?,
            attitude: self.cfg.features.attitude,
        })
    }
}

/// Each window of `ds` labelled with its region, and the regions' shares.
fn labelled(ds: &Dataset, centres: &[[f32; 2]]) -> (Vec<usize>, Vec<f64>) {
    let labels: Vec<usize> = ds
        .windows
        .iter()
        .map(|w| region_of(centres, w.target))
        .collect();
    let mut prior = vec![1.0f64; centres.len()];
    for &l in &labels {
        prior[l] += 1.0;
    }
    let s: f64 = prior.iter().sum();
    (labels, prior.into_iter().map(|v| v / s).collect())
}

fn fit_net(
    o: &Options,
    tr: &[OwnedTrace],
    centres: &[[f32; 2]],
) -> Result<(crate::training::Outcome, Dataset)> {
    let spec = o.spec()?;
    let mut ds = Dataset::build_augmented(tr, &spec)?;
    if o.offsets && o.cfg.features.levels {
        with_offsets(&mut ds, o.places.bias_max, o.cfg.train.seed);
    }
    let model = ModelConfig {
        kind: ModelKind::Landmarks,
        ..o.cfg.model.clone()
    };
    let out = crate::training::train(
        &model,
        &o.cfg.train,
        &spec,
        o.cfg.features.levels,
        false,
        &ds,
        &ds,
        false,
        None,
        false,
        centres,
    )?;
    Ok((out, ds))
}

/// Each window of `ds` once more with its level channels offset, as a
/// walk of another day reads the field: `|m_h|` and `m_z` each moved by
/// an offset drawn uniformly within `max` uT (the largest offset the place
/// filter follows, `bias_max`), `|m|` recomputed from them.
fn with_offsets(ds: &mut Dataset, max: f32, seed: u64) {
    let mut rng = crate::sim::rng::Rng::new(seed ^ 0x0ff5e7);
    let n = ds.windows.len();
    for i in 0..n {
        let mut w = ds.windows[i].clone();
        let s = w.levels.len() / 3;
        let dh = ((2.0 * rng.uniform() - 1.0) * f64::from(max)) as f32;
        let dz = ((2.0 * rng.uniform() - 1.0) * f64::from(max)) as f32;
        for k in 0..s {
            let h = w.levels[k] + dh;
            let z = w.levels[s + k] + dz;
            w.levels[k] = h;
            w.levels[s + k] = z;
            w.levels[2 * s + k] = h.hypot(z);
        }
        ds.windows.push(w);
    }
}

/// The survey's walks in two folds, each walk's first twin (a walk of the
/// same route, [`crate::placefilter::twins`]) in the other fold from it, so
/// that a held-out walk's route is in the other fold where the survey
/// walked it twice; walks without a twin alternate.
fn folds(tr: &[OwnedTrace], o: &Options) -> Result<Vec<usize>> {
    let twins = crate::placefilter::twins(tr, o.cfg.features.attitude, o.places.spacing_m)?;
    let mut fold: Vec<Option<usize>> = vec![None; tr.len()];
    let mut alone = 0;
    for k in 0..tr.len() {
        if fold[k].is_some() {
            continue;
        }
        match twins[k].iter().find(|&&j| fold[j].is_none()) {
            Some(&j) => {
                fold[k] = Some(0);
                fold[j] = Some(1);
            }
            None => {
                fold[k] = Some(alone % 2);
                alone += 1;
            }
        }
    }
    Ok(fold.into_iter().map(|f| f.unwrap_or(0)).collect())
}

/// Trains a recogniser on the survey `tr`: the two folds' networks for the
/// temperature and the held-out skill, then the network on every walk.
///
/// # Errors
/// Fewer than two survey walks or two regions, and training's.
pub fn train(o: &Options, tr: &[OwnedTrace]) -> Result<Recogniser> {
    ensure!(
        tr.len() >= 2,
        "a recogniser needs at least two survey walks"
    );
    let started = std::time::Instant::now();
    let map = Places::build(tr, o.cfg.features.attitude, o.places.spacing_m)?;
    let spec = o.spec()?;
    let centres = regions(&map, o.region_m);
    ensure!(centres.len() >= 2, "fewer than two regions in the survey");
    let folds = folds(tr, o)?;
    let mut scored: Vec<(Vec<f32>, usize)> = Vec::new();
    let mut held_folds = Vec::new();
    for fold in 0..2 {
        let (fit, held): (Vec<_>, Vec<_>) =
            tr.iter().enumerate().partition(|(i, _)| folds[*i] != fold);
        let fit: Vec<OwnedTrace> = fit.into_iter().map(|(_, t)| t.clone()).collect();
        let held: Vec<OwnedTrace> = held.into_iter().map(|(_, t)| t.clone()).collect();
        let (out, fds) = fit_net(o, &fit, &centres)?;
        let hds = Dataset::build(&held, &spec)?;
        let (labels, _) = labelled(&hds, &centres);
        let (_, prior) = labelled(&fds, &centres);
        let z = logits(&out.net, &out.meta, &hds);
        scored.extend(z.iter().cloned().zip(labels));
        held_folds.push(HeldOut {
            fit,
            held,
            ds: hds,
            logits: z,
            prior,
        });
    }
    let temperature = fit_temperature(&scored);
    let (out, ds) = fit_net(o, tr, &centres)?;
    let (_, prior) = labelled(&ds, &centres);
    let held_out = [
        Skill::of(&scored, 1.0, &prior),
        Skill::of(&scored, temperature, &prior),
    ];
    let every = o.every.max(1);
    let f = &spec.features;
    let base = (f32::from(every) * f.step as f32 / f.window_len as f32).min(1.0);
    let choice = match o.weight {
        // Set by the user: nothing chosen (no floor, no gate).
        Some(units) => Choice {
            weight: units * base,
            floor: magloc_shared::pipeline::placefilter::MIN_RECOGNISE_FLOOR,
            sure: 1.0,
            tried: Vec::new(),
        },
        None => choose(o, &held_folds, &centres, temperature, base, every)?,
    };
    let f = &spec.features;
    let cfg = &o.cfg;
    let saved = crate::inference::SavedModel::of_training(cfg, out.meta, f.clone(), tr)?;
    Ok(Recogniser {
        weight: choice.weight,
        floor: choice.floor,
        sure: choice.sure,
        tried: choice.tried,
        every,
        model: crate::inference::Model {
            saved,
            net: out.net,
        },
        centres,
        temperature,
        prior,
        seconds: started.elapsed().as_secs_f64(),
        held_out,
    })
}

/// One fold's held-out walks: the walks its network was trained on, the
/// held-out ones, their windows and the network's logits for them, and
/// the fold's prior.
struct HeldOut {
    fit: Vec<OwnedTrace>,
    held: Vec<OwnedTrace>,
    ds: Dataset,
    logits: Vec<Vec<f32>>,
    prior: Vec<f64>,
}

/// One candidate [`train`] tried, and the held-out walks' mean errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tried {
    /// The weight.
    pub weight: f32,
    /// The floor.
    pub floor: f32,
    /// The gate.
    pub sure: f32,
    /// Mean error from a noisy start, metres.
    pub with_start_m: f64,
    /// ... and from none.
    pub no_start_m: f64,
}

/// The weight, floor and gate chosen, and every one tried.
struct Choice {
    weight: f32,
    floor: f32,
    sure: f32,
    tried: Vec<Tried>,
}

/// The weights [`train`] tries, in multiples of `every * step / window`
/// (0: no recogniser; 1 counts each reading once, the most a likelihood
/// of overlapping windows may: more over-counts the evidence, and on
/// IPIN floor 0 two units chosen on the survey's folds gave 28.8 m
/// without a start on the test walks).
pub const WEIGHTS: [f32; 3] = [0.0, 0.5, 1.0];
/// The floors [`train`] tries.
pub const FLOORS: [f32; 2] = [1e-6, 0.1];
/// The gates [`train`] tries: the belief's share within its mode radius
/// at which the recogniser is not weighed (1: always weighed).
pub const SURE: [f32; 3] = [1.0, 0.9, 0.5];

/// Chooses the weight, the floor and the gate on the held-out survey walks: each
/// fold's held-out walks located by the place filter on a map of the
/// fold's other walks, weighed by that fold's network, from a noisy start
/// (the config's noise, draw 1) and from none; the pair with the lowest
/// sum of the two mean errors (ties: the first tried, so no recogniser
/// unless it helps).
fn choose(
    o: &Options,
    folds: &[HeldOut],
    centres: &[[f32; 2]],
    temperature: f32,
    base: f32,
    every: u16,
) -> Result<Choice> {
    let maps = folds
        .iter()
        .map(|h| crate::placefilter::PlaceFilter::build(&h.fit, o.cfg.features.attitude, o.places))
        .collect::<Result<Vec<_>>>()?;
    let mut candidates = Vec::new();
    for &m in &WEIGHTS {
        if m == 0.0 {
            candidates.push((0.0, FLOORS[0], 1.0));
            continue;
        }
        for &floor in &FLOORS {
            for &sure in &SURE {
                candidates.push((m * base, floor, sure));
            }
        }
    }
    let mut tried: Vec<Tried> = Vec::new();
    for (weight, floor, sure) in candidates {
        // Both folds' held-out walks, from a noisy start and from none.
        let (mut pred, mut truth) = ([Vec::new(), Vec::new()], Vec::new());
        for (h, map) in folds.iter().zip(&maps) {
            let looks = (weight > 0.0).then(|| {
                Looks::new(
                    &h.held,
                    &h.ds,
                    &h.logits,
                    every,
                    |z| scores(z, temperature, &h.prior, weight),
                    centres,
                    floor,
                    sure,
                )
            });
            for (j, no_start) in [false, true].into_iter().enumerate() {
                let noise = o.cfg.train.start_noise_m;
                let p = locate(map, &h.held, &h.ds, looks.as_ref(), noise, 1, no_start)?;
                pred[j].extend(p);
            }
            truth.extend(h.ds.windows.iter().map(|w| w.target));
        }
        let [with, without] = pred.map(|p| crate::eval::Errors::of(&p, &truth).mean);
        tried.push(Tried {
            weight,
            floor,
            sure,
            with_start_m: with,
            no_start_m: without,
        });
    }
    // The first of the lowest: no recogniser unless it helps.
    let best = tried
        .iter()
        .copied()
        .reduce(|b, t| {
            if t.with_start_m + t.no_start_m < b.with_start_m + b.no_start_m {
                t
            } else {
                b
            }
        })
        .expect("at least one tried");
    Ok(Choice {
        weight: best.weight,
        floor: best.floor,
        sure: best.sure,
        tried,
    })
}

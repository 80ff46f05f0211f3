//! A path filter: a hidden Markov model whose states are the places the
//! training walks went through, in their order.
//!
//! Where the same paths are walked again (IPIN's repetitions, a robot's
//! rounds), the position along a known path is what is to be found. A single
//! window cannot tell two stretches with similar fields apart, and a network
//! that feeds back its own single estimate drifts along a corridor once it is
//! off. The filter keeps every hypothesis instead: each training trace is cut
//! into nodes of `block` samples (0.2 s at 50 Hz), each node holds the mean
//! heading-free field (`|m_h|`, `m_z`, world frame) and its position; every
//! block of the walk being located moves the probability mass along the
//! traces (0 to 3 nodes: standing to twice the mapped speed), lets a little
//! of it jump to the nearest node of another trace close by (where the paths
//! meet or repeat), and weighs it by how well the node's field matches.
//!
//! Causal: the estimate at a sample uses the readings up to it and the start
//! position (with its noise), as the deployable mode requires. An optional
//! second source of evidence is a position estimate (the CNN+GRU's), weighed
//! with a Gaussian of `fix_sigma_m`.

use anyhow::{bail, Result};
use magloc_shared::attitude::{quat, rotate};
use serde::{Deserialize, Serialize};

use crate::dataset::{attitudes, AttitudeSource};
use crate::import::OwnedTrace;

/// The filter's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Samples per node and per update.
    pub block: usize,
    /// Standard deviation of a node's standardised field, per projection.
    pub sigma: f32,
    /// Probabilities of moving 0, 1, 2 or 3 nodes along a trace per block.
    pub moves: [f32; 4],
    /// Probability per block of jumping to another trace's nearest node.
    pub p_jump: f32,
    /// How near another trace's node must be to be jumped to, metres.
    pub jump_radius_m: f32,
    /// Standard deviation of the start position, metres.
    pub start_sigma_m: f32,
    /// Standard deviation of an external position fix, metres.
    pub fix_sigma_m: f32,
    /// The estimate is the posterior mean of the nodes this near the most
    /// probable one, metres.
    pub mode_radius_m: f32,
    /// Time constant of the walk's field offset, seconds (0: no offset).
    /// A phone's calibration moves between walks (IPIN floor 0's third
    /// repetitions read `m_z` about 3 uT higher than the first two); the
    /// offset is followed as a slow average of the readings minus the
    /// field the belief expects.
    pub bias_tau_s: f32,
    /// Largest offset followed, uT per projection.
    pub bias_max: f32,
    /// Jumps keep to passes going the same way (off: any pass nearby).
    pub same_way: bool,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            block: 10,
            sigma: 0.7,
            moves: [0.25, 0.5, 0.15, 0.1],
            p_jump: 0.02,
            jump_radius_m: 1.5,
            start_sigma_m: 3.0,
            fix_sigma_m: 6.0,
            mode_radius_m: 4.0,
            bias_tau_s: 30.0,
            bias_max: 8.0,
            same_way: true,
        }
    }
}

impl FilterConfig {
    /// Refuses parameters the filter cannot run with, naming the field.
    ///
    /// # Errors
    /// A zero block, a non-positive deviation or radius, or probabilities
    /// that are negative or do not sum to a positive number.
    pub fn validate(&self) -> Result<()> {
        if self.block == 0 {
            bail!("filter.block: must be at least 1 sample");
        }
        for (name, v) in [
            ("filter.sigma", self.sigma),
            ("filter.start_sigma_m", self.start_sigma_m),
            ("filter.fix_sigma_m", self.fix_sigma_m),
            ("filter.jump_radius_m", self.jump_radius_m),
            ("filter.mode_radius_m", self.mode_radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name}: must be positive, is {v}");
            }
        }
        if self.moves.iter().any(|m| !(m.is_finite() && *m >= 0.0))
            || self.moves.iter().sum::<f32>() <= 0.0
        {
            bail!("filter.moves: four non-negative probabilities, not all zero");
        }
        if !(self.bias_tau_s.is_finite() && self.bias_tau_s >= 0.0) {
            bail!(
                "filter.bias_tau_s: must be 0 (off) or positive, is {}",
                self.bias_tau_s
            );
        }
        if !(self.bias_max.is_finite() && self.bias_max >= 0.0) {
            bail!(
                "filter.bias_max: must be non-negative, is {}",
                self.bias_max
            );
        }
        if !(0.0..1.0).contains(&self.p_jump) {
            bail!("filter.p_jump: must be in [0, 1), is {}", self.p_jump);
        }
        Ok(())
    }
}

/// The block means of the heading-free world-frame field of a trace:
/// `(last sample of the block, [|m_h|, m_z])`.
fn blocks(
    t: &OwnedTrace,
    attitude: AttitudeSource,
    block: usize,
) -> Result<Vec<(usize, [f32; 2])>> {
    let att = attitudes(t, attitude)?;
    let mut out = Vec::with_capacity(t.samples.len() / block);
    let mut acc = [0.0f64; 2];
    for (i, (s, q)) in t.samples.iter().zip(&att).enumerate() {
        let w = rotate(quat(*q), s.mag);
        acc[0] += f64::from((w[0] * w[0] + w[1] * w[1]).sqrt());
        acc[1] += f64::from(w[2]);
        if (i + 1) % block == 0 {
            let n = block as f64;
            out.push((i, [(acc[0] / n) as f32, (acc[1] / n) as f32]));
            acc = [0.0; 2];
        }
    }
    Ok(out)
}

/// The first node of `i`'s run.
fn run_start(run_of: &[u32], i: usize) -> usize {
    let mut a = i;
    while a > 0 && run_of[a - 1] == run_of[i] {
        a -= 1;
    }
    a
}

/// Nodes of one run this far apart are different passes over a place.
const SAME_RUN_GAP: usize = 150;

/// The map: nodes of the training traces.
#[derive(Debug, Clone)]
pub struct PathMap {
    cfg: FilterConfig,
    attitude: AttitudeSource,
    /// Standardisation of the two field values.
    mean: [f32; 2],
    std: [f32; 2],
    pos: Vec<[f32; 2]>,
    field: Vec<[f32; 2]>,
    /// Index of the last node of each node's run (a stretch of one trace
    /// with ground truth throughout).
    run_end: Vec<u32>,
    /// Per node, the nearest node of each other run within the jump radius.
    jumps: Vec<Vec<u32>>,
}

impl PathMap {
    /// Builds the map from training traces (their samples with ground truth).
    ///
    /// # Errors
    /// Bad parameters, an attitude the traces cannot give, or no node at all.
    pub fn build(
        traces: &[OwnedTrace],
        attitude: AttitudeSource,
        cfg: FilterConfig,
    ) -> Result<Self> {
        cfg.validate()?;
        let mut pos = Vec::new();
        let mut field = Vec::new();
        let mut run_of = Vec::new();
        let mut run_id = 0u32;
        for t in traces {
            let mut in_run = false;
            for (end, f) in blocks(t, attitude, cfg.block)? {
                match t.samples[end].position {
                    Some(p) => {
                        pos.push(p);
                        field.push(f);
                        run_of.push(run_id);
                        in_run = true;
                    }
                    None if in_run => {
                        run_id += 1;
                        in_run = false;
                    }
                    None => {}
                }
            }
            if in_run {
                run_id += 1;
            }
        }
        if pos.is_empty() {
            bail!("path filter: no training sample with ground truth to build a map from");
        }
        let n = pos.len();
        let mut run_end = vec![0u32; n];
        let mut i = n;
        while i > 0 {
            i -= 1;
            run_end[i] = if i + 1 < n && run_of[i + 1] == run_of[i] {
                run_end[i + 1]
            } else {
                i as u32
            };
        }
        let (mut mean, mut std) = ([0.0f32; 2], [1.0f32; 2]);
        for c in 0..2 {
            let m = field.iter().map(|f| f64::from(f[c])).sum::<f64>() / n as f64;
            let v = field
                .iter()
                .map(|f| (f64::from(f[c]) - m).powi(2))
                .sum::<f64>()
                / n as f64;
            mean[c] = m as f32;
            std[c] = (v.sqrt() as f32).max(1e-3);
        }
        for f in &mut field {
            for c in 0..2 {
                f[c] = (f[c] - mean[c]) / std[c];
            }
        }
        // Each node's direction of travel over +-1 s (none when standing):
        // a jump keeps to passes going the same way, so that a corridor
        // walked both ways does not swap one direction for the other.
        let span = (50 / cfg.block).max(1);
        let dir: Vec<Option<[f32; 2]>> = (0..n)
            .map(|i| {
                let a = i.saturating_sub(span).max(run_start(&run_of, i));
                let b = (i + span).min(run_end[i] as usize);
                let d = [pos[b][0] - pos[a][0], pos[b][1] - pos[a][1]];
                let l = d[0].hypot(d[1]);
                (l > 0.5).then(|| [d[0] / l, d[1] / l])
            })
            .collect();
        let same_way = |i: usize, j: usize| match (dir[i], dir[j]) {
            (Some(a), Some(b)) if cfg.same_way => a[0] * b[0] + a[1] * b[1] > 0.5,
            _ => true,
        };
        // The nearest node of every other run within the radius, found on
        // a grid of cells one radius wide.
        let r = cfg.jump_radius_m;
        let cell = |p: [f32; 2]| ((p[0] / r).floor() as i64, (p[1] / r).floor() as i64);
        let mut grid: std::collections::HashMap<(i64, i64), Vec<u32>> = Default::default();
        for (i, p) in pos.iter().enumerate() {
            grid.entry(cell(*p)).or_default().push(i as u32);
        }
        let mut jumps = vec![Vec::new(); n];
        for (i, p) in pos.iter().enumerate() {
            let (cx, cy) = cell(*p);
            // Keyed by run, and within a run by stretch: a walk that comes
            // back to where it was (an out-and-back route) can be jumped
            // along too, from one pass to the other.
            let mut best: std::collections::BTreeMap<(u32, usize), (f32, u32)> = Default::default();
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for &j in grid.get(&(cx + dx, cy + dy)).map_or(&[][..], |v| v) {
                        let ju = j as usize;
                        let rj = run_of[ju];
                        let key = if rj == run_of[i] {
                            if ju.abs_diff(i) < SAME_RUN_GAP {
                                continue;
                            }
                            (rj, ju / SAME_RUN_GAP)
                        } else {
                            (rj, usize::MAX)
                        };
                        if !same_way(i, ju) {
                            continue;
                        }
                        let q = pos[ju];
                        let d = (q[0] - p[0]).hypot(q[1] - p[1]);
                        if d <= r && best.get(&key).is_none_or(|b| d < b.0) {
                            best.insert(key, (d, j));
                        }
                    }
                }
            }
            jumps[i] = best.values().map(|b| b.1).collect();
        }
        Ok(PathMap {
            cfg,
            attitude,
            mean,
            std,
            pos,
            field,
            run_end,
            jumps,
        })
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the map has no node (never, once built).
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// The filter's parameters.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// A fresh filter state, the start position known with its noise.
    pub fn start(&self, start: [f32; 2]) -> Belief {
        let s2 = 2.0 * self.cfg.start_sigma_m.powi(2);
        let mut p: Vec<f32> = self
            .pos
            .iter()
            .map(|q| (-((q[0] - start[0]).powi(2) + (q[1] - start[1]).powi(2)) / s2).exp())
            .collect();
        normalise(&mut p);
        Belief {
            p,
            next: vec![0.0; self.pos.len()],
            bias: [0.0; 2],
        }
    }

    /// One block: move the mass, weigh it by the block's field.
    fn step(&self, b: &mut Belief, field: [f32; 2], dt: f32) {
        let moves = self.cfg.moves;
        let total: f32 = moves.iter().sum();
        b.next.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..b.p.len() {
            let m = b.p[i];
            if m < 1e-12 {
                continue;
            }
            let jumps = &self.jumps[i];
            let stay = if jumps.is_empty() {
                1.0
            } else {
                1.0 - self.cfg.p_jump
            };
            let end = self.run_end[i] as usize;
            for (d, pm) in moves.iter().enumerate() {
                b.next[(i + d).min(end)] += m * stay * pm / total;
            }
            if !jumps.is_empty() {
                let share = m * self.cfg.p_jump / jumps.len() as f32;
                for &j in jumps {
                    b.next[j as usize] += share;
                }
            }
        }
        let raw = [
            (field[0] - self.mean[0]) / self.std[0],
            (field[1] - self.mean[1]) / self.std[1],
        ];
        let o = [raw[0] - b.bias[0], raw[1] - b.bias[1]];
        let k = 0.5 / (self.cfg.sigma * self.cfg.sigma);
        for (v, f) in b.next.iter_mut().zip(&self.field) {
            let d2 = (o[0] - f[0]).powi(2) + (o[1] - f[1]).powi(2);
            // A floor keeps an outlying reading from wiping out the truth.
            *v *= (-k * d2).exp() + 1e-3;
        }
        std::mem::swap(&mut b.p, &mut b.next);
        normalise(&mut b.p);
        if self.cfg.bias_tau_s > 0.0 {
            // The offset follows the readings minus the field expected.
            let mut expected = [0.0f64; 2];
            for (v, f) in b.p.iter().zip(&self.field) {
                expected[0] += f64::from(*v) * f64::from(f[0]);
                expected[1] += f64::from(*v) * f64::from(f[1]);
            }
            let a = (dt / self.cfg.bias_tau_s).min(1.0);
            for c in 0..2 {
                let lim = self.cfg.bias_max / self.std[c];
                let r = raw[c] - expected[c] as f32;
                b.bias[c] = ((1.0 - a) * b.bias[c] + a * r).clamp(-lim, lim);
            }
        }
    }

    /// Weighs the belief by an external position estimate.
    pub fn fix(&self, b: &mut Belief, at: [f32; 2]) {
        let k = 0.5 / self.cfg.fix_sigma_m.powi(2);
        for (v, q) in b.p.iter_mut().zip(&self.pos) {
            let d2 = (q[0] - at[0]).powi(2) + (q[1] - at[1]).powi(2);
            *v *= (-k * d2).exp() + 1e-6;
        }
        normalise(&mut b.p);
    }

    /// The estimate: posterior mean of the nodes near the most probable one.
    pub fn estimate(&self, b: &Belief) -> [f32; 2] {
        let best =
            b.p.iter()
                .enumerate()
                .max_by(|a, c| a.1.total_cmp(c.1))
                .map_or(0, |(i, _)| i);
        let c = self.pos[best];
        let r2 = self.cfg.mode_radius_m.powi(2);
        let (mut sx, mut sy, mut sw) = (0.0f64, 0.0f64, 0.0f64);
        for (v, q) in b.p.iter().zip(&self.pos) {
            if (q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2) <= r2 {
                sx += f64::from(*v) * f64::from(q[0]);
                sy += f64::from(*v) * f64::from(q[1]);
                sw += f64::from(*v);
            }
        }
        if sw > 0.0 {
            [(sx / sw) as f32, (sy / sw) as f32]
        } else {
            c
        }
    }

    /// A tracker for `t` from sample `from`, where the start position is
    /// `start` (known with the noise `start_sigma_m`).
    ///
    /// # Errors
    /// An attitude the trace cannot give.
    pub fn track(&self, t: &OwnedTrace, from: usize, start: [f32; 2]) -> Result<Tracker<'_>> {
        let blocks: Vec<(usize, f32, [f32; 2])> = blocks(t, self.attitude, self.cfg.block)?
            .into_iter()
            .filter(|b| b.0 >= from)
            .map(|(end, f)| (end, t.samples[end].t, f))
            .collect();
        Ok(Tracker {
            map: self,
            blocks,
            next: 0,
            belief: self.start(start),
            prev_t: None,
        })
    }
}

/// The filter running along one walk.
#[derive(Debug, Clone)]
pub struct Tracker<'m> {
    map: &'m PathMap,
    /// (last sample, its time, field) of every block still to come.
    blocks: Vec<(usize, f32, [f32; 2])>,
    next: usize,
    belief: Belief,
    prev_t: Option<f32>,
}

impl Tracker<'_> {
    /// Takes in every block that ends at or before `sample`.
    pub fn advance_to(&mut self, sample: usize) {
        while let Some(&(end, now, f)) = self.blocks.get(self.next) {
            if end > sample {
                break;
            }
            let dt = self
                .prev_t
                .map_or(self.map.cfg.block as f32 / 50.0, |p| now - p);
            self.prev_t = Some(now);
            self.map.step(&mut self.belief, f, dt);
            self.next += 1;
        }
    }

    /// Weighs the belief by an external position estimate.
    pub fn fix(&mut self, at: [f32; 2]) {
        self.map.fix(&mut self.belief, at);
    }

    /// The current estimate ([`PathMap::estimate`]).
    pub fn estimate(&self) -> [f32; 2] {
        self.map.estimate(&self.belief)
    }
}

/// The filter's state: a probability per node, and the walk's field offset.
#[derive(Debug, Clone)]
pub struct Belief {
    p: Vec<f32>,
    next: Vec<f32>,
    /// The walk's offset from the map, standardised units.
    bias: [f32; 2],
}

fn normalise(p: &mut [f32]) {
    let s: f64 = p.iter().map(|v| f64::from(*v)).sum();
    if s > 0.0 && s.is_finite() {
        let k = (1.0 / s) as f32;
        p.iter_mut().for_each(|v| *v *= k);
    } else {
        let u = 1.0 / p.len().max(1) as f32;
        p.iter_mut().for_each(|v| *v = u);
    }
}

/// The filter's estimates at given samples of `t` (sorted), from the start
/// position at sample `from`; each has the estimate of the last block ending
/// at or before it (a sample before the first takes the start).
///
/// # Errors
/// As [`PathMap::run`].
pub fn locate(
    map: &PathMap,
    t: &OwnedTrace,
    from: usize,
    start: [f32; 2],
    at: &[usize],
) -> Result<Vec<[f32; 2]>> {
    let mut tracker = map.track(t, from, start)?;
    Ok(at
        .iter()
        .map(|&q| {
            tracker.advance_to(q);
            tracker.estimate()
        })
        .collect())
}

/// The CNN+GRU fused with the filter, in the deployable mode: at every
/// window the filter takes in the blocks up to the window's end, is weighed
/// by the network's prediction (`fix_sigma_m`), and its estimate is both
/// the answer and the previous position the network is fed next. Starts as
/// [`crate::training::predict`] does (same noise, same draws).
///
/// # Errors
/// An attitude a trace cannot give.
#[allow(clippy::too_many_arguments)]
pub fn predict_fused(
    map: &PathMap,
    traces: &[OwnedTrace],
    net: &crate::model::GruNet,
    meta: &crate::training::ModelMeta,
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
    device: &burn::tensor::Device,
) -> Result<Vec<[f32; 2]>> {
    // Every tracker is made up front (its errors surface here); the start
    // it is given is replaced by the GRU loop's own draw at step 0.
    let mut trackers = Vec::with_capacity(ds.traces.len());
    for (tw, t) in ds.traces.iter().zip(traces) {
        let from = tw.windows.first().map_or(0, |&i| ds.windows[i].end + 1);
        trackers.push(map.track(t, from, [0.0; 2])?);
    }
    Ok(crate::training::predict_gru_with(
        net,
        meta,
        ds,
        start_noise_m,
        seed,
        false,
        device,
        |ti, step, start, p| {
            let tr = &mut trackers[ti];
            if step == 0 {
                tr.belief = map.start(start);
            }
            tr.advance_to(ds.windows[ds.traces[ti].windows[step]].end);
            tr.fix(p);
            tr.estimate()
        },
    ))
}

/// `cfg` with `NAME=VALUE` overrides (TOML values) of its fields.
///
/// # Errors
/// An override without `=`, an unknown field, a value of the wrong type, or
/// parameters that do not validate, each naming the override.
pub fn with_overrides(cfg: &FilterConfig, set: &[String]) -> Result<FilterConfig> {
    let mut table = toml::Table::try_from(cfg)?;
    for s in set {
        let Some((k, v)) = s.split_once('=') else {
            bail!("--set {s:?}: expected NAME=VALUE");
        };
        let v: toml::Table =
            toml::from_str(&format!("v = {v}")).map_err(|e| anyhow::anyhow!("--set {s:?}: {e}"))?;
        table.insert(k.trim().to_string(), v["v"].clone());
    }
    let out: FilterConfig = table
        .try_into()
        .map_err(|e| anyhow::anyhow!("--set: {e}"))?;
    out.validate()?;
    Ok(out)
}

/// The filter's deployable predictions at every window of `ds` (built from
/// `traces`): each trace starts at its first window's true position plus
/// Gaussian noise drawn as the GRU's evaluation draws it.
///
/// # Errors
/// As [`PathMap::run`].
pub fn predict(
    map: &PathMap,
    traces: &[OwnedTrace],
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
) -> Result<Vec<[f32; 2]>> {
    let mut rng = crate::sim::rng::Rng::new(seed ^ 0x5eed);
    let mut out = vec![[0.0f32; 2]; ds.windows.len()];
    for (tw, t) in ds.traces.iter().zip(traces) {
        let Some(&first) = tw.windows.first() else {
            continue;
        };
        let t0 = ds.windows[first].target;
        let start = [
            t0[0] + (rng.normal() * start_noise_m) as f32,
            t0[1] + (rng.normal() * start_noise_m) as f32,
        ];
        let ends: Vec<usize> = tw.windows.iter().map(|&i| ds.windows[i].end).collect();
        let from = ds.windows[first].end + 1;
        let p = locate(map, t, from, start, &ends)?;
        for (&i, q) in tw.windows.iter().zip(p) {
            out[i] = q;
        }
    }
    Ok(out)
}

//! The path filter on the host: builds the map from training walks (the
//! nodes, their passes, the jumps between passes) and runs it with
//! `magloc_shared::pipeline::pathfilter`, the code the board runs, on the same
//! stored map. See that module for the method.
//!
//! Causal: the estimate at a sample uses the readings up to it and the start
//! position (with its noise), as the deployable mode requires. An optional
//! second source of evidence is a position estimate (the CNN+GRU's), weighed
//! with a Gaussian of `fix_sigma_m`.

use anyhow::{bail, Context, Result};
use magloc_shared::pipeline::attitude::{quat, rotate};
use magloc_shared::pipeline::pathfilter::{
    self as shared, Block, BlockMean, Params, FIELD_SCALE, POS_SCALE, TURN_SCALE,
};

use crate::config::FilterConfig;
use crate::dataset::{attitudes, AttitudeSource};
use crate::import::OwnedTrace;

/// The block means of the heading-free world-frame field and of the turn
/// rate of a trace (the shared [`BlockMean`]): `(last sample of the block,
/// block)`.
pub(crate) fn blocks(
    t: &OwnedTrace,
    attitude: AttitudeSource,
    block: usize,
) -> Result<Vec<(usize, Block)>> {
    blocks_of(t, &attitudes(t, attitude)?, block)
}

/// [`blocks`] with the trace's attitudes (one a sample) given.
pub(crate) fn blocks_of(
    t: &OwnedTrace,
    att: &[[f32; 4]],
    block: usize,
) -> Result<Vec<(usize, Block)>> {
    let block = u16::try_from(block)
        .map_err(|_| anyhow::anyhow!("filter.block = {block}: at most {}", u16::MAX))?;
    let mut acc = BlockMean::new();
    Ok(t.samples
        .iter()
        .zip(att)
        .enumerate()
        .filter_map(|(i, (s, q))| {
            let turn = shared::turn_rate(*q, s.gyro);
            acc.push(rotate(quat(*q), s.mag), turn, block)
                .map(|f| (i, f))
        })
        .collect())
}

/// The mean and standard deviation (at least 1e-3) of each of the two
/// field values over `field` (not empty): the map's standardisation.
pub(crate) fn standardisation(field: &[[f32; 2]]) -> ([f32; 2], [f32; 2]) {
    let n = field.len();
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
    (mean, std)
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
    params: Params,
    // The stored map (see magloc_shared::pipeline::pathfilter::PathMap).
    pos: Vec<u8>,
    field: Vec<u8>,
    last: Vec<u8>,
    jump_count: Vec<u8>,
    jumps: Vec<u8>,
    /// The nodes' turn rates (empty: no turn cue).
    turn: Vec<u8>,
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
        let mut turn = Vec::new();
        let mut run_of = Vec::new();
        let mut run_id = 0u32;
        for t in traces {
            let mut in_run = false;
            for (end, f) in blocks(t, attitude, cfg.block)? {
                match t.samples[end].position {
                    Some(p) => {
                        pos.push(p);
                        field.push(f.field);
                        turn.push(f.turn);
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
        let (mean, std) = standardisation(&field);
        for f in &mut field {
            for c in 0..2 {
                f[c] = (f[c] - mean[c]) / std[c];
            }
        }
        // Each node's direction of travel over +-1 s (none when standing):
        // a jump keeps to passes going the same way, so that a corridor
        // walked both ways does not swap one direction for the other.
        let rate = traces.first().map_or(50.0, |t| t.sample_rate_hz);
        let span = ((rate / cfg.block as f32).round() as usize).max(1);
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
        // Stored as the board reads it.
        if n > usize::from(u16::MAX) {
            bail!(
                "path filter: {n} nodes, at most {} (raise filter.block)",
                u16::MAX
            );
        }
        let mut map = PathMap {
            cfg,
            attitude,
            params: Params {
                block: u16::try_from(cfg.block).expect("checked by blocks()"),
                sigma: cfg.sigma,
                moves: cfg.moves,
                p_jump: cfg.p_jump,
                start_sigma_m: cfg.start_sigma_m,
                fix_sigma_m: cfg.fix_sigma_m,
                mode_radius_m: cfg.mode_radius_m,
                bias_tau_s: cfg.bias_tau_s,
                bias_max: cfg.bias_max,
                mean,
                std,
            },
            pos: Vec::with_capacity(4 * n),
            field: Vec::with_capacity(4 * n),
            last: vec![0u8; n.div_ceil(8)],
            jump_count: Vec::with_capacity(n),
            jumps: Vec::new(),
            turn: Vec::new(),
        };
        let q16 = |v: f32, scale: f32, what: &str| -> Result<[u8; 2]> {
            let x = (v * scale).round();
            if !(f32::from(i16::MIN)..=f32::from(i16::MAX)).contains(&x) {
                bail!("path filter: {what} {v} does not fit the stored range");
            }
            Ok((x as i16).to_le_bytes())
        };
        let turn_blocks = u8::try_from(cfg.turn_blocks).expect("validated: 1 to 8");
        let mut history = shared::TurnHistory::new();
        for i in 0..n {
            for c in 0..2 {
                map.pos.extend(q16(pos[i][c], POS_SCALE, "position (m)")?);
                let f = field[i][c].clamp(-30.0, 30.0);
                map.field.extend(q16(f, FIELD_SCALE, "field")?);
            }
            if run_end[i] as usize == i {
                map.last[i / 8] |= 1 << (i % 8);
            }
            if cfg.turn_sigma > 0.0 {
                // The mean over the node's block and the ones before it on
                // its pass, by the code that averages the walk being
                // located.
                if i == 0 || run_of[i - 1] != run_of[i] {
                    history.clear();
                }
                let r = history.push(turn[i], turn_blocks).clamp(-30.0, 30.0);
                map.turn.extend(q16(r, TURN_SCALE, "turn rate (rad/s)")?);
            }
            let js = &jumps[i][..jumps[i].len().min(usize::from(u8::MAX))];
            map.jump_count.push(js.len() as u8);
            for &j in js {
                map.jumps.extend((j as u16).to_le_bytes());
            }
        }
        map.view()
            .check()
            .context("path filter: the map does not check")?;
        Ok(map)
    }

    /// The map as stored in a weight file and run by the board.
    pub fn view(&self) -> shared::PathMap<'_> {
        shared::PathMap {
            params: self.params,
            pos: &self.pos,
            field: &self.field,
            last: &self.last,
            jump_count: &self.jump_count,
            jumps: &self.jumps,
            turn: (self.cfg.turn_sigma > 0.0).then_some(shared::Turn {
                sigma: self.cfg.turn_sigma,
                blocks: u8::try_from(self.cfg.turn_blocks).expect("validated: 1 to 8"),
                rate: &self.turn,
            }),
        }
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.jump_count.len()
    }

    /// Whether the map has no node (never, once built).
    pub fn is_empty(&self) -> bool {
        self.jump_count.is_empty()
    }

    /// The filter's parameters.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// A fresh filter state, the start position known with its noise (or
    /// not known: uniform over the nodes).
    pub fn start(&self, start: Option<[f32; 2]>) -> Belief {
        let mut b = Belief {
            p: vec![0.0; self.len()],
            next: vec![0.0; self.len()],
            bias: [0.0; 2],
        };
        self.view().start(&mut b.p, &mut b.bias, start);
        b
    }

    /// One block of `dt` seconds.
    fn step(&self, b: &mut Belief, block: Block, dt: f32) {
        self.view()
            .step(&mut b.p, &mut b.next, &mut b.bias, block, dt);
    }

    /// Weighs the belief by an external position estimate.
    pub fn fix(&self, b: &mut Belief, at: [f32; 2]) {
        self.view().fix(&mut b.p, at);
    }

    /// The estimate: posterior mean of the nodes near the most probable one.
    pub fn estimate(&self, b: &Belief) -> [f32; 2] {
        self.view().estimate(&b.p)
    }

    /// A tracker for `t` from sample `from`, where the start position is
    /// `start` (known with the noise `start_sigma_m`; None: not known).
    ///
    /// # Errors
    /// An attitude the trace cannot give.
    pub fn track(
        &self,
        t: &OwnedTrace,
        from: usize,
        start: Option<[f32; 2]>,
    ) -> Result<Tracker<'_>> {
        let blocks: Vec<(usize, Block)> = blocks(t, self.attitude, self.cfg.block)?
            .into_iter()
            .filter(|b| b.0 >= from)
            .collect();
        Ok(Tracker {
            map: self,
            blocks,
            turns: shared::TurnHistory::new(),
            next: 0,
            belief: self.start(start),
            dt: self.cfg.block as f32 / t.sample_rate_hz,
        })
    }
}

/// The filter running along one walk.
#[derive(Debug, Clone)]
pub struct Tracker<'m> {
    map: &'m PathMap,
    /// (last sample, block) of every block.
    blocks: Vec<(usize, Block)>,
    turns: shared::TurnHistory,
    next: usize,
    belief: Belief,
    dt: f32,
}

impl Tracker<'_> {
    /// Takes in every block that ends at or before `sample`.
    pub fn advance_to(&mut self, sample: usize) {
        while let Some(&(end, f)) = self.blocks.get(self.next) {
            if end > sample {
                break;
            }
            let mut f = f;
            if let Some(t) = self.map.view().turn {
                f.turn = self.turns.push(f.turn, t.blocks);
            }
            self.map.step(&mut self.belief, f, self.dt);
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

/// The filter's estimates at given samples of `t` (sorted), from the start
/// position at sample `from`; each has the estimate of the last block ending
/// at or before it (a sample before the first takes the start).
///
/// # Errors
/// As [`PathMap::track`].
pub fn locate(
    map: &PathMap,
    t: &OwnedTrace,
    from: usize,
    start: Option<[f32; 2]>,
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

/// `cfg` with `NAME=VALUE` overrides (TOML values) of its fields.
///
/// # Errors
/// An override without `=`, an unknown field, a value of the wrong type, or
/// parameters that do not validate, each naming the override.
pub fn with_overrides(cfg: &FilterConfig, set: &[String]) -> Result<FilterConfig> {
    let mut table = toml::Table::try_from(cfg)?;
    for s in set {
        let (k, v) = crate::config::parse_override(s)?;
        table.insert(k, v);
    }
    let out: FilterConfig = table.try_into().context("--set")?;
    out.validate()?;
    Ok(out)
}

/// The filter's deployable predictions at every window of `ds` (built from
/// `traces`): each trace starts at its
/// [`crate::dataset::noisy_starts`] position, as the GRU's do, or, with
/// `no_start`, from no position at all (uniform over the nodes).
///
/// # Errors
/// As [`PathMap::track`].
pub fn predict(
    map: &PathMap,
    traces: &[OwnedTrace],
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
    no_start: bool,
) -> Result<Vec<[f32; 2]>> {
    predict_with(
        traces,
        ds,
        start_noise_m,
        seed,
        no_start,
        |t, from, start, at| locate(map, t, from, start, at),
    )
}

/// A causal localiser's deployable predictions at every window of `ds`
/// (built from `traces`): `locate(trace, from, start, window ends)` from
/// each trace's [`crate::dataset::noisy_starts`] position, or from none
/// with `no_start`.
///
/// # Errors
/// `locate`'s.
pub fn predict_with(
    traces: &[OwnedTrace],
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
    no_start: bool,
    locate: impl Fn(&OwnedTrace, usize, Option<[f32; 2]>, &[usize]) -> Result<Vec<[f32; 2]>>,
) -> Result<Vec<[f32; 2]>> {
    let starts = crate::dataset::noisy_starts(ds, start_noise_m, seed);
    let mut out = vec![[0.0f32; 2]; ds.windows.len()];
    for ((tw, t), start) in ds.traces.iter().zip(traces).zip(starts) {
        let (Some(&first), Some(start)) = (tw.windows.first(), start) else {
            continue;
        };
        let ends: Vec<usize> = tw.windows.iter().map(|&i| ds.windows[i].end).collect();
        // The belief begins where the first window ends, as the board's
        // does, with or without a start (from the first reading, before
        // the attitude has settled, no start gives 19.8 m on IPIN floor 0
        // against 2.85 m).
        let from = ds.windows[first].end + 1;
        let p = locate(t, from, (!no_start).then_some(start), &ends)?;
        for (&i, q) in tw.windows.iter().zip(p) {
            out[i] = q;
        }
    }
    Ok(out)
}

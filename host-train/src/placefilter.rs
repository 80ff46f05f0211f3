//! The place filter on the host: stores a survey's map of places
//! ([`crate::places::Places`]) the way the board reads it and runs it with
//! `magloc_shared::pipeline::placefilter`, the code the board runs. See that
//! module for the method.

use anyhow::{bail, Context, Result};
use magloc_shared::pipeline::attitude::{quat, rotate, MahonyConfig};
use magloc_shared::pipeline::pathfilter::{FIELD_SCALE, POS_SCALE, TURN_SCALE};
use magloc_shared::pipeline::placefilter::{
    self as shared, Block, PlaceParams, Progress, TurnHistory,
};

use crate::dataset::AttitudeSource;
use crate::import::OwnedTrace;
use crate::places::Places;

pub use crate::config::PlaceConfig;

/// What a place recogniser sees on a walk ([`PlaceFilter::locate_seeing`]).
pub struct Seeing<'a> {
    /// The regions' scores (tempered log-likelihoods) at a window's end
    /// sample (None: it does not look there).
    pub scores: &'a dyn Fn(usize) -> Option<&'a [f32]>,
    /// The regions' centres, `x, y` pairs.
    pub centres: &'a [f32],
    /// The likelihood's floor.
    pub floor: f32,
    /// The belief's share at which it is not weighed.
    pub sure: f32,
}

/// A map of places as the board stores it.
#[derive(Debug, Clone)]
pub struct PlaceFilter {
    cfg: PlaceConfig,
    attitude: AttitudeSource,
    params: PlaceParams,
    pos: Vec<u8>,
    field: Vec<u8>,
    first: Vec<u8>,
    next: Vec<u8>,
    turn: Vec<u8>,
}

fn q16(v: f32, scale: f32, what: &str) -> Result<[u8; 2]> {
    let x = (v * scale).round();
    if !(f32::from(i16::MIN)..=f32::from(i16::MAX)).contains(&x) {
        bail!("place filter: {what} {v} does not fit the stored range");
    }
    Ok((x as i16).to_le_bytes())
}

/// The mean of `rate[a..b]` (0 for an empty range).
fn mean(rate: &[f32], a: usize, b: usize) -> f32 {
    let (a, b) = (a.min(rate.len()), b.min(rate.len()));
    if b <= a {
        return 0.0;
    }
    rate[a..b].iter().sum::<f32>() / (b - a) as f32
}

impl PlaceFilter {
    /// The map of `traces` (the survey, with ground truth).
    ///
    /// # Errors
    /// Bad parameters, an attitude the traces cannot give, no place, or a
    /// map larger than the stored indices take.
    pub fn build(
        traces: &[OwnedTrace],
        attitude: AttitudeSource,
        cfg: PlaceConfig,
    ) -> Result<Self> {
        cfg.validate()?;
        // Each reading's field and turn rate, once: the places and the
        // states' turns come from them.
        let levels = traces
            .iter()
            .map(|t| crate::pathfilter::blocks(t, attitude, 1))
            .collect::<Result<Vec<_>>>()?;
        let places = Places::from_levels(traces, &levels, cfg.spacing_m, cfg.merge_m)?;
        let n = places.places.len();
        if n + 1 >= usize::from(u16::MAX) {
            bail!(
                "place filter: {n} places, at most {} (raise places.spacing_m)",
                u16::MAX - 2
            );
        }
        // Adjacency, both ways, sorted.
        let mut adj = vec![Vec::<u32>::new(); n];
        for &(a, b) in &places.edges {
            adj[a as usize].push(b);
            adj[b as usize].push(a);
        }
        adj.iter_mut().for_each(|v| v.sort_unstable());
        let mut first = vec![0usize; n + 1];
        for i in 0..n {
            first[i + 1] = first[i] + adj[i].len();
        }
        let states = first[n];
        if states == 0 || states > usize::from(u16::MAX) {
            bail!(
                "place filter: {states} states (1 to {}; raise places.spacing_m)",
                u16::MAX
            );
        }
        let state = |i: u32, j: u32| -> Option<usize> {
            adj[i as usize]
                .iter()
                .position(|&k| k == j)
                .map(|o| first[i as usize] + o)
        };
        // The turn rate of each state: a visit at i heading on to j gives
        // (i -> j) the mean rate over the readings before it, and (i -> h),
        // h the place it came from, the mean over the readings after it,
        // negated.
        let w = cfg.turn_blocks * cfg.block;
        let rates: Vec<Vec<f32>> = levels
            .iter()
            .map(|l| l.iter().map(|(_, b)| b.turn).collect())
            .collect();
        let mut sums = vec![(0.0f64, 0u32); states];
        let walks = &places.walks;
        for (v, &(ti, at, k)) in walks.iter().enumerate() {
            if k == u32::MAX {
                continue;
            }
            let (ti, at) = (ti as usize, at as usize);
            let same_run = |o: usize| {
                walks
                    .get(o)
                    .filter(|x| x.0 as usize == ti && x.2 != u32::MAX)
            };
            let before = v.checked_sub(1).and_then(&same_run).map(|x| x.2);
            let after = same_run(v + 1).map(|x| x.2);
            let r = &rates[ti];
            if let Some(s) = after.filter(|&j| j != k).and_then(|j| state(k, j)) {
                sums[s].0 += f64::from(mean(r, (at + 1).saturating_sub(w), at + 1));
                sums[s].1 += 1;
            }
            if let Some(s) = before.filter(|&h| h != k).and_then(|h| state(k, h)) {
                sums[s].0 -= f64::from(mean(r, at + 1, at + 1 + w));
                sums[s].1 += 1;
            }
        }
        let field: Vec<[f32; 2]> = places.places.iter().map(|p| p.field).collect();
        let (mean_f, std_f) = crate::pathfilter::standardisation(&field);
        let hop_m = (places.corridor_m() / places.edges.len().max(1) as f32).max(0.05);
        let speed = if cfg.speed_mps > 0.0 {
            cfg.speed_mps
        } else {
            survey_speed(traces)
        };
        let no_steps = magloc_shared::pipeline::pdr::PdrParams {
            step_m: 0.0,
            ..magloc_shared::pipeline::pdr::PdrParams::DEFAULT
        };
        // A survey no one walked (a robot's) has no steps: the speed alone
        // moves the belief, and the heading and the off-map state, which
        // come from the steps, are off.
        let (pdr, steps) = match cfg.steps.then(|| crate::floor::fit_pdr(traces, attitude)) {
            None => (no_steps, false),
            Some(Ok((p, _))) => (p, true),
            Some(Err(e)) if e.downcast_ref::<crate::floor::TooFewSteps>().is_some() => {
                (no_steps, false)
            }
            Some(Err(e)) => return Err(e),
        };
        let mut m = PlaceFilter {
            cfg,
            attitude,
            params: PlaceParams {
                block: cfg.block as u16,
                turn_blocks: cfg.turn_blocks as u8,
                hop_m,
                speed_mps: speed,
                pdr,
                speed_tau_s: cfg.speed_tau_s,
                heading_kappa: if steps { cfg.heading_kappa } else { 0.0 },
                off_like: if steps { cfg.off_like } else { 0.0 },
                off_rel: if steps { cfg.off_rel } else { 0.0 },
                p_leave: cfg.p_leave,
                p_enter: cfg.p_enter,
                enter_sigma_m: cfg.enter_sigma_m,
                track_sigma_m: cfg.track_sigma_m,
                progress_spread: cfg.progress_spread,
                p_turn_round: cfg.p_turn_round,
                sigma: cfg.sigma,
                turn_sigma: cfg.turn_sigma,
                start_sigma_m: cfg.start_sigma_m,
                fix_sigma_m: cfg.fix_sigma_m,
                mode_radius_m: cfg.mode_radius_m,
                state_at: cfg.state_at,
                bias_tau_s: cfg.bias_tau_s,
                bias_max: cfg.bias_max,
                mean: mean_f,
                std: std_f,
            },
            pos: Vec::with_capacity(4 * n),
            field: Vec::with_capacity(4 * n),
            first: Vec::with_capacity(2 * (n + 1)),
            next: Vec::with_capacity(2 * states),
            turn: Vec::with_capacity(2 * states),
        };
        for (i, p) in places.places.iter().enumerate() {
            for c in 0..2 {
                m.pos.extend(q16(p.pos[c], POS_SCALE, "position (m)")?);
                let z = ((p.field[c] - mean_f[c]) / std_f[c]).clamp(-30.0, 30.0);
                m.field.extend(q16(z, FIELD_SCALE, "field")?);
            }
            for &j in &adj[i] {
                m.next.extend((j as u16).to_le_bytes());
            }
        }
        for f in &first {
            m.first.extend((*f as u16).to_le_bytes());
        }
        for (sum, count) in &sums {
            let r = if *count > 0 {
                (*sum / f64::from(*count)) as f32
            } else {
                0.0
            };
            m.turn
                .extend(q16(r.clamp(-30.0, 30.0), TURN_SCALE, "turn rate (rad/s)")?);
        }
        m.view()
            .check()
            .context("place filter: the map does not check")?;
        Ok(m)
    }

    /// The map as stored in a weight file and run by the board.
    pub fn view(&self) -> shared::PlaceMap<'_> {
        shared::PlaceMap {
            params: self.params,
            pos: &self.pos,
            field: &self.field,
            first: &self.first,
            next: &self.next,
            turn: &self.turn,
        }
    }

    /// The parameters it was built with.
    pub fn config(&self) -> &PlaceConfig {
        &self.cfg
    }

    /// Places in the map.
    pub fn places(&self) -> usize {
        self.view().places()
    }

    /// States (values of the belief).
    pub fn len(&self) -> usize {
        self.view().len()
    }

    /// Whether the map has no state.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes of the stored map (its slices, not its parameters).
    pub fn stored_bytes(&self) -> usize {
        self.pos.len() + self.field.len() + self.first.len() + self.next.len() + self.turn.len()
    }

    /// Locates `t` from sample `from`, starting at `start` (None: not
    /// known): the estimate at each sample of `at` (sorted), the last
    /// block's ending at or before it.
    ///
    /// # Errors
    /// An attitude the trace cannot give.
    pub fn locate(
        &self,
        t: &OwnedTrace,
        from: usize,
        start: Option<[f32; 2]>,
        at: &[usize],
    ) -> Result<Vec<[f32; 2]>> {
        self.locate_with(t, from, start, at, None)
    }

    /// As [`PlaceFilter::locate`], the belief weighed at each sample of
    /// `at` where `seeing` has scores for it
    /// ([`shared::PlaceMap::recognise_spread`]).
    ///
    /// # Errors
    /// As [`PlaceFilter::locate`].
    pub fn locate_seeing(
        &self,
        t: &OwnedTrace,
        from: usize,
        start: Option<[f32; 2]>,
        at: &[usize],
        seeing: &Seeing<'_>,
    ) -> Result<Vec<[f32; 2]>> {
        self.locate_with(t, from, start, at, Some(seeing))
    }

    fn locate_with(
        &self,
        t: &OwnedTrace,
        from: usize,
        start: Option<[f32; 2]>,
        at: &[usize],
        seeing: Option<&Seeing<'_>>,
    ) -> Result<Vec<[f32; 2]>> {
        let view = self.view();
        // The board's attitude (its clock, not the recorded times), so that
        // these are the weight file's positions bit for bit.
        let att = match self.attitude {
            AttitudeSource::Mahony => {
                crate::attitude::orientations_as_board(t, MahonyConfig::default())
            }
            AttitudeSource::Phone => crate::dataset::attitudes(t, self.attitude)?,
        };
        let blocks: Vec<(usize, Block)> = crate::pathfilter::blocks_of(t, &att, self.cfg.block)?
            .into_iter()
            .filter(|b| b.0 >= from)
            .collect();
        let n = view.len();
        let (mut p, mut scratch) = (vec![0.0f32; n], vec![0.0f32; 2 * n]);
        let mut bias = [0.0f32; 2];
        let mut off = shared::OffMap::default();
        view.start(&mut p, &mut bias, &mut off, start);
        let mut turns = TurnHistory::new();
        let mut progress = Progress::new();
        let rdt = 1.0 / t.sample_rate_hz;
        let dt = self.cfg.block as f32 * rdt;
        let mut next = 0usize;
        let mut read = from;
        let mut out = Vec::with_capacity(at.len());
        for &q in at {
            while let Some(&(end, f)) = blocks.get(next) {
                if end > q {
                    break;
                }
                while read <= end {
                    let s = &t.samples[read];
                    let world = rotate(quat(att[read]), s.mag);
                    progress.push(&self.params, s.acc, att[read], world, rdt);
                    read += 1;
                }
                view.take(
                    &mut p,
                    &mut scratch,
                    &mut bias,
                    &mut off,
                    &mut progress,
                    &mut turns,
                    f,
                    dt,
                );
                next += 1;
            }
            if let Some(s) = seeing {
                if let Some(scores) = (s.scores)(q) {
                    view.recognise_spread(&mut p, &mut scratch, scores, s.floor, s.sure, |r| {
                        [s.centres[2 * r], s.centres[2 * r + 1]]
                    });
                }
            }
            out.push(view.estimate(&p, &mut scratch, &off));
        }
        Ok(out)
    }
}

/// The survey's walking speed: the ground truth's distance over its time,
/// m/s (1.0 where it has none).
fn survey_speed(traces: &[OwnedTrace]) -> f32 {
    let (mut d, mut s) = (0.0f64, 0.0f64);
    for t in traces {
        let mut prev: Option<[f32; 2]> = None;
        for x in &t.samples {
            if let (Some(q), Some(p)) = (prev, x.position) {
                d += f64::from((p[0] - q[0]).hypot(p[1] - q[1]));
                s += 1.0 / f64::from(t.sample_rate_hz);
            }
            prev = x.position;
        }
    }
    if d > 0.0 && s > 0.0 {
        (d / s) as f32
    } else {
        1.0
    }
}

/// The filter's deployable predictions at every window of `ds` (built from
/// `traces`), from each trace's [`crate::dataset::noisy_starts`] position
/// or, with `no_start`, from none ([`crate::pathfilter::predict_with`]).
///
/// # Errors
/// As [`PlaceFilter::locate`].
pub fn predict(
    map: &PlaceFilter,
    traces: &[OwnedTrace],
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
    no_start: bool,
) -> Result<Vec<[f32; 2]>> {
    crate::pathfilter::predict_with(
        traces,
        ds,
        start_noise_m,
        seed,
        no_start,
        |t, from, start, at| map.locate(t, from, start, at),
    )
}

/// The values [`fit`] tries for each parameter it chooses.
pub const CANDIDATES: [(&str, &[f32]); 11] = [
    ("spacing_m", &[0.3, 0.5, 0.75]),
    ("turn_blocks", &[2.0, 3.0, 5.0, 8.0]),
    ("sigma", &[0.5, 0.7, 1.0]),
    ("turn_sigma", &[0.1, 0.15, 0.3]),
    ("merge_m", &[1.0, 1.5, 2.0]),
    ("p_turn_round", &[0.003, 0.01, 0.03]),
    ("heading_kappa", &[0.0, 1.0, 2.0, 4.0]),
    ("off_like", &[0.0, 0.05, 0.2, 0.5]),
    ("track_sigma_m", &[0.0, 5.0, 10.0]),
    ("speed_tau_s", &[0.05, 0.3, 1.0]),
    ("state_at", &[0.5, 0.75, 1.0]),
];

fn get(cfg: &PlaceConfig, name: &str) -> f32 {
    match name {
        "spacing_m" => cfg.spacing_m,
        "turn_blocks" => cfg.turn_blocks as f32,
        "sigma" => cfg.sigma,
        "turn_sigma" => cfg.turn_sigma,
        "merge_m" => cfg.merge_m,
        "p_turn_round" => cfg.p_turn_round,
        "heading_kappa" => cfg.heading_kappa,
        "off_like" => cfg.off_like,
        "track_sigma_m" => cfg.track_sigma_m,
        "speed_tau_s" => cfg.speed_tau_s,
        "state_at" => cfg.state_at,
        _ => unreachable!("a name of CANDIDATES"),
    }
}

fn set(cfg: &mut PlaceConfig, name: &str, v: f32) {
    match name {
        // The merge radius keeps its share of the spacing.
        "spacing_m" => {
            let merge = cfg.merge_m / cfg.spacing_m;
            cfg.spacing_m = v;
            cfg.merge_m = merge * v;
        }
        "turn_blocks" => cfg.turn_blocks = v as usize,
        "sigma" => cfg.sigma = v,
        "turn_sigma" => cfg.turn_sigma = v,
        // In spacings.
        "merge_m" => cfg.merge_m = v * cfg.spacing_m,
        "p_turn_round" => cfg.p_turn_round = v,
        "heading_kappa" => cfg.heading_kappa = v,
        "off_like" => cfg.off_like = v,
        "track_sigma_m" => cfg.track_sigma_m = v,
        "speed_tau_s" => cfg.speed_tau_s = v,
        "state_at" => cfg.state_at = v,
        _ => unreachable!("a name of CANDIDATES"),
    }
}

/// A survey walk is another's twin where its places cover at least this
/// share of the other's.
pub const TWIN_SHARE: f64 = 0.5;

/// Each trace's twins ([`TWIN_SHARE`]), by the places of a map of them all
/// (visits `spacing_m` apart, merged within twice that).
///
/// # Errors
/// As [`Places::build_merging`].
pub fn twins(
    traces: &[OwnedTrace],
    attitude: AttitudeSource,
    spacing_m: f32,
) -> Result<Vec<Vec<usize>>> {
    let all = Places::build_merging(traces, attitude, spacing_m, 2.0 * spacing_m)?;
    let mut of: Vec<std::collections::HashSet<u32>> = vec![Default::default(); traces.len()];
    for &(t, _, k) in &all.walks {
        if k != u32::MAX {
            of[t as usize].insert(k);
        }
    }
    Ok((0..traces.len())
        .map(|k| {
            (0..traces.len())
                .filter(|&j| {
                    j != k
                        && !of[k].is_empty()
                        && of[k].intersection(&of[j]).count() as f64
                            >= TWIN_SHARE * of[k].len() as f64
                })
                .collect()
        })
        .collect())
}

/// The survey's walks each located, as walked and played backwards facing
/// the way walked ([`crate::attitude::turned_round`]), from its true start,
/// on a map of the others (a walk that repeats a route) and, with `routes`
/// where it has twins ([`twins`]), on a map without them too (a route the
/// survey did not make). What does not depend on the parameters (the walks
/// played backwards, the twins) is made once.
pub struct LeftOut<'t> {
    traces: &'t [OwnedTrace],
    attitude: AttitudeSource,
    /// Each walk with ground truth: its index, as walked and backwards, and
    /// the walks left out with it (itself, then with its twins).
    walks: Vec<(usize, [OwnedTrace; 2], Vec<Vec<usize>>)>,
}

impl<'t> LeftOut<'t> {
    /// The survey's walks ready to be left out (None: fewer than two with
    /// ground truth); twins found at `spacing_m` with `routes`.
    ///
    /// # Errors
    /// As [`twins`].
    pub fn new(
        traces: &'t [OwnedTrace],
        attitude: AttitudeSource,
        spacing_m: f32,
        routes: bool,
    ) -> Result<Option<Self>> {
        let with_truth: Vec<usize> = (0..traces.len())
            .filter(|&i| traces[i].samples.iter().any(|s| s.position.is_some()))
            .collect();
        if with_truth.len() < 2 {
            return Ok(None);
        }
        let twins = if routes {
            twins(traces, attitude, spacing_m)?
        } else {
            vec![Vec::new(); traces.len()]
        };
        let walks = with_truth
            .iter()
            .map(|&k| {
                let mut out = vec![vec![k]];
                if !twins[k].is_empty() {
                    out.push([vec![k], twins[k].clone()].concat());
                }
                let ways = [
                    traces[k].clone(),
                    crate::attitude::turned_round(&traces[k].played_backwards()),
                ];
                (k, ways, out)
            })
            .collect();
        Ok(Some(LeftOut {
            traces,
            attitude,
            walks,
        }))
    }

    /// The mean error, metres, over a point a second of every walk located
    /// every way with `cfg`.
    ///
    /// # Errors
    /// As [`PlaceFilter::build`] and [`PlaceFilter::locate`].
    pub fn error(&self, cfg: PlaceConfig) -> Result<Option<f64>> {
        let mut sum = (0.0f64, 0usize);
        self.each_located(cfg, false, |_, t, from, locate| {
            crate::choose::add_walk_error(t, from, locate, &mut sum)
        })?;
        Ok((sum.1 > 0).then(|| sum.0 / sum.1 as f64))
    }

    /// Each survey walk's mean error, metres, and its points (a point a
    /// second), located as walked from its true start on a map of the
    /// others with `cfg`: `(trace index, mean, points)`. A walk whose
    /// route no other walk covers is off that map, and shows here.
    ///
    /// # Errors
    /// As [`LeftOut::error`].
    pub fn per_walk(&self, cfg: PlaceConfig) -> Result<Vec<(usize, f64, usize)>> {
        let mut out = Vec::new();
        self.each_located(cfg, true, |k, t, from, locate| {
            let mut sum = (0.0f64, 0usize);
            crate::choose::add_walk_error(t, from, locate, &mut sum)?;
            if sum.1 > 0 {
                out.push((k, sum.0 / sum.1 as f64, sum.1));
            }
            Ok(())
        })?;
        Ok(out)
    }

    /// Calls `f` for each walk left out (`alone`: as walked and by itself
    /// only; else every way, alone and with its twins), in order, with the
    /// walk's index, the way, its first sample with ground truth and its
    /// locator on the map of the others.
    fn each_located(
        &self,
        cfg: PlaceConfig,
        alone: bool,
        mut f: impl FnMut(usize, &OwnedTrace, usize, &Locate<'_>) -> Result<()>,
    ) -> Result<()> {
        for (k, ways, outs) in &self.walks {
            let outs = if alone { &outs[..1] } else { &outs[..] };
            for out in outs {
                let others: Vec<OwnedTrace> = self
                    .walks
                    .iter()
                    .filter(|(i, _, _)| !out.contains(i))
                    .map(|(i, _, _)| self.traces[*i].clone())
                    .collect();
                if others.is_empty() {
                    continue;
                }
                let map = PlaceFilter::build(&others, self.attitude, cfg)?;
                let ways = if alone { &ways[..1] } else { &ways[..] };
                for t in ways {
                    let Some(from) = t.samples.iter().position(|s| s.position.is_some()) else {
                        continue;
                    };
                    let start = t.samples[from].position;
                    f(*k, t, from, &|at: &[usize]| map.locate(t, from, start, at))?;
                }
            }
        }
        Ok(())
    }
}

/// A walk's locator on a map: the estimates at the samples asked for.
type Locate<'a> = dyn Fn(&[usize]) -> Result<Vec<[f32; 2]>> + 'a;

/// Why the board cannot hold a map (None: it can), as
/// [`crate::workflow::export::place_misfit`] says.
pub type Misfit<'a> = dyn Fn(&PlaceFilter) -> Result<Option<String>> + 'a;

/// Chooses the parameters not in `keep` on the survey: each in turn over
/// a few values ([`CANDIDATES`]), twice round, by [`LeftOut::error`]
/// (with `routes`, walks left out with their twins too), among the maps
/// of the whole survey that the board holds (`misfit`: the places' spacing
/// and merge radius make the map; a map the board cannot hold is not
/// tried).
/// Returns the config and a line saying what was chosen (the config as
/// given where the survey has fewer than two walks).
///
/// # Errors
/// As [`LeftOut`] and `misfit`.
pub fn fit(
    traces: &[OwnedTrace],
    attitude: AttitudeSource,
    base: PlaceConfig,
    keep: &[String],
    routes: bool,
    misfit: &Misfit<'_>,
) -> Result<(PlaceConfig, String)> {
    base.validate()?;
    let as_given = || {
        (
            base,
            "fewer than two survey walks: the parameters as given".to_string(),
        )
    };
    let Some(survey) = LeftOut::new(traces, attitude, base.spacing_m, routes)? else {
        return Ok(as_given());
    };
    let Some(mut best) = survey.error(base)? else {
        return Ok(as_given());
    };
    let first = best;
    let mut cfg = base;
    // The values not tried, each with the first reason.
    let mut skipped: Vec<(String, String)> = Vec::new();
    for _ in 0..2 {
        for (name, values) in CANDIDATES {
            if keep.iter().any(|k| k == name) {
                continue;
            }
            for &v in values {
                let mut c = cfg;
                set(&mut c, name, v);
                // A merge radius set by hand stays as set when the spacing
                // moves (the fit scales its own with the spacing).
                if keep.iter().any(|k| k == "merge_m") {
                    c.merge_m = cfg.merge_m;
                }
                if c == cfg {
                    continue;
                }
                if (c.spacing_m, c.merge_m) != (cfg.spacing_m, cfg.merge_m) {
                    if let Some(why) = misfit(&PlaceFilter::build(traces, attitude, c)?)? {
                        let key = format!("{name}={v}");
                        if !skipped.iter().any(|(k, _)| *k == key) {
                            skipped.push((key, why));
                        }
                        continue;
                    }
                }
                if let Some(e) = survey.error(c)? {
                    if e < best {
                        best = e;
                        cfg = c;
                    }
                }
            }
        }
    }
    Ok((
        cfg,
        format!(
            "chosen on the survey (each walk left out{}, as walked and backwards facing the way walked): {best:.2} m, the defaults' {first:.2} m{}: --no-fit{}",
            if routes { ", and with its twins" } else { "" },
            if skipped.is_empty() {
                String::new()
            } else {
                format!(
                    " (not tried, the board cannot hold the map: {})",
                    skipped
                        .iter()
                        .map(|(k, why)| format!("{k} ({why})"))
                        .collect::<Vec<_>>()
                        .join("; ")
                )
            },
            CANDIDATES
                .iter()
                .map(|(name, _)| format!(" --set {name}={}", get(&cfg, name)))
                .chain(std::iter::once(format!(" --set off_rel={}", cfg.off_rel)))
                .collect::<String>(),
        ),
    ))
}

//! The floor localiser on the host: builds the floor map (the field over
//! the floor by Gaussian-process regression from the survey, where one can
//! walk, the step model) and runs the shared particle filter
//! ([`magloc_shared::pipeline::particles`]) over a trace, the code the board
//! runs on the same stored map.
//!
//! The map, from a config's training (survey) recordings:
//!
//! - **Steps** by [`magloc_shared::pipeline::pdr::StepDetector`]; the step
//!   length is the ground-truth distance walked over the steps counted, the
//!   heading offset the circular mean of (ground-truth direction of a step
//!   minus the device's heading): the map frame's rotation to north.
//! - **Field samples**: the mean world-frame `|m_h|`, `m_z` over every block
//!   of readings, at the block's ground-truth place. A walk's own offset
//!   (a phone's calibration moves between walks) is taken off first: each
//!   walk's median difference to the others' field in the same 2 m cells,
//!   three rounds.
//! - **Field grid**: at every cell's centre, the posterior mean and standard
//!   deviation of a Gaussian process (squared-exponential kernel of length
//!   `length_m`, the samples' variance as the signal's, the spread within a
//!   cell as the noise) on the nearest samples within three lengths (Solin
//!   et al. 2018 build the same posterior with a reduced-rank basis; a local
//!   one per cell is what a grid needs).
//! - **Walkable grid**: the cells within `coverage_m` of a survey sample,
//!   and, where the dataset has a floor plan (ILC's `floor_image.png` with
//!   `floor_info.json`), its corridors (the plan's white).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use magloc_shared::pipeline::attitude::{quat, rotate, MahonyConfig};
use magloc_shared::pipeline::floormap::{FloorMap, FIELD_RANGE};
use magloc_shared::pipeline::particles::{FilterParams, ParticleFilter};
use magloc_shared::pipeline::pdr::{wrap, PdrParams, StepDetector};
use serde::{Deserialize, Serialize};

use crate::dataset::{attitudes, AttitudeSource};
use crate::import::OwnedTrace;

/// The share of a held-out walk's field variance the map must explain
/// (1 - its error over the prior's, in one channel at least) for the field
/// to weigh at all.
pub const MIN_SKILL: f64 = 0.2;

/// Which localiser `magloc export --config C` makes for a config.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Localiser {
    /// Chosen on the survey (the default): each of the others made from
    /// the survey and its walks located on maps of the rest, as walked and
    /// backwards; the least error wins ([`crate::choose`]).
    #[default]
    Auto,
    /// The floor localiser (steps, walls, the field's map): walks that go
    /// anywhere on the floor.
    Floor,
    /// The path filter: walks that repeat the survey's paths (a museum's
    /// tour, a robot's rounds), where it is better.
    Path,
    /// The place filter (`magloc places`): the survey as places walkable
    /// both ways, with steps, its parameters chosen on the survey
    /// (`[places]` sets any by hand).
    Places,
}

impl std::fmt::Display for Localiser {
    /// Its name in the config and on the command line.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match clap::ValueEnum::to_possible_value(self) {
            Some(v) => f.write_str(v.get_name()),
            None => write!(f, "{self:?}"),
        }
    }
}

/// The share of a held-out walk's places where the map (made without it)
/// must know the field for the field to weigh at all: below it the walks
/// mostly go where the survey did not, and the field's few matches there
/// pull more than they give (ILC site2/F4: 9 %).
pub const MIN_COVERAGE: f64 = 0.25;

/// Whether the floor localiser weighs the field.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum FieldUse {
    /// Where the survey says the map is informative.
    #[default]
    Auto,
    /// Always (with `filter.field_weight`).
    On,
    /// Never: steps and walls only.
    Off,
}

/// How the floor map is built (a config's `[floor]`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct FloorConfig {
    /// What `magloc export --config` makes: `auto` (chosen on the survey),
    /// or `places`, `path`, `floor` given by hand.
    pub localiser: Localiser,
    /// Whether the field weighs: `auto` (where held-out survey walks find
    /// the map informative, [`MIN_SKILL`] and [`MIN_COVERAGE`]), `on`, `off`.
    pub field: FieldUse,
    /// Side of a field cell, metres (made larger when the grid would not
    /// fit `max_field_bytes`).
    pub cell_m: f32,
    /// Side of a walkable cell, metres.
    pub walk_cell_m: f32,
    /// The Gaussian process's length scale, metres.
    pub length_m: f32,
    /// A survey sample makes the cells this near walkable, metres.
    pub coverage_m: f32,
    /// Readings per field sample.
    pub block: usize,
    /// Samples per cell's regression, at most.
    pub neighbours: usize,
    /// Largest field grid, bytes.
    pub max_field_bytes: usize,
    /// Use the dataset's floor plan when it has one.
    pub floor_plan: bool,
    /// Choose the filter's heading drift and position noise, and the
    /// attitude filter's magnetometer gain, by locating the survey's own
    /// walks (see [`HEADING_DRIFTS`], [`KP_MAGS`]); `false` keeps
    /// `filter`'s and the default gains.
    pub fit_motion: bool,
    /// The particle filter's parameters.
    pub filter: FilterParams,
}

impl FloorConfig {
    /// Refuses a value the map or the filter cannot be built with, naming
    /// its key (`floor.NAME`, `floor.filter.NAME`) and the range accepted.
    ///
    /// # Errors
    /// The first such value.
    pub fn validate(&self) -> anyhow::Result<()> {
        for (key, v, lo, hi) in [
            ("floor.cell_m", self.cell_m, 0.05, 20.0),
            ("floor.walk_cell_m", self.walk_cell_m, 0.05, 20.0),
            ("floor.length_m", self.length_m, 0.05, 100.0),
            ("floor.coverage_m", self.coverage_m, 0.0, 100.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v) && (v > 0.0 || key == "floor.coverage_m"))
            {
                anyhow::bail!("{key} = {v}: must be finite, from {lo} to {hi} m (and above 0)");
            }
        }
        for (key, v, lo, hi) in [
            ("floor.block", self.block, 1, 10_000),
            ("floor.neighbours", self.neighbours, 1, 10_000),
            ("floor.max_field_bytes", self.max_field_bytes, 16, 1 << 20),
        ] {
            if !(lo..=hi).contains(&v) {
                anyhow::bail!("{key} = {v}: must be from {lo} to {hi}");
            }
        }
        if let Some(name) = self.filter.invalid() {
            anyhow::bail!(
                "floor.{name}: out of range (particles 1 to {}; deviations, noises and weights finite and not negative; wall_weight and reseed_share from 0 to 1; estimate_radius_m above 0)",
                magloc_shared::pipeline::floormap::MAX_PARTICLES
            );
        }
        Ok(())
    }
}

impl Default for FloorConfig {
    fn default() -> Self {
        FloorConfig {
            localiser: Localiser::Auto,
            field: FieldUse::Auto,
            cell_m: 1.0,
            walk_cell_m: 0.5,
            length_m: 1.5,
            coverage_m: 2.0,
            block: 25,
            neighbours: 40,
            max_field_bytes: 64 * 1024,
            floor_plan: true,
            fit_motion: true,
            filter: FilterParams::DEFAULT,
        }
    }
}

/// The bytes of a floor map and its scalar fields; [`Floor::map`] borrows it
/// as the shared [`FloorMap`].
#[derive(Debug, Clone)]
pub struct Floor {
    /// Scalars and parameters (slices empty: see [`Floor::map`]).
    pub origin: [f32; 2],
    field_origin: [f32; 2],
    cell_m: f32,
    size: [u16; 2],
    walk_cell_m: f32,
    walk_size: [u16; 2],
    prior_mean: [f32; 2],
    prior_std: [f32; 2],
    noise: [f32; 2],
    mean: Vec<u8>,
    spread: Vec<u8>,
    walkable: Vec<u8>,
    /// The fitted step model.
    pub pdr: PdrParams,
    /// The filter's parameters.
    pub filter: FilterParams,
    /// The attitude filter's gains the steps' heading comes from (its
    /// magnetometer gain chosen with the motion; the weight file carries
    /// them to the board).
    pub mahony: MahonyConfig,
    /// What the build measured, for the reports.
    pub summary: String,
}

/// One field sample of the survey.
#[derive(Debug, Clone, Copy)]
struct FieldSample {
    pos: [f32; 2],
    field: [f32; 2],
    walk: usize,
}

/// Per sample of a trace: the device-to-world attitude and the world-frame
/// field.
type WorldFrame = (Vec<[f32; 4]>, Vec<[f32; 3]>);

fn world(t: &OwnedTrace, attitude: AttitudeSource) -> Result<WorldFrame> {
    world_with(t, attitude, MahonyConfig::default())
}

/// [`world`] with the Mahony filter's gains `mahony` (where the config's
/// attitude is the Mahony filter's).
fn world_with(
    t: &OwnedTrace,
    attitude: AttitudeSource,
    mahony: MahonyConfig,
) -> Result<WorldFrame> {
    let att = match attitude {
        AttitudeSource::Mahony => crate::attitude::orientations(t, mahony, true),
        AttitudeSource::Phone => attitudes(t, attitude)?,
    };
    let w = t
        .samples
        .iter()
        .zip(&att)
        .map(|(s, q)| rotate(quat(*q), s.mag))
        .collect();
    Ok((att, w))
}

/// The walking steps of `ev` (a trace's steps): those that end a step
/// which began at a sample with ground truth and ends at one.
fn walking_steps<'e>(
    t: &'e OwnedTrace,
    ev: &'e [(usize, magloc_shared::pipeline::pdr::StepEvent)],
) -> impl Iterator<Item = &'e magloc_shared::pipeline::pdr::StepEvent> + 'e {
    ev.windows(2)
        .filter(|pair| {
            t.samples[pair[0].0].position.is_some() && t.samples[pair[1].0].position.is_some()
        })
        .map(|pair| &pair[1].1)
}

/// The steps of a trace: `(sample index, event)`.
fn steps(
    t: &OwnedTrace,
    att: &[[f32; 4]],
    world: &[[f32; 3]],
    p: &PdrParams,
) -> Vec<(usize, magloc_shared::pipeline::pdr::StepEvent)> {
    steps_and_handled(t, att, world, p).0
}

/// [`steps`], and how many the detector refused as handling.
fn steps_and_handled(
    t: &OwnedTrace,
    att: &[[f32; 4]],
    world: &[[f32; 3]],
    p: &PdrParams,
) -> (Vec<(usize, magloc_shared::pipeline::pdr::StepEvent)>, u32) {
    let dt = 1.0 / t.sample_rate_hz;
    let mut d = StepDetector::new();
    let ev = t
        .samples
        .iter()
        .enumerate()
        .filter_map(|(i, s)| d.push(p, s.acc, att[i], world[i], dt).map(|e| (i, e)))
        .collect();
    (ev, d.handled())
}

/// Fits the step length and the heading offset on the survey: the model and
/// a line saying what was fitted.
///
/// # Errors
/// Fewer than 10 steps with ground truth, or a fit out of range.
pub fn fit_pdr(traces: &[OwnedTrace], attitude: AttitudeSource) -> Result<(PdrParams, String)> {
    let frames = traces
        .iter()
        .map(|t| world(t, attitude))
        .collect::<Result<Vec<_>>>()?;
    fit_pdr_on(traces, &frames, |t| world(t, attitude))
}

/// [`fit_pdr`]'s error for a survey with fewer than 10 steps with ground
/// truth (a robot's, a trolley's: no one walked it), which a caller that
/// can do without steps tells from the others by `downcast_ref`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooFewSteps {
    /// The steps counted.
    pub count: usize,
}

impl std::fmt::Display for TooFewSteps {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "floor map: only {} steps with ground truth in the survey; cannot fit the step model",
            self.count
        )
    }
}

impl std::error::Error for TooFewSteps {}

/// A step's tilt limit is this many times the survey's 99.5th percentile
/// of walking steps' tilt rates ([`tilt_limit`]).
pub const TILT_MARGIN: f32 = 2.0;

/// The step model's tilt limit from the survey's walking steps (those
/// between two samples with ground truth): [`TILT_MARGIN`] times their
/// 99.5th percentile of tilt rate; 0 (no limit) below 100 such steps.
///
/// Measured on the surveys here (`magloc localise`, first line): IPIN
/// floor 0's walking steps 0.25 rad/s median, 0.51 at the 99.5th
/// percentile, none above 1; its walkers' calibration figure before the
/// first reference point 3.2 rad/s median, 90 % above 1. ILC site2/F4's
/// walkers hold the phone looser: 0.50 median, 2.19 at the 99.5th.
pub fn tilt_limit(rates: &mut [f32]) -> f32 {
    if rates.len() < 100 {
        return 0.0;
    }
    rates.sort_by(f32::total_cmp);
    let k = ((rates.len() - 1) as f64 * 0.995).round() as usize;
    TILT_MARGIN * rates[k]
}

/// The fewest groups of walking steps ([`magloc_shared::pipeline::pdr::FACING_STEPS`]
/// each) of either facing from which [`facing_fit`] fits a gain.
pub const FACING_MIN_GROUPS: usize = 20;

/// The facing filter's gain and midpoint from the gait correlations of
/// the survey's groups of walking steps as walked (its walkers faced the
/// way they walked) and played backwards (the same device facing against
/// the way its walk now goes). With `r` normal of mean `mu_f` facing
/// forward and `mu_b` facing back, of one pooled spread `sigma`, a group's
/// log-likelihood ratio is `(mu_f - mu_b) / sigma^2 * (r - (mu_f + mu_b) /
/// 2)`. `(0, 0)` (the heading is never turned) where the survey's gait
/// does not tell the two apart: fewer than [`FACING_MIN_GROUPS`] groups of
/// either, or means within two standard errors of each other (or the
/// wrong way round).
///
/// Measured here (`magloc export`'s floor map line): IPIN's walkers'
/// gait flips (floor 0: 0.36 as walked, about -0.36 backwards); the
/// simulator's, whose gait has no surge, does not (0.35 both ways: what
/// correlation there is comes from the attitude filter's lag, which time
/// does not turn round).
pub fn facing_fit(fwd: &[f32], back: &[f32]) -> FacingFit {
    let stats = |r: &[f32]| {
        let n = r.len() as f64;
        let mean = r.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let var = r
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / (n - 1.0).max(1.0);
        (n, mean, var)
    };
    let (nf, mf, vf) = stats(fwd);
    let (nb, mb, vb) = stats(back);
    let mut fit = FacingFit {
        gain: 0.0,
        mid: 0.0,
        fwd: mf as f32,
        back: mb as f32,
        sd: 0.0,
    };
    if fwd.len() < FACING_MIN_GROUPS || back.len() < FACING_MIN_GROUPS {
        return fit;
    }
    let pooled = (((nf - 1.0) * vf + (nb - 1.0) * vb) / (nf + nb - 2.0)).max(1e-6);
    fit.sd = pooled.sqrt() as f32;
    let se = (vf / nf + vb / nb).sqrt();
    if mf - mb > 2.0 * se {
        fit.gain = ((mf - mb) / pooled)
            .min(f64::from(magloc_shared::pipeline::pdr::FACING_GAIN_MAX))
            as f32;
        fit.mid = ((mf + mb) / 2.0) as f32;
    }
    fit
}

/// What [`facing_fit`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FacingFit {
    /// [`PdrParams::facing_gain`].
    pub gain: f32,
    /// [`PdrParams::facing_mid`].
    pub mid: f32,
    /// The mean correlation as walked, and played backwards.
    pub fwd: f32,
    /// (See `fwd`.)
    pub back: f32,
    /// Their pooled spread.
    pub sd: f32,
}

/// [`fit_pdr`] on the traces' world frames, computed once: the tilt limit
/// from every step the detector finds, then the step length and heading
/// offset over the steps that limit keeps.
fn fit_pdr_on(
    traces: &[OwnedTrace],
    frames: &[WorldFrame],
    frame_of: impl Fn(&OwnedTrace) -> Result<WorldFrame>,
) -> Result<(PdrParams, String)> {
    let open = PdrParams {
        heading_offset: 0.0,
        ..PdrParams::DEFAULT
    };
    let mut rates = Vec::new();
    for (t, (att, w)) in traces.iter().zip(frames) {
        rates.extend(walking_steps(t, &steps(t, att, w, &open)).map(|e| e.tilt_rate));
    }
    let walking = rates.len();
    let base = PdrParams {
        max_tilt_rate: tilt_limit(&mut rates),
        ..open
    };
    let (mut dist, mut count, mut handled) = (0.0f64, 0usize, 0u32);
    let (mut s, mut c) = (0.0f64, 0.0f64);
    let mut gait = Vec::new();
    for (t, (att, w)) in traces.iter().zip(frames) {
        let (ev, h) = steps_and_handled(t, att, w, &base);
        handled += h;
        for pair in ev.windows(2) {
            let (a, b) = (pair[0].0, pair[1].0);
            let (Some(pa), Some(pb)) = (t.samples[a].position, t.samples[b].position) else {
                continue;
            };
            gait.extend(pair[1].1.gait);
            let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
            let d = dx.hypot(dy);
            dist += f64::from(d);
            count += 1;
            if d > 0.3 {
                let r = wrap(dx.atan2(dy) - pair[1].1.heading);
                s += f64::from(d) * f64::from(r.sin());
                c += f64::from(d) * f64::from(r.cos());
            }
        }
    }
    if count < 10 {
        return Err(TooFewSteps { count }.into());
    }
    let step_m = (dist / count as f64) as f32;
    let heading_offset = s.atan2(c) as f32;
    let consistency = s.hypot(c) / dist.max(1e-9);
    // The survey played backwards: the same devices facing against the
    // way their walks now go.
    let backwards = traces
        .iter()
        .map(OwnedTrace::played_backwards)
        .collect::<Vec<_>>();
    let back_frames = backwards
        .iter()
        .map(&frame_of)
        .collect::<Result<Vec<_>>>()?;
    let mut gait_back = Vec::new();
    for (t, (att, w)) in backwards.iter().zip(&back_frames) {
        gait_back.extend(walking_steps(t, &steps(t, att, w, &base)).filter_map(|e| e.gait));
    }
    let fit = facing_fit(&gait, &gait_back);
    let p = PdrParams {
        step_m,
        heading_offset,
        facing_gain: fit.gain,
        facing_mid: fit.mid,
        ..base
    };
    if let Some(name) = p.invalid() {
        bail!("floor map: fitted {name} out of range ({p:?})");
    }
    // The survey's walkers faced the way they walked: a step the fitted
    // facing filter turns round is a false alarm, and a gait that raises
    // one on the survey does not say which way the device faces well
    // enough to turn a walk's steps by (a wrong turn costs a walk its
    // way; a device held backwards is rare). Played backwards, every step
    // after the first groups should be turned.
    let turned_of = |set: &[OwnedTrace], fr: &[WorldFrame]| {
        let (mut turned, mut all) = (0usize, 0usize);
        for (t, (att, w)) in set.iter().zip(fr) {
            let ev = steps(t, att, w, &p);
            all += ev.len();
            turned += ev.iter().filter(|(_, e)| e.turned).count();
        }
        (turned, all)
    };
    let (keep, facing) = if p.facing_gain > 0.0 {
        let (false_alarms, all) = turned_of(traces, frames);
        let (found, all_back) = turned_of(&backwards, &back_frames);
        if false_alarms == 0 {
            (
                true,
                format!(
                    "facing gain {:.1} about {:.2} ({found} of {all_back} steps of the survey played backwards turned round, none as walked)",
                    p.facing_gain, p.facing_mid
                ),
            )
        } else {
            (
                false,
                format!(
                    "facing gain 0 (the fitted {:.1} turned {false_alarms} of {all} survey steps round)",
                    p.facing_gain
                ),
            )
        }
    } else {
        (
            false,
            "facing gain 0 (the gait does not tell the two facings apart)".to_string(),
        )
    };
    let p = if keep {
        p
    } else {
        PdrParams {
            facing_gain: 0.0,
            facing_mid: 0.0,
            ..p
        }
    };
    Ok((
        p,
        format!(
            "{count} survey steps, {step_m:.2} m a step, heading offset {:.1} deg (resultant {consistency:.2}), tilt limit {:.2} rad/s (from {walking} walking steps; {handled} refused as handling), {facing}; gait correlation {:.2} as walked, {:.2} backwards, +- {:.2} ({} and {} groups)",
            heading_offset.to_degrees(),
            p.max_tilt_rate,
            fit.fwd,
            fit.back,
            fit.sd,
            gait.len(),
            gait_back.len()
        ),
    ))
}

/// The field samples of the survey (from its traces' world frames), each
/// walk's offset taken off.
fn field_samples(
    traces: &[OwnedTrace],
    frames: &[WorldFrame],
    block: usize,
) -> Result<Vec<FieldSample>> {
    let mut out = Vec::new();
    for (wi, (t, (_, w))) in traces.iter().zip(frames).enumerate() {
        for (k, chunk) in w.chunks_exact(block.max(1)).enumerate() {
            let end = (k + 1) * block - 1;
            let Some(pos) = t.samples[end].position else {
                continue;
            };
            let n = chunk.len() as f32;
            let h = chunk.iter().map(|v| v[0].hypot(v[1])).sum::<f32>() / n;
            let z = chunk.iter().map(|v| v[2]).sum::<f32>() / n;
            out.push(FieldSample {
                pos,
                field: [h, z],
                walk: wi,
            });
        }
    }
    if out.is_empty() {
        bail!("floor map: no survey sample with ground truth");
    }
    // Each walk's offset: its median difference to the other walks' mean
    // field in the same 2 m cells.
    let walks = traces.len();
    let mut offset = vec![[0.0f32; 2]; walks];
    let key = |p: [f32; 2]| ((p[0] / 2.0).floor() as i64, (p[1] / 2.0).floor() as i64);
    for _ in 0..3 {
        // Per 2 m cell: (walk, field) of its samples.
        type Cells = std::collections::HashMap<(i64, i64), Vec<(usize, [f32; 2])>>;
        let mut cells: Cells = std::collections::HashMap::new();
        for s in &out {
            let o = offset[s.walk];
            cells
                .entry(key(s.pos))
                .or_default()
                .push((s.walk, [s.field[0] - o[0], s.field[1] - o[1]]));
        }
        let mut diffs: Vec<[Vec<f32>; 2]> = vec![[Vec::new(), Vec::new()]; walks];
        for s in &out {
            let others: Vec<&(usize, [f32; 2])> = cells[&key(s.pos)]
                .iter()
                .filter(|(w, _)| *w != s.walk)
                .collect();
            if others.is_empty() {
                continue;
            }
            for c in 0..2 {
                let m = others.iter().map(|(_, f)| f[c]).sum::<f32>() / others.len() as f32;
                diffs[s.walk][c].push(s.field[c] - m);
            }
        }
        for (w, d) in diffs.iter_mut().enumerate() {
            for c in 0..2 {
                if d[c].len() >= 5 {
                    d[c].sort_by(f32::total_cmp);
                    offset[w][c] = d[c][d[c].len() / 2];
                }
            }
        }
        for c in 0..2 {
            let m = offset.iter().map(|o| o[c]).sum::<f32>() / walks as f32;
            offset.iter_mut().for_each(|o| o[c] -= m);
        }
    }
    for s in &mut out {
        let o = offset[s.walk];
        s.field = [s.field[0] - o[0], s.field[1] - o[1]];
    }
    Ok(out)
}

/// The cells of a grid (`origin`, `size` cells of `wc` metres) that a
/// floor plan ([`ilc_floor_plan`]) makes walkable: a cell is when most of
/// the plan's pixels in it are, and when most of its neighbours are (the
/// labels' holes).
fn plan_grid(
    plan: &(Vec<u8>, f32, f32, usize, usize),
    origin: [f32; 2],
    size: [usize; 2],
    wc: f32,
) -> Vec<bool> {
    let (px, width, height, w, h) = plan;
    let [nx, ny] = size;
    let mut walk = vec![false; nx * ny];
    // A cell is walkable when most of the plan's pixels in it are.
    let mut votes = vec![(0u32, 0u32); nx * ny];
    for v in 0..*h {
        for u in 0..*w {
            let x = (u as f32 + 0.5) / *w as f32 * width;
            let y = (1.0 - (v as f32 + 0.5) / *h as f32) * height;
            let ix = ((x - origin[0]) / wc) as usize;
            let iy = ((y - origin[1]) / wc) as usize;
            if ix < nx && iy < ny {
                let e = &mut votes[iy * nx + ix];
                match px[v * w + u] {
                    1 => e.0 += 1,
                    0 => e.1 += 1,
                    _ => {}
                }
            }
        }
    }
    for (c, (yes, no)) in walk.iter_mut().zip(&votes) {
        *c = *yes > 0 && yes >= no;
    }
    // Labels leave holes: a cell most of whose neighbours are
    // walkable is.
    let before = walk.clone();
    for iy in 1..ny.saturating_sub(1) {
        for ix in 1..nx.saturating_sub(1) {
            let i = iy * nx + ix;
            let around = [
                i - nx - 1,
                i - nx,
                i - nx + 1,
                i - 1,
                i + 1,
                i + nx - 1,
                i + nx,
                i + nx + 1,
            ]
            .iter()
            .filter(|j| before[**j])
            .count();
            if !before[i] && around >= 5 {
                walk[i] = true;
            }
        }
    }
    walk
}

/// A floor plan's walkable cells on a grid of `wc` metres from the plan's
/// corner (0, 0): `(cells, [nx, ny])`, row by row from y = 0.
///
/// # Errors
/// An unreadable plan (its `floor_info.json` or `floor_image.png`).
pub fn floor_plan_cells(dir: &Path, wc: f32) -> Result<(Vec<bool>, [usize; 2])> {
    let plan = ilc_floor_plan(dir)?;
    let size = [(plan.1 / wc).ceil() as usize, (plan.2 / wc).ceil() as usize];
    Ok((plan_grid(&plan, [0.0, 0.0], size, wc), size))
}

/// The floor plan of an ILC floor: `(walkable, width_m, height_m, pixels
/// wide, pixels high)`, per pixel 1 walkable (a corridor), 0 not (a shop,
/// outside), 2 no vote (a label, a line); row 0 at the top (the map's
/// largest y).
fn ilc_floor_plan(dir: &Path) -> Result<(Vec<u8>, f32, f32, usize, usize)> {
    let info_path = dir.join("floor_info.json");
    let text = std::fs::read_to_string(&info_path)
        .with_context(|| format!("{}: cannot read", info_path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{}: not JSON", info_path.display()))?;
    let dim = |k: &str| -> Result<f32> {
        let x = v["map_info"][k]
            .as_f64()
            .with_context(|| format!("{}: no number at map_info.{k}", info_path.display()))?;
        if !(x.is_finite() && x > 0.0) {
            bail!(
                "{}: map_info.{k} = {x}: must be positive",
                info_path.display()
            );
        }
        Ok(x as f32)
    };
    let (width, height) = (dim("width")?, dim("height")?);
    let img_path = dir.join("floor_image.png");
    let img = image::open(&img_path)
        .with_context(|| format!("{}: cannot read the floor plan", img_path.display()))?
        .to_rgba8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    // Corridors are transparent, shops coloured, labels and outlines dark;
    // outside the building is transparent too: what is reached from the
    // image's border through transparent pixels is outside.
    let clear: Vec<bool> = img.pixels().map(|p| p[3] < 128).collect();
    let dark: Vec<bool> = img
        .pixels()
        .map(|p| p[3] >= 128 && p[0].max(p[1]).max(p[2]) < 160)
        .collect();
    let mut outside = vec![false; w * h];
    let mut todo: Vec<usize> = Vec::new();
    for u in 0..w {
        todo.push(u);
        todo.push((h - 1) * w + u);
    }
    for v in 0..h {
        todo.push(v * w);
        todo.push(v * w + w - 1);
    }
    while let Some(i) = todo.pop() {
        if outside[i] || !clear[i] {
            continue;
        }
        outside[i] = true;
        let (u, v) = (i % w, i / w);
        if u > 0 {
            todo.push(i - 1);
        }
        if u + 1 < w {
            todo.push(i + 1);
        }
        if v > 0 {
            todo.push(i - w);
        }
        if v + 1 < h {
            todo.push(i + w);
        }
    }
    // 1: walkable, 0: not, 2: a label or a line (no vote).
    let walk = (0..w * h)
        .map(|i| {
            if clear[i] {
                u8::from(!outside[i])
            } else if dark[i] {
                2
            } else {
                0
            }
        })
        .collect();
    Ok((walk, width, height, w, h))
}

/// Where the dataset keeps a floor plan for traces under `dir`, if it does.
pub fn floor_plan_dir(format: &str, dir: &Path) -> Option<PathBuf> {
    if format != "ilc" {
        return None;
    }
    let up = dir.parent()?;
    (up.join("floor_info.json").is_file() && up.join("floor_image.png").is_file())
        .then(|| up.to_path_buf())
}

impl Floor {
    /// Builds the map from survey traces.
    ///
    /// # Errors
    /// Too few steps or samples with ground truth, an unreadable floor plan,
    /// a grid too large.
    pub fn build(
        traces: &[OwnedTrace],
        attitude: AttitudeSource,
        cfg: &FloorConfig,
        plan: Option<&Path>,
    ) -> Result<Self> {
        if let Some(name) = cfg.filter.invalid() {
            bail!("[floor] {name} out of range");
        }
        for (name, v) in [
            ("cell_m", cfg.cell_m),
            ("walk_cell_m", cfg.walk_cell_m),
            ("length_m", cfg.length_m),
            ("coverage_m", cfg.coverage_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("[floor] {name} = {v}: must be positive");
            }
        }
        if cfg.block == 0 || cfg.neighbours == 0 {
            bail!("[floor] block and neighbours must be at least 1");
        }
        // The attitude filter over every survey trace, once for both fits.
        let frames = traces
            .iter()
            .map(|t| world(t, attitude))
            .collect::<Result<Vec<_>>>()?;
        let (pdr, pdr_summary) = fit_pdr_on(traces, &frames, |t| world(t, attitude))?;
        let samples = field_samples(traces, &frames, cfg.block)?;
        // The extents: the survey's, and the plan's.
        let mut lo = [f32::INFINITY; 2];
        let mut hi = [f32::NEG_INFINITY; 2];
        for s in &samples {
            for c in 0..2 {
                lo[c] = lo[c].min(s.pos[c]);
                hi[c] = hi[c].max(s.pos[c]);
            }
        }
        let survey_lo = lo;
        let survey_hi = hi;
        let plan = match plan {
            Some(dir) if cfg.floor_plan => Some(ilc_floor_plan(dir)?),
            _ => None,
        };
        let margin = cfg.coverage_m + cfg.walk_cell_m;
        let (origin, walk_hi) = match &plan {
            Some((_, w, h, _, _)) => (
                [lo[0].min(0.0) - margin, lo[1].min(0.0) - margin],
                [hi[0].max(*w) + margin, hi[1].max(*h) + margin],
            ),
            None => (
                [lo[0] - margin, lo[1] - margin],
                [hi[0] + margin, hi[1] + margin],
            ),
        };
        let wc = cfg.walk_cell_m;
        let walk_size = [
            ((walk_hi[0] - origin[0]) / wc).ceil() as usize,
            ((walk_hi[1] - origin[1]) / wc).ceil() as usize,
        ];
        if walk_size[0] > usize::from(u16::MAX) || walk_size[1] > usize::from(u16::MAX) {
            bail!("floor map: walkable grid {walk_size:?} too large; raise [floor] walk_cell_m");
        }
        let (nx, ny) = (walk_size[0], walk_size[1]);
        let mut walk = match &plan {
            Some(plan) => plan_grid(plan, origin, [nx, ny], wc),
            None => vec![false; nx * ny],
        };
        let plan_cells = walk.iter().filter(|c| **c).count();
        let on_plan = samples
            .iter()
            .filter(|s| {
                let ix = ((s.pos[0] - origin[0]) / wc) as usize;
                let iy = ((s.pos[1] - origin[1]) / wc) as usize;
                ix < nx && iy < ny && walk[iy * nx + ix]
            })
            .count();
        let r = (cfg.coverage_m / wc).ceil() as i64;
        let r2 = cfg.coverage_m * cfg.coverage_m;
        for s in &samples {
            let cx = ((s.pos[0] - origin[0]) / wc) as i64;
            let cy = ((s.pos[1] - origin[1]) / wc) as i64;
            for iy in (cy - r).max(0)..=(cy + r).min(ny as i64 - 1) {
                for ix in (cx - r).max(0)..=(cx + r).min(nx as i64 - 1) {
                    let x = origin[0] + (ix as f32 + 0.5) * wc;
                    let y = origin[1] + (iy as f32 + 0.5) * wc;
                    if (x - s.pos[0]).powi(2) + (y - s.pos[1]).powi(2) <= r2 {
                        walk[iy as usize * nx + ix as usize] = true;
                    }
                }
            }
        }
        let mut walkable = vec![0u8; (nx * ny).div_ceil(8)];
        for (i, c) in walk.iter().enumerate() {
            if *c {
                walkable[i / 8] |= 1 << (i % 8);
            }
        }
        // The field grid over the survey's extent (three lengths around it).
        let pad = 3.0 * cfg.length_m;
        let field_origin = [survey_lo[0] - pad, survey_lo[1] - pad];
        let span = [
            survey_hi[0] - survey_lo[0] + 2.0 * pad,
            survey_hi[1] - survey_lo[1] + 2.0 * pad,
        ];
        let mut cell_m = cfg.cell_m;
        let bytes_at = |c: f32| 3.0 * (span[0] / c).ceil() * (span[1] / c).ceil();
        while bytes_at(cell_m) > cfg.max_field_bytes as f32 {
            cell_m *= 1.1;
        }
        let size = [
            (span[0] / cell_m).ceil() as usize,
            (span[1] / cell_m).ceil() as usize,
        ];
        let gp = Gp::new(&samples, cfg);
        let cv = cross_validate(&gp, traces.len());
        let (mean, spread, prior_mean, prior_std) = gp_grid(&gp, field_origin, cell_m, size);
        // The evidence's noise: what the held-out walks say the map's error
        // is where it knows the field, less the posterior's own variance.
        // A map no better than the prior there says nothing: field off.
        let mut noise = [0.0f32; 2];
        let mut skill = [0.0f64; 2];
        for c in 0..2 {
            let s2 = f64::from(prior_std[c]).powi(2);
            skill[c] = 1.0 - cv.map_mse[c] / cv.prior_mse[c].max(1e-9);
            let n2 = (cv.map_mse[c] - cv.var * s2).max(0.0025 * s2);
            noise[c] = n2.sqrt() as f32;
        }
        let mut filter = cfg.filter;
        let coverage = cv.points as f64 / samples.len() as f64;
        let field_on = match cfg.field {
            FieldUse::Auto => {
                cv.points >= 20 && coverage >= MIN_COVERAGE && skill.iter().any(|k| *k >= MIN_SKILL)
            }
            FieldUse::On => true,
            FieldUse::Off => false,
        };
        if !field_on {
            filter.field_weight = 0.0;
        }
        let known = spread.iter().filter(|s| **s < 128).count();
        let summary = format!(
            "{pdr_summary}; held-out survey walks: the map's error {:.2}/{:.2} against the prior's {:.2}/{:.2} at {} points, {:.0}% of the survey's (skill {:.2}/{:.2}: field {}); {} field samples, field grid {}x{} of {cell_m:.2} m ({known} cells known to better than half the prior's spread), prior {:.1}/{:.1} +- {:.1}/{:.1}, noise {:.2}/{:.2}; walkable {} of {} cells of {wc} m ({} from the floor plan{})",
            cv.map_mse[0].sqrt(),
            cv.map_mse[1].sqrt(),
            cv.prior_mse[0].sqrt(),
            cv.prior_mse[1].sqrt(),
            cv.points,
            100.0 * coverage,
            skill[0],
            skill[1],
            if field_on { "on" } else { "off" },
            samples.len(),
            size[0],
            size[1],
            prior_mean[0],
            prior_mean[1],
            prior_std[0],
            prior_std[1],
            noise[0],
            noise[1],
            walk.iter().filter(|c| **c).count(),
            nx * ny,
            plan_cells,
            match &plan {
                Some(_) => format!(
                    ", {:.0}% of the survey's samples on the plan's corridors",
                    100.0 * on_plan as f32 / samples.len() as f32
                ),
                None => String::new(),
            },
        );
        let mut floor = Floor {
            origin,
            field_origin,
            cell_m,
            size: [size[0] as u16, size[1] as u16],
            walk_cell_m: wc,
            walk_size: [nx as u16, ny as u16],
            prior_mean,
            prior_std,
            noise,
            mean,
            spread,
            walkable,
            pdr,
            filter,
            mahony: MahonyConfig::default(),
            summary,
        };
        floor
            .map()
            .check()
            .map_err(|e| anyhow::anyhow!("floor map: {e}"))?;
        if cfg.fit_motion {
            // Each magnetometer gain with its own steps (their heading
            // offset is the gain's) and motion; the least survey error wins.
            let gains: &[f32] = match attitude {
                AttitudeSource::Mahony => &KP_MAGS,
                AttitudeSource::Phone => &KP_MAGS[..1],
            };
            let mut best: Option<(f64, f32, PdrParams, FilterParams, String)> = None;
            let mut scores = Vec::new();
            for &kp_mag in gains {
                let mahony = MahonyConfig {
                    kp_mag,
                    ..MahonyConfig::default()
                };
                // The default gain's frames and steps are the map's own.
                let own;
                let (fr, pdr): (&[WorldFrame], PdrParams) = if mahony == MahonyConfig::default() {
                    (&frames, floor.pdr)
                } else {
                    own = traces
                        .iter()
                        .map(|t| world_with(t, attitude, mahony))
                        .collect::<Result<Vec<_>>>()?;
                    match fit_pdr_on(traces, &own, |t| world_with(t, attitude, mahony)) {
                        Ok((p, _)) => (&own, p),
                        Err(_) => continue,
                    }
                };
                let trial = FloorMap { pdr, ..floor.map() };
                let (filter, line, mean) = fit_motion(&trial, traces, fr);
                scores.push(format!("{kp_mag}: {mean:.2} m"));
                if best.as_ref().is_none_or(|b| mean < b.0) {
                    best = Some((mean, kp_mag, pdr, filter, line));
                }
            }
            if let Some((_, kp_mag, pdr, filter, line)) = best {
                if kp_mag != floor.mahony.kp_mag {
                    floor.summary.push_str(&format!(
                        "; steps again with the gain chosen: {:.2} m a step, heading offset {:.1} deg, tilt limit {:.2} rad/s",
                        pdr.step_m,
                        pdr.heading_offset.to_degrees(),
                        pdr.max_tilt_rate
                    ));
                }
                floor.mahony.kp_mag = kp_mag;
                floor.pdr = pdr;
                floor.filter = filter;
                floor.summary.push_str("; ");
                floor.summary.push_str(&line);
                if gains.len() > 1 {
                    floor.summary.push_str(&format!(
                        "; magnetometer gain kp_mag {kp_mag} (survey error by gain: {})",
                        scores.join(", ")
                    ));
                }
            }
        }
        Ok(floor)
    }

    /// The map of `traces` with `like`'s filter, attitude gains and field
    /// use, no motion fit (the steps fitted on `traces` with `like`'s
    /// gains): the map a survey's walks left out are located on when the
    /// localisers are compared ([`crate::choose`]).
    ///
    /// # Errors
    /// As [`Floor::build`].
    pub fn build_like(
        traces: &[OwnedTrace],
        attitude: AttitudeSource,
        cfg: &FloorConfig,
        plan: Option<&Path>,
        like: &Floor,
    ) -> Result<Self> {
        let cfg = FloorConfig {
            fit_motion: false,
            field: if like.filter.field_weight > 0.0 {
                FieldUse::On
            } else {
                FieldUse::Off
            },
            filter: like.filter,
            ..cfg.clone()
        };
        let mut floor = Floor::build(traces, attitude, &cfg, plan)?;
        if like.mahony != floor.mahony {
            let frames = traces
                .iter()
                .map(|t| world_with(t, attitude, like.mahony))
                .collect::<Result<Vec<_>>>()?;
            floor.pdr = fit_pdr_on(traces, &frames, |t| world_with(t, attitude, like.mahony))?.0;
            floor.mahony = like.mahony;
        }
        Ok(floor)
    }

    /// The map as the board reads it.
    pub fn map(&self) -> FloorMap<'_> {
        FloorMap {
            origin: self.origin,
            field_origin: self.field_origin,
            cell_m: self.cell_m,
            size: self.size,
            walk_cell_m: self.walk_cell_m,
            walk_size: self.walk_size,
            prior_mean: self.prior_mean,
            prior_std: self.prior_std,
            noise: self.noise,
            mean: &self.mean,
            spread: &self.spread,
            walkable: &self.walkable,
            pdr: self.pdr,
            filter: self.filter,
            packed: None,
        }
    }

    /// Bytes of the stored grids.
    pub fn stored_bytes(&self) -> usize {
        self.mean.len() + self.spread.len() + self.walkable.len()
    }
}

/// A local Gaussian process over the survey's field samples, on values
/// standardised by the prior.
struct Gp<'s> {
    samples: &'s [FieldSample],
    hash: std::collections::HashMap<(i64, i64), Vec<usize>>,
    length: f32,
    /// Noise variance over signal variance.
    nr: f64,
    prior_mean: [f32; 2],
    prior_std: [f32; 2],
    neighbours: usize,
}

impl<'s> Gp<'s> {
    fn new(samples: &'s [FieldSample], cfg: &FloorConfig) -> Self {
        let n = samples.len() as f64;
        let mut prior_mean = [0.0f32; 2];
        let mut prior_std = [0.0f32; 2];
        for c in 0..2 {
            let m = samples.iter().map(|s| f64::from(s.field[c])).sum::<f64>() / n;
            let v = samples
                .iter()
                .map(|s| (f64::from(s.field[c]) - m).powi(2))
                .sum::<f64>()
                / n;
            prior_mean[c] = m as f32;
            prior_std[c] = (v.sqrt() as f32).max(0.1);
        }
        // The regression's noise: the spread of samples within 0.5 m cells.
        let mut cells: std::collections::HashMap<(i64, i64), Vec<[f32; 2]>> =
            std::collections::HashMap::new();
        for s in samples {
            cells
                .entry((
                    (s.pos[0] / 0.5).floor() as i64,
                    (s.pos[1] / 0.5).floor() as i64,
                ))
                .or_default()
                .push(s.field);
        }
        let mut nr = 1e-3f64;
        for c in 0..2 {
            let (mut ss, mut dof) = (0.0f64, 0usize);
            for v in cells.values().filter(|v| v.len() > 1) {
                let m = v.iter().map(|f| f64::from(f[c])).sum::<f64>() / v.len() as f64;
                ss += v.iter().map(|f| (f64::from(f[c]) - m).powi(2)).sum::<f64>();
                dof += v.len() - 1;
            }
            let var = if dof > 0 {
                ss / dof as f64
            } else {
                0.09 * f64::from(prior_std[c]).powi(2)
            };
            nr = nr.max(var / f64::from(prior_std[c]).powi(2));
        }
        let l = cfg.length_m;
        let mut hash: std::collections::HashMap<(i64, i64), Vec<usize>> =
            std::collections::HashMap::new();
        for (i, s) in samples.iter().enumerate() {
            hash.entry(((s.pos[0] / l).floor() as i64, (s.pos[1] / l).floor() as i64))
                .or_default()
                .push(i);
        }
        Gp {
            samples,
            hash,
            length: l,
            nr: nr.min(1.0),
            prior_mean,
            prior_std,
            neighbours: cfg.neighbours,
        }
    }

    /// The posterior at `p` from the samples within three lengths (not
    /// those of walk `skip`): standardised means and the variance over the
    /// prior's (None: no sample near).
    fn at(&self, p: [f32; 2], skip: Option<usize>) -> Option<([f64; 2], f64)> {
        let l = self.length;
        let (kx, ky) = ((p[0] / l).floor() as i64, (p[1] / l).floor() as i64);
        let reach = 3.0 * l;
        let mut near: Vec<(f32, usize)> = Vec::new();
        for dy in -3..=3 {
            for dx in -3..=3 {
                if let Some(v) = self.hash.get(&(kx + dx, ky + dy)) {
                    for &i in v {
                        let s = &self.samples[i];
                        if Some(s.walk) == skip {
                            continue;
                        }
                        let d = (s.pos[0] - p[0]).hypot(s.pos[1] - p[1]);
                        if d <= reach {
                            near.push((d, i));
                        }
                    }
                }
            }
        }
        if near.is_empty() {
            return None;
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.truncate(self.neighbours);
        let m = near.len();
        let pts: Vec<[f32; 2]> = near.iter().map(|(_, i)| self.samples[*i].pos).collect();
        let inv2l2 = 1.0 / (2.0 * f64::from(l) * f64::from(l));
        let kf = |a: [f32; 2], b: [f32; 2]| {
            let d2 = f64::from(a[0] - b[0]).powi(2) + f64::from(a[1] - b[1]).powi(2);
            (-d2 * inv2l2).exp()
        };
        let kmat = nalgebra::DMatrix::<f64>::from_fn(m, m, |i, j| {
            kf(pts[i], pts[j]) + if i == j { self.nr } else { 0.0 }
        });
        let chol = kmat.cholesky()?;
        let kstar = nalgebra::DVector::<f64>::from_fn(m, |i, _| kf(pts[i], p));
        let v = chol.solve(&kstar);
        let var = (1.0 - kstar.dot(&v)).clamp(0.0, 1.0);
        let mut z = [0.0f64; 2];
        for (c, zc) in z.iter_mut().enumerate() {
            let y = nalgebra::DVector::<f64>::from_fn(m, |i, _| {
                f64::from(
                    (self.samples[near[i].1].field[c] - self.prior_mean[c]) / self.prior_std[c],
                )
            });
            *zc = v.dot(&y);
        }
        Some((z, var))
    }
}

/// What leaving each survey walk out of the map says of it, at the held-out
/// walks' samples where the map knows the field (variance under a quarter
/// of the prior's), each walk's median offset taken off: per channel the
/// mean squared error of the map and of the prior, the mean posterior
/// variance (over the prior's), and the number of points.
struct CrossValidation {
    map_mse: [f64; 2],
    prior_mse: [f64; 2],
    var: f64,
    points: usize,
}

fn cross_validate(gp: &Gp<'_>, walks: usize) -> CrossValidation {
    let (mut se, mut s0, mut sv, mut k) = ([0.0f64; 2], [0.0f64; 2], 0.0f64, 0usize);
    for w in 0..walks {
        let mut res: Vec<([f64; 2], [f64; 2], f64)> = Vec::new();
        for s in gp.samples.iter().filter(|s| s.walk == w) {
            let Some((z, var)) = gp.at(s.pos, Some(w)) else {
                continue;
            };
            if var > 0.25 {
                continue;
            }
            let mut r = ([0.0; 2], [0.0; 2], var);
            for (c, zc) in z.iter().enumerate() {
                let sd = f64::from(gp.prior_std[c]);
                let y = f64::from(s.field[c] - gp.prior_mean[c]);
                r.0[c] = y - zc * sd;
                r.1[c] = y;
            }
            res.push(r);
        }
        if res.len() < 5 {
            continue;
        }
        for c in 0..2 {
            for which in 0..2 {
                let mut v: Vec<f64> = res
                    .iter()
                    .map(|r| if which == 0 { r.0[c] } else { r.1[c] })
                    .collect();
                v.sort_by(f64::total_cmp);
                let off = v[v.len() / 2];
                let sum: f64 = v.iter().map(|x| (x - off).powi(2)).sum();
                if which == 0 {
                    se[c] += sum;
                } else {
                    s0[c] += sum;
                }
            }
        }
        sv += res.iter().map(|r| r.2).sum::<f64>();
        k += res.len();
    }
    let n = k.max(1) as f64;
    CrossValidation {
        map_mse: [se[0] / n, se[1] / n],
        prior_mse: [s0[0] / n, s0[1] / n],
        var: sv / n,
        points: k,
    }
}

type Grid = (Vec<u8>, Vec<u8>, [f32; 2], [f32; 2]);

/// The Gaussian-process grid: codes of the posterior means, spreads, and
/// the prior's mean and standard deviation.
fn gp_grid(gp: &Gp<'_>, origin: [f32; 2], cell_m: f32, size: [usize; 2]) -> Grid {
    let cells = size[0] * size[1];
    let mut mean = vec![0u8; 2 * cells];
    let mut spread = vec![255u8; cells];
    for iy in 0..size[1] {
        for ix in 0..size[0] {
            let p = [
                origin[0] + (ix as f32 + 0.5) * cell_m,
                origin[1] + (iy as f32 + 0.5) * cell_m,
            ];
            let Some((z, var)) = gp.at(p, None) else {
                continue;
            };
            let cell = iy * size[0] + ix;
            spread[cell] = (var.sqrt() * 255.0).round() as u8;
            for c in 0..2 {
                let code = (z[c] * 127.0 / f64::from(FIELD_RANGE))
                    .round()
                    .clamp(-127.0, 127.0) as i8;
                mean[2 * cell + c] = code as u8;
            }
        }
    }
    (mean, spread, gp.prior_mean, gp.prior_std)
}

/// The filter's positions over a trace, every `every` readings (from the
/// `every`-th), with the world-frame field from `attitude`: `(sample index,
/// estimate)`. From `start` (None: no start).
///
/// # Errors
/// The attitude's.
pub fn locate(
    floor: &Floor,
    t: &OwnedTrace,
    attitude: AttitudeSource,
    start: Option<[f32; 2]>,
    seed: u32,
    every: usize,
) -> Result<Vec<(usize, [f32; 2])>> {
    let frame = world_with(t, attitude, floor.mahony)?;
    Ok(locate_on(&floor.map(), t, &frame, start, seed, every))
}

/// The filter's estimates at the samples `at` (sorted) of `t`, its steps
/// taken from sample `from` on (the detector runs from the first reading),
/// from `start` (None: no start); a sample before the first step takes the
/// start's estimate.
///
/// # Errors
/// The attitude's.
pub fn locate_at(
    floor: &Floor,
    t: &OwnedTrace,
    attitude: AttitudeSource,
    from: usize,
    start: Option<[f32; 2]>,
    seed: u32,
    at: &[usize],
) -> Result<Vec<[f32; 2]>> {
    let frame = world_with(t, attitude, floor.mahony)?;
    let mut out = Vec::with_capacity(at.len());
    let mut next = at.iter().peekable();
    let last = run_on(&floor.map(), t, &frame, start, seed, from, |i, estimate| {
        while next.next_if(|&&q| q <= i).is_some() {
            out.push(estimate());
        }
        next.peek().is_some()
    });
    out.resize(at.len(), last);
    Ok(out)
}

/// The particle filter over `t`'s readings with the world frame `(att,
/// w)`, from `start`, its steps taken from sample `from` on (the detector
/// runs from the first reading); after each reading, `after(index,
/// estimate)`, and the run stops when it says false. Returns the estimate
/// where it stopped.
fn run_on(
    map: &FloorMap<'_>,
    t: &OwnedTrace,
    (att, w): &WorldFrame,
    start: Option<[f32; 2]>,
    seed: u32,
    from: usize,
    mut after: impl FnMut(usize, &dyn Fn() -> [f32; 2]) -> bool,
) -> [f32; 2] {
    let map = *map;
    let mut f = ParticleFilter::new(&map, seed);
    let n = f.len();
    let mut state = vec![0.0f32; ParticleFilter::state_words(n)];
    let mut scratch = vec![0.0f32; ParticleFilter::scratch_words(n)];
    f.start(&map, &mut state, start);
    let mut d = StepDetector::new();
    let dt = 1.0 / t.sample_rate_hz;
    for (i, s) in t.samples.iter().enumerate() {
        if let Some(e) = d.push(&map.pdr, s.acc, att[i], w[i], dt) {
            if i >= from {
                f.step(&map, &mut state, &mut scratch, &e);
            }
        }
        if !after(i, &|| f.estimate(&map, &state)) {
            break;
        }
    }
    f.estimate(&map, &state)
}

/// [`locate`] on a trace's world frame, computed once.
fn locate_on(
    map: &FloorMap<'_>,
    t: &OwnedTrace,
    frame: &WorldFrame,
    start: Option<[f32; 2]>,
    seed: u32,
    every: usize,
) -> Vec<(usize, [f32; 2])> {
    let mut out = Vec::new();
    run_on(map, t, frame, start, seed, 0, |i, estimate| {
        if (i + 1) % every.max(1) == 0 {
            out.push((i, estimate()));
        }
        true
    });
    out
}

/// The heading drifts per step the motion fit (`[floor] fit_motion`) tries,
/// radians: each survey walk is located with every pair of these and
/// [`POS_NOISES_M`], and the pair with the least mean error is kept.
pub const HEADING_DRIFTS: [f32; 4] = [0.005, 0.01, 0.02, 0.04];
/// The position noises per step it tries, metres.
pub const POS_NOISES_M: [f32; 4] = [0.05, 0.1, 0.2, 0.4];
/// Start draws per survey walk in the motion fit.
const FIT_DRAWS: u32 = 3;
/// The attitude filter's magnetometer gains (`MahonyConfig::kp_mag`) the
/// motion fit tries, the default first: a building whose steel pulls the
/// compass wants the gyroscope's heading (0: the heading set at the first
/// reading, then the gyroscope's; the particles' own heading spread and
/// the walls take up its offset), one whose compass holds wants it pulled
/// back to north. Measured with the floor localiser (`magloc localise`,
/// five draws, the motion fitted for each gain): ILC site2/F4 5.14 m at
/// 0.2, 5.09 at 0.02, 4.67 at 0; IPIN floor 0 1.25, 2.25, 11.80 m.
pub const KP_MAGS: [f32; 3] = [0.2, 0.02, 0.0];

/// Chooses the filter's motion noise (heading drift, position noise per
/// step) on the survey: each survey walk is located from its first ground
/// truth plus the filter's own start spread (`start_sigma_m`, three draws),
/// with steps and walls only (the map holds the walk's own field, so the
/// field would flatter it), for every pair of [`HEADING_DRIFTS`] and
/// [`POS_NOISES_M`]; the pair with the least mean error at the walks'
/// ground truth (once a second) is kept. A real phone's heading holds
/// better than the simulator's gyroscope bias lets it, and the fit says
/// so. Returns the map's parameters with the pair, and a line saying what
/// was fitted.
fn fit_motion(
    map: &FloorMap<'_>,
    traces: &[OwnedTrace],
    frames: &[WorldFrame],
) -> (FilterParams, String, f64) {
    let mut best: Option<(f64, FilterParams)> = None;
    let mut table = Vec::new();
    for hd in HEADING_DRIFTS {
        for pn in POS_NOISES_M {
            let filter = FilterParams {
                heading_drift: hd,
                pos_noise_m: pn,
                ..map.filter
            };
            let trial = FloorMap {
                filter: FilterParams {
                    field_weight: 0.0,
                    ..filter
                },
                ..*map
            };
            let (mut sum, mut n) = (0.0f64, 0usize);
            for draw in 1..=FIT_DRAWS {
                let mut rng = crate::sim::rng::Rng::new(u64::from(draw) ^ 0xf17);
                for (t, frame) in traces.iter().zip(frames) {
                    let Some(first) = t.samples.iter().find_map(|s| s.position) else {
                        continue;
                    };
                    let start = rng.around(first, f64::from(map.filter.start_sigma_m));
                    let rate = t.sample_rate_hz.round().max(1.0) as usize;
                    for (i, p) in locate_on(&trial, t, frame, Some(start), draw, rate) {
                        if let Some(g) = t.samples[i].position {
                            sum += f64::from((p[0] - g[0]).hypot(p[1] - g[1]));
                            n += 1;
                        }
                    }
                }
            }
            let mean = sum / n.max(1) as f64;
            table.push(format!("{hd}/{pn}: {mean:.2}"));
            if best.as_ref().is_none_or(|(m, _)| mean < *m) {
                best = Some((mean, filter));
            }
        }
    }
    let (mean, filter) = best.unwrap_or((f64::NAN, map.filter));
    (
        filter,
        format!(
            "motion fitted on the survey's walks (steps and walls, {FIT_DRAWS} starts each): heading drift {} rad, position noise {} m a step ({mean:.2} m; heading drift/position noise: {})",
            filter.heading_drift,
            filter.pos_noise_m,
            table.join(", ")
        ),
        mean,
    )
}

/// Dead reckoning alone: the same steps from `start`, no field, no walls,
/// the heading from the Mahony filter with `mahony` (a floor's own gains).
///
/// # Errors
/// The attitude's.
pub fn dead_reckoning(
    pdr: &PdrParams,
    t: &OwnedTrace,
    attitude: AttitudeSource,
    mahony: MahonyConfig,
    start: [f32; 2],
    every: usize,
) -> Result<Vec<(usize, [f32; 2])>> {
    let (att, w) = world_with(t, attitude, mahony)?;
    let mut d = StepDetector::new();
    let dt = 1.0 / t.sample_rate_hz;
    let mut p = start;
    let mut out = Vec::new();
    for (i, s) in t.samples.iter().enumerate() {
        if let Some(e) = d.push(pdr, s.acc, att[i], w[i], dt) {
            p[0] += e.length * e.heading.sin();
            p[1] += e.length * e.heading.cos();
        }
        if (i + 1) % every.max(1) == 0 {
            out.push((i, p));
        }
    }
    Ok(out)
}

/// How well the map predicts a walk's field at its true places: over the
/// steps of `traces` whose place the map knows (spread under one half),
/// the RMS of (step field minus the map's mean) and of (step field minus
/// the prior's mean), per channel, after each walk's own median offset to
/// the map; and the number of such steps and of all steps.
///
/// # Errors
/// The attitude's.
pub fn map_fit(
    floor: &Floor,
    traces: &[OwnedTrace],
    attitude: AttitudeSource,
) -> Result<([f32; 2], [f32; 2], usize, usize)> {
    let map = floor.map();
    let (mut se, mut s0, mut k, mut all) = ([0.0f64; 2], [0.0f64; 2], 0usize, 0usize);
    for t in traces {
        let (att, w) = world_with(t, attitude, floor.mahony)?;
        let mut res: Vec<([f32; 2], [f32; 2])> = Vec::new();
        for (i, e) in steps(t, &att, &w, &map.pdr) {
            all += 1;
            let Some(p) = t.samples[i].position else {
                continue;
            };
            let c = map.field_at(p);
            if c.spread < 0.5 {
                res.push((
                    [e.field[0] - c.mean[0], e.field[1] - c.mean[1]],
                    [
                        e.field[0] - map.prior_mean[0],
                        e.field[1] - map.prior_mean[1],
                    ],
                ));
            }
        }
        if res.is_empty() {
            continue;
        }
        for c in 0..2 {
            let mut v: Vec<f32> = res.iter().map(|r| r.0[c]).collect();
            v.sort_by(f32::total_cmp);
            let off = v[v.len() / 2];
            for r in &res {
                se[c] += f64::from(r.0[c] - off).powi(2);
                s0[c] += f64::from(r.1[c] - off).powi(2);
            }
        }
        k += res.len();
    }
    let rms = |v: [f64; 2]| {
        [
            (v[0] / k.max(1) as f64).sqrt() as f32,
            (v[1] / k.max(1) as f64).sqrt() as f32,
        ]
    };
    Ok((rms(se), rms(s0), k, all))
}

/// The floor localiser along one trace, advanced by hand: what the network
/// fusion needs (a CNN+GRU's window positions as the filter's observation).
pub struct FloorTracker<'f> {
    map: FloorMap<'f>,
    att: Vec<[f32; 4]>,
    world: Vec<[f32; 3]>,
    acc: Vec<[f32; 3]>,
    dt: f32,
    pf: ParticleFilter,
    state: Vec<f32>,
    scratch: Vec<f32>,
    steps: StepDetector,
    next: usize,
}

impl<'f> FloorTracker<'f> {
    /// A tracker of `t` from sample `from`, at `start` (None: no start).
    ///
    /// # Errors
    /// The attitude's.
    pub fn new(
        floor: &'f Floor,
        t: &OwnedTrace,
        attitude: AttitudeSource,
        from: usize,
        start: Option<[f32; 2]>,
        seed: u32,
    ) -> Result<Self> {
        let map = floor.map();
        let (att, world) = world_with(t, attitude, floor.mahony)?;
        let mut pf = ParticleFilter::new(&map, seed);
        let n = pf.len();
        let mut state = vec![0.0f32; ParticleFilter::state_words(n)];
        pf.start(&map, &mut state, start);
        Ok(FloorTracker {
            map,
            att,
            world,
            acc: t.samples.iter().map(|s| s.acc).collect(),
            dt: 1.0 / t.sample_rate_hz,
            pf,
            state,
            scratch: vec![0.0f32; ParticleFilter::scratch_words(n)],
            steps: StepDetector::new(),
            next: from,
        })
    }

    /// Takes in the samples up to and including `sample`.
    pub fn advance_to(&mut self, sample: usize) {
        while self.next <= sample && self.next < self.acc.len() {
            let i = self.next;
            let e = self.steps.push(
                &self.map.pdr,
                self.acc[i],
                self.att[i],
                self.world[i],
                self.dt,
            );
            if let Some(e) = e {
                self.pf
                    .step(&self.map, &mut self.state, &mut self.scratch, &e);
            }
            self.next += 1;
        }
    }

    /// Weighs the particles by a position with its standard deviation.
    pub fn fix(&mut self, at: [f32; 2], sigma_m: f32) {
        self.pf.fix(&mut self.state, at, sigma_m);
    }

    /// The estimate.
    pub fn estimate(&self) -> [f32; 2] {
        self.pf.estimate(&self.map, &self.state)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` correlations about `mean`, spread evenly over `mean +- w`.
    fn spread(n: usize, mean: f32, w: f32) -> Vec<f32> {
        (0..n)
            .map(|i| mean + w * (2.0 * i as f32 / (n - 1) as f32 - 1.0))
            .collect()
    }

    #[test]
    fn the_facing_fit_weighs_a_gait_that_turns_round_and_nothing_else() {
        // A gait that flips with the facing: the gain is the two classes'
        // separation over their variance, the midpoint halfway.
        let fit = facing_fit(&spread(100, 0.4, 0.2), &spread(100, -0.3, 0.2));
        let var = spread(100, 0.0, 0.2)
            .iter()
            .map(|v| f64::from(*v).powi(2))
            .sum::<f64>()
            / 99.0;
        assert!(
            (f64::from(fit.gain) - 0.7 / var).abs() < 1e-3 * fit.gain as f64,
            "{fit:?}"
        );
        assert!((fit.mid - 0.05).abs() < 1e-6, "{fit:?}");
        // One that does not (the same both ways, as the simulator's
        // filter lag), or the wrong way round: no gain.
        let same = facing_fit(&spread(100, 0.35, 0.2), &spread(100, 0.34, 0.2));
        assert_eq!((same.gain, same.mid), (0.0, 0.0));
        let wrong = facing_fit(&spread(100, -0.3, 0.2), &spread(100, 0.3, 0.2));
        assert_eq!(wrong.gain, 0.0);
        // Too few groups of either facing: no gain.
        let few = facing_fit(
            &spread(FACING_MIN_GROUPS - 1, 0.4, 0.1),
            &spread(100, -0.4, 0.1),
        );
        assert_eq!(few.gain, 0.0);
        assert!(
            facing_fit(
                &spread(100, 0.4, 0.1),
                &spread(FACING_MIN_GROUPS, -0.4, 0.1)
            )
            .gain
                > 0.0
        );
    }
}

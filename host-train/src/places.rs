//! A map of places: the survey as the places it went through, not the
//! passes it made (the place filter, [`crate::placefilter`], runs on it).
//!
//! Each survey walk is cut into visits by distance along its ground truth,
//! one every `spacing` metres: the visit's position, its world-frame field
//! (`|m_h|`, `m_z`, the mean over the readings within half a spacing of
//! it either way, centred on it) and its turn rate (the
//! world-frame gyroscope's vertical axis), and its direction of travel. A
//! visit within `spacing` of a place already made joins it, whichever walk
//! or direction it comes from: the place pools the field over every visit
//! (mean and spread, so that it knows how sure it is) and keeps the turn
//! each of its two directions of travel makes there (along its axis, and
//! against it). Consecutive visits of a walk join their places by an edge,
//! walkable both ways, so that walks that cross or join share places and
//! edges. The map then grows with the metres of corridor the survey
//! covers, not with how long it walked.

use std::collections::{HashMap, HashSet};

use anyhow::{bail, Result};

use magloc_shared::pipeline::pathfilter::Block;

use crate::dataset::AttitudeSource;
use crate::import::OwnedTrace;

/// Each reading's distance along its run of ground truth, metres (None:
/// no ground truth there; a run starts again at 0 after one).
fn along_truth(t: &OwnedTrace, levels: &[(usize, Block)]) -> Vec<Option<f32>> {
    let mut prev: Option<[f32; 2]> = None;
    let mut d = 0.0f32;
    levels
        .iter()
        .map(|&(i, _)| {
            let Some(p) = t.samples[i].position else {
                prev = None;
                d = 0.0;
                return None;
            };
            if let Some(q) = prev {
                d += (p[0] - q[0]).hypot(p[1] - q[1]);
            }
            prev = Some(p);
            Some(d)
        })
        .collect()
}

/// The mean field of the readings of `v`'s run within `half` metres of it
/// along the walk, either side: the field of the place the walk is at,
/// centred on it.
fn centred_field(
    levels: &[(usize, Block)],
    along: &[Option<f32>],
    v: usize,
    half: f32,
) -> [f32; 2] {
    let Some(at) = along[v] else {
        return levels[v].1.field;
    };
    let near = |u: &usize| along[*u].is_some_and(|d| (d - at).abs() <= half);
    let lo = (0..v).rev().take_while(|u| near(u)).last().unwrap_or(v);
    let hi = (v + 1..levels.len())
        .take_while(|u| near(u))
        .last()
        .unwrap_or(v);
    let mut sum = [0.0f64; 2];
    for (_, b) in &levels[lo..=hi] {
        sum[0] += f64::from(b.field[0]);
        sum[1] += f64::from(b.field[1]);
    }
    let n = (hi - lo + 1) as f64;
    [(sum[0] / n) as f32, (sum[1] / n) as f32]
}

/// One place.
#[derive(Debug, Clone, PartialEq)]
pub struct Place {
    /// Where it is: the mean of its visits' positions, metres.
    pub pos: [f32; 2],
    /// The mean of its visits' fields, `|m_h|` and `m_z`, uT.
    pub field: [f32; 2],
    /// Their standard deviation about it (0 for one visit).
    pub spread: [f32; 2],
    /// Visits pooled.
    pub visits: u32,
    /// The direction of travel of its first visit (a unit vector): its
    /// axis, which tells the two directions apart.
    pub axis: [f32; 2],
    /// The mean turn rate of its visits along its axis and against it,
    /// rad/s (None: no visit that way).
    pub turn: [Option<f32>; 2],
    sums: [f64; 6],
    turns: [(f64, u32); 2],
}

/// The map.
#[derive(Debug, Clone)]
pub struct Places {
    /// Metres between visits, and the radius within which a visit joins a
    /// place.
    pub spacing_m: f32,
    /// The radius within which a visit joins a place another walk (or an
    /// earlier stretch of its own) made: at least the spacing.
    pub merge_m: f32,
    /// The places.
    pub places: Vec<Place>,
    /// Edges between places (`a < b`), each walkable both ways.
    pub edges: Vec<(u32, u32)>,
    /// Visits made by the survey.
    pub visits: usize,
    /// Every visit in the survey's order: `(trace, sample, place)`, a run
    /// of a walk's visits ending where its ground truth does
    /// (`place == u32::MAX` marks the end of a run).
    pub walks: Vec<(u32, u32, u32)>,
}

impl Places {
    /// The map of `traces` (their samples with ground truth), a visit every
    /// `spacing_m` metres.
    ///
    /// # Errors
    /// A spacing that is not positive, an attitude the traces cannot give,
    /// or no visit at all.
    pub fn build(traces: &[OwnedTrace], attitude: AttitudeSource, spacing_m: f32) -> Result<Self> {
        Self::build_merging(traces, attitude, spacing_m, spacing_m)
    }

    /// As [`Places::build`], a visit joining the nearest place within
    /// `merge_m` that is not one of its own walk's last places (those
    /// within `merge_m` along the walk), so that passes of one corridor a
    /// little apart become one chain of places.
    ///
    /// # Errors
    /// As [`Places::build`], or a merge radius below the spacing.
    pub fn build_merging(
        traces: &[OwnedTrace],
        attitude: AttitudeSource,
        spacing_m: f32,
        merge_m: f32,
    ) -> Result<Self> {
        let levels = traces
            .iter()
            .map(|t| crate::pathfilter::blocks(t, attitude, 1))
            .collect::<Result<Vec<_>>>()?;
        Self::from_levels(traces, &levels, spacing_m, merge_m)
    }

    /// As [`Places::build_merging`], from each trace's readings' field and
    /// turn rate (`crate::pathfilter::blocks` of one reading).
    pub(crate) fn from_levels(
        traces: &[OwnedTrace],
        levels: &[Vec<(usize, Block)>],
        spacing_m: f32,
        merge_m: f32,
    ) -> Result<Self> {
        if !(spacing_m.is_finite() && spacing_m >= 0.05) {
            bail!("places: a spacing of {spacing_m} m (at least 0.05 m)");
        }
        if !(merge_m.is_finite() && merge_m >= spacing_m) {
            bail!("places: a merge radius of {merge_m} m (at least the spacing, {spacing_m} m)");
        }
        let recent = (merge_m / spacing_m).ceil() as usize + 1;
        let mut map = Places {
            spacing_m,
            merge_m,
            places: Vec::new(),
            edges: Vec::new(),
            visits: 0,
            walks: Vec::new(),
        };
        let mut grid: HashMap<(i32, i32), Vec<u32>> = HashMap::new();
        let mut edges = HashSet::new();
        for (ti, (t, levels)) in traces.iter().zip(levels).enumerate() {
            let along = along_truth(t, levels);
            let mut last: Option<([f32; 2], u32)> = None;
            let mut stretch = (0.0f64, 0u32);
            let mut walked = 0.0f32;
            let mut prev: Option<[f32; 2]> = None;
            let mut own: Vec<u32> = Vec::new();
            for (v, &(i, b)) in levels.iter().enumerate() {
                let Some(p) = t.samples[i].position else {
                    // Off the ground truth: the walk's run of visits ends.
                    if last.is_some() {
                        map.walks.push((ti as u32, i as u32, u32::MAX));
                    }
                    last = None;
                    own.clear();
                    prev = None;
                    stretch = (0.0, 0);
                    walked = 0.0;
                    continue;
                };
                stretch.0 += f64::from(b.turn);
                stretch.1 += 1;
                if let Some(q) = prev {
                    walked += (p[0] - q[0]).hypot(p[1] - q[1]);
                }
                prev = Some(p);
                let first = last.is_none();
                if !first && walked < spacing_m {
                    continue;
                }
                let n = f64::from(stretch.1);
                let field = centred_field(levels, &along, v, 0.5 * spacing_m);
                let turn = (stretch.0 / n) as f32;
                stretch = (0.0, 0);
                walked = 0.0;
                let dir = last.and_then(|(q, _)| {
                    let d = [p[0] - q[0], p[1] - q[1]];
                    let l = d[0].hypot(d[1]);
                    (l > 0.0).then(|| [d[0] / l, d[1] / l])
                });
                let k = map.visit(&mut grid, p, field, turn, dir, &own);
                own.push(k);
                if own.len() > recent {
                    own.remove(0);
                }
                map.walks.push((ti as u32, i as u32, k));
                if let Some((_, j)) = last {
                    if j != k {
                        edges.insert((j.min(k), j.max(k)));
                    }
                }
                last = Some((p, k));
            }
            if last.is_some() {
                map.walks
                    .push((ti as u32, t.samples.len() as u32, u32::MAX));
            }
        }
        if map.places.is_empty() {
            bail!("places: no survey sample with ground truth to build a map from");
        }
        let mut edges: Vec<(u32, u32)> = edges.into_iter().collect();
        edges.sort_unstable();
        map.edges = edges;
        Ok(map)
    }

    fn cell(&self, p: [f32; 2]) -> (i32, i32) {
        (
            (p[0] / self.merge_m).floor() as i32,
            (p[1] / self.merge_m).floor() as i32,
        )
    }

    /// Adds a visit: to the nearest place within the spacing, or as a new
    /// place. Returns the place's index.
    fn visit(
        &mut self,
        grid: &mut HashMap<(i32, i32), Vec<u32>>,
        p: [f32; 2],
        field: [f32; 2],
        turn: f32,
        dir: Option<[f32; 2]>,
        own: &[u32],
    ) -> u32 {
        self.visits += 1;
        let (cx, cy) = self.cell(p);
        let near = (-1..=1)
            .flat_map(|dx| (-1..=1).map(move |dy| (cx + dx, cy + dy)))
            .filter_map(|c| grid.get(&c))
            .flatten()
            .map(|&k| {
                let q = self.places[k as usize].pos;
                (k, (p[0] - q[0]).hypot(p[1] - q[1]))
            })
            .filter(|&(k, d)| {
                // Its own walk's last places are behind it, not beside it
                // (the spacing's own radius keeps the old behaviour).
                d <= self.spacing_m || (d <= self.merge_m && !own.contains(&k))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let k = match near {
            Some((k, _)) => k,
            None => {
                let k = self.places.len() as u32;
                self.places.push(Place {
                    pos: p,
                    field,
                    spread: [0.0; 2],
                    visits: 0,
                    axis: dir.unwrap_or([1.0, 0.0]),
                    turn: [None; 2],
                    sums: [0.0; 6],
                    turns: [(0.0, 0); 2],
                });
                grid.entry(self.cell(p)).or_default().push(k);
                k
            }
        };
        let pl = &mut self.places[k as usize];
        pl.visits += 1;
        let s = &mut pl.sums;
        s[0] += f64::from(p[0]);
        s[1] += f64::from(p[1]);
        s[2] += f64::from(field[0]);
        s[3] += f64::from(field[1]);
        s[4] += f64::from(field[0]).powi(2);
        s[5] += f64::from(field[1]).powi(2);
        let n = f64::from(pl.visits);
        pl.pos = [(s[0] / n) as f32, (s[1] / n) as f32];
        pl.field = [(s[2] / n) as f32, (s[3] / n) as f32];
        pl.spread = [
            ((s[4] / n - (s[2] / n).powi(2)).max(0.0)).sqrt() as f32,
            ((s[5] / n - (s[3] / n).powi(2)).max(0.0)).sqrt() as f32,
        ];
        // The turn belongs to the direction of travel along the axis or
        // against it (a first visit with no direction yet: along).
        let way = match dir {
            Some(d) if d[0] * pl.axis[0] + d[1] * pl.axis[1] < 0.0 => 1,
            _ => 0,
        };
        let (sum, count) = &mut pl.turns[way];
        *sum += f64::from(turn);
        *count += 1;
        pl.turn[way] = Some((*sum / f64::from(*count)) as f32);
        k
    }

    /// Metres of corridor: the edges' lengths added up.
    pub fn corridor_m(&self) -> f32 {
        self.edges
            .iter()
            .map(|&(a, b)| {
                let (p, q) = (self.places[a as usize].pos, self.places[b as usize].pos);
                (p[0] - q[0]).hypot(p[1] - q[1])
            })
            .sum()
    }

    /// Places walked in both directions.
    pub fn both_ways(&self) -> usize {
        self.places
            .iter()
            .filter(|p| p.turn.iter().all(Option::is_some))
            .count()
    }
}

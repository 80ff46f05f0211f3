//! What `magloc survey-check` does: whether a config's survey makes a map
//! good enough to flash, before the weight file is made. It says how much
//! of the map rests on one walk, how well each survey walk is located on a
//! map of the others (a walk whose route no other walk covers is off that
//! map, and shows), and, where the config's floor has a plan (ILC's floor
//! plans; a simulation's `building.json` beside its recordings, its
//! corridors), how much of the plan's walkable floor no place is near.

use anyhow::Result;

use crate::config::Config;
use crate::import::OwnedTrace;
use crate::placefilter::LeftOut;
use crate::places::Places;

/// More than this share of the places made by one walk alone is a thin
/// survey: the guide asks for two passes of every route (one pass on IPIN
/// floor 0 gives 5.57 m on the walks kept back, two 0.57 m;
/// `docs/your-building.md`, "What a survey needs"). Chosen by hand from
/// that table, not fitted.
pub const ONE_WALK_SHARE: f64 = 0.25;

/// A survey walk located further off than this, metres (the mean, on a
/// map of the other walks), is one the map does not know well: the same
/// 2 m as the paths plot's "more than 2 m off".
pub const WALK_OFF_M: f64 = 2.0;

/// A walkable cell of the floor plan further than this from every place,
/// metres, is floor the map knows nothing about.
pub const REACH_M: f32 = 2.0;

/// More than this share of the plan's walkable floor out of reach of the
/// map is a survey that misses corridors. Chosen by hand, not fitted.
pub const UNKNOWN_SHARE: f64 = 0.2;

/// The plan's walkable floor against the map.
#[derive(Debug, Clone)]
pub struct PlanCover {
    /// The grid's cell, metres.
    pub cell_m: f32,
    /// Cells across and up, from the plan's corner (0, 0).
    pub size: [usize; 2],
    /// Per cell, row by row from y = 0: walkable, and within [`REACH_M`]
    /// of a place.
    pub cells: Vec<(bool, bool)>,
}

impl PlanCover {
    /// The walkable floor, m^2.
    pub fn walkable_m2(&self) -> f64 {
        self.count(|c| c.0)
    }

    /// The walkable floor out of reach of every place, m^2.
    pub fn unknown_m2(&self) -> f64 {
        self.count(|c| c.0 && !c.1)
    }

    fn count(&self, f: impl Fn(&(bool, bool)) -> bool) -> f64 {
        let a = f64::from(self.cell_m) * f64::from(self.cell_m);
        self.cells.iter().filter(|c| f(c)).count() as f64 * a
    }

    /// Cell `i`'s centre, metres.
    pub fn centre(&self, i: usize) -> [f32; 2] {
        let (ix, iy) = (i % self.size[0], i / self.size[0]);
        [
            (ix as f32 + 0.5) * self.cell_m,
            (iy as f32 + 0.5) * self.cell_m,
        ]
    }
}

/// One survey walk located on a map of the others.
#[derive(Debug, Clone)]
pub struct WalkCheck {
    /// Its recording's name.
    pub name: String,
    /// The mean error, metres, a point a second.
    pub mean_m: f64,
    /// Its points.
    pub points: usize,
}

/// What the check found.
#[derive(Debug, Clone)]
pub struct SurveyCheck {
    /// The survey's map of places.
    pub places: Places,
    /// Per place, how many survey walks went through it.
    pub walks_through: Vec<u32>,
    /// The place filter's parameters the walks were located with, and how
    /// they were chosen.
    pub params_line: String,
    /// Each survey walk with ground truth, located on a map of the others.
    pub walks: Vec<WalkCheck>,
    /// The floor plan's walkable floor against the map (None: no plan).
    pub plan: Option<PlanCover>,
}

impl SurveyCheck {
    /// The places only one walk went through.
    pub fn one_walk(&self) -> usize {
        one_walk(&self.walks_through).0
    }

    /// What makes the survey thin, a sentence each (empty: nothing).
    pub fn findings(&self) -> Vec<String> {
        let mut out = Vec::new();
        let one = one_walk(&self.walks_through).1;
        if one > ONE_WALK_SHARE {
            out.push(format!(
                "{:.0}% of the places are from one walk alone (more than {:.0}%): walk every route at least twice",
                100.0 * one,
                100.0 * ONE_WALK_SHARE
            ));
        }
        let off: Vec<&WalkCheck> = self
            .walks
            .iter()
            .filter(|w| w.mean_m > WALK_OFF_M)
            .collect();
        if !off.is_empty() {
            out.push(format!(
                "{} of {} survey walks are more than {WALK_OFF_M} m off on a map of the others ({}): their routes are not covered by another walk; walk them again",
                off.len(),
                self.walks.len(),
                off.iter()
                    .map(|w| format!("{} {:.2} m", w.name, w.mean_m))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        if let Some(p) = &self.plan {
            let (all, unknown) = (p.walkable_m2(), p.unknown_m2());
            if all > 0.0 && unknown / all > UNKNOWN_SHARE {
                out.push(format!(
                    "{:.0} of the floor plan's {:.0} m^2 of walkable floor ({:.0}%, more than {:.0}%) are more than {REACH_M} m from every place: the map knows nothing there; survey those corridors",
                    unknown,
                    all,
                    100.0 * unknown / all,
                    100.0 * UNKNOWN_SHARE
                ));
            }
        }
        out
    }

    /// The report, a line each.
    pub fn lines(&self) -> Vec<String> {
        let (one, share) = one_walk(&self.walks_through);
        let mut out = vec![format!(
            "{} places every {} m, {:.0} m of corridor; {one} ({:.0}%) from one walk alone, {} walked both ways",
            self.places.places.len(),
            self.places.spacing_m,
            self.places.corridor_m(),
            100.0 * share,
            self.places.both_ways()
        )];
        out.push(format!(
            "each survey walk located as walked from its true start on a map of the others ({}):",
            self.params_line
        ));
        for w in &self.walks {
            out.push(format!(
                "  {}: {:.2} m ({} points){}",
                w.name,
                w.mean_m,
                w.points,
                if w.mean_m > WALK_OFF_M {
                    "  <- off"
                } else {
                    ""
                }
            ));
        }
        match &self.plan {
            Some(p) => out.push(format!(
                "floor plan: {:.0} m^2 walkable, {:.0} m^2 ({:.0}%) more than {REACH_M} m from every place",
                p.walkable_m2(),
                p.unknown_m2(),
                100.0 * p.unknown_m2() / p.walkable_m2().max(f64::MIN_POSITIVE)
            )),
            None => out.push(
                "floor plan: none for this config's floor, so what the map does not cover cannot be said".to_string(),
            ),
        }
        let found = self.findings();
        if found.is_empty() {
            out.push("the survey is not thin by these checks".to_string());
        } else {
            out.extend(found.iter().map(|f| format!("THIN: {f}")));
        }
        out
    }
}

/// Where more than [`ONE_WALK_SHARE`] of the places `train` makes (with
/// `cfg`'s place filter parameters) rest on one walk alone, the warning
/// `magloc export` prints, pointing at `magloc survey-check` (None: the
/// survey is not thin by its places).
///
/// # Errors
/// The map's.
pub fn thin_places(cfg: &Config, train: &[OwnedTrace]) -> Result<Option<String>> {
    let p = cfg.places;
    let places = Places::build_merging(train, cfg.features.attitude, p.spacing_m, p.merge_m)?;
    let (one, share) = one_walk(&walks_through(&places));
    let n = places.places.len();
    Ok((share > ONE_WALK_SHARE).then(|| {
        format!(
            "warning: the survey is thin: {one} of {n} places ({:.0}%) rest on one walk alone; walk every route at least twice (`magloc survey-check` on this config says more)",
            100.0 * share
        )
    }))
}

/// Per place, how many of the survey's walks went through it.
fn walks_through(places: &Places) -> Vec<u32> {
    let mut through: Vec<std::collections::HashSet<u32>> =
        vec![Default::default(); places.places.len()];
    for &(t, _, k) in &places.walks {
        if k != u32::MAX {
            through[k as usize].insert(t);
        }
    }
    through.iter().map(|s| s.len() as u32).collect()
}

/// Of places each gone through by `counts` walks, those only one walk
/// went through, and their share of them all.
fn one_walk(counts: &[u32]) -> (usize, f64) {
    let one = counts.iter().filter(|&&n| n <= 1).count();
    (one, one as f64 / counts.len().max(1) as f64)
}

/// Checks `cfg`'s survey `train`: with `fit`, the place filter's
/// parameters chosen on the survey as `magloc export` chooses them (its
/// board budgets aside), else the config's.
///
/// # Errors
/// The map's, the fit's, an unreadable floor plan.
pub fn check(cfg: &Config, train: &[OwnedTrace], fit: bool) -> Result<SurveyCheck> {
    let attitude = cfg.features.attitude;
    let (params, params_line) = if fit {
        let (pc, line) =
            crate::placefilter::fit(train, attitude, cfg.places, &cfg.places_set, false, &|_| {
                Ok(None)
            })?;
        (pc, format!("place filter {line}"))
    } else {
        (
            cfg.places,
            "the config's place filter parameters".to_string(),
        )
    };
    let places = Places::build_merging(train, attitude, params.spacing_m, params.merge_m)?;
    let walks_through = walks_through(&places);
    let walks = match LeftOut::new(train, attitude, params.spacing_m, false)? {
        Some(l) => l
            .per_walk(params)?
            .into_iter()
            .map(|(k, mean_m, points)| WalkCheck {
                name: train[k].recording.clone(),
                mean_m,
                points,
            })
            .collect(),
        None => Vec::new(),
    };
    let walkable = match cfg.floor_plan_dir() {
        Some(dir) if cfg.floor.floor_plan => {
            Some(crate::floor::floor_plan_cells(&dir, cfg.floor.walk_cell_m)?)
        }
        _ => {
            let sim = cfg.data_root().join(&cfg.data.dir).join("building.json");
            if sim.is_file() {
                let b = crate::sim::read_building(&sim)?;
                Some(corridor_cells(&b, cfg.floor.walk_cell_m))
            } else {
                None
            }
        }
    };
    let plan = walkable.map(|(walkable, size)| {
        let r2 = REACH_M * REACH_M;
        let mut cover = PlanCover {
            cell_m: cfg.floor.walk_cell_m,
            size,
            cells: walkable.iter().map(|&w| (w, false)).collect(),
        };
        for i in 0..cover.cells.len() {
            if cover.cells[i].0 {
                let c = cover.centre(i);
                cover.cells[i].1 = places.places.iter().any(|p| {
                    let (dx, dy) = (p.pos[0] - c[0], p.pos[1] - c[1]);
                    dx * dx + dy * dy <= r2
                });
            }
        }
        cover
    });
    Ok(SurveyCheck {
        places,
        walks_through,
        params_line,
        walks,
        plan,
    })
}

/// The simulator's walkers keep within this of a corridor's centre line,
/// metres: a simulated building's walkable floor.
pub const SIM_CORRIDOR_HALF_M: f64 = 1.0;

/// A simulated building's walkable cells (within [`SIM_CORRIDOR_HALF_M`]
/// of a corridor's centre line) on a grid of `wc` metres from (0, 0) over
/// its floor: `(cells, [nx, ny])`, row by row from y = 0.
fn corridor_cells(b: &crate::sim::building::Building, wc: f32) -> (Vec<bool>, [usize; 2]) {
    let wc64 = f64::from(wc);
    let size = [
        (b.size[0] / wc64).ceil() as usize,
        (b.size[1] / wc64).ceil() as usize,
    ];
    let near = |x: f64, y: f64| {
        b.edges.iter().any(|&(i, k)| {
            let (p, q) = (b.nodes[i], b.nodes[k]);
            let d = [q[0] - p[0], q[1] - p[1]];
            let l2 = d[0] * d[0] + d[1] * d[1];
            let u = if l2 > 0.0 {
                (((x - p[0]) * d[0] + (y - p[1]) * d[1]) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (cx, cy) = (p[0] + u * d[0], p[1] + u * d[1]);
            (x - cx).hypot(y - cy) <= SIM_CORRIDOR_HALF_M
        })
    };
    let cells = (0..size[0] * size[1])
        .map(|i| {
            let (ix, iy) = (i % size[0], i / size[0]);
            near((ix as f64 + 0.5) * wc64, (iy as f64 + 0.5) * wc64)
        })
        .collect();
    (cells, size)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One corridor 10 m long: walkable within a metre of its centre line,
    /// a 10 m x 2 m strip and a half disc at each end (20 + pi m^2).
    #[test]
    fn a_simulated_corridor_is_walkable_a_metre_either_side() {
        let b = crate::sim::building::Building {
            seed: 0,
            size: [12.0, 4.0],
            earth: [0.0; 3],
            nodes: vec![[1.0, 2.0], [11.0, 2.0]],
            edges: vec![(0, 1)],
            dipoles: Vec::new(),
        };
        let (cells, size) = corridor_cells(&b, 0.05);
        assert_eq!(size, [240, 80]);
        let area = cells.iter().filter(|&&c| c).count() as f64 * 0.05 * 0.05;
        let want = 20.0 + std::f64::consts::PI;
        assert!((area - want).abs() < 0.1, "{area} against {want}");
        // The corridor's middle, its edge, beyond it, and its end's cap.
        let at = |x: f64, y: f64| cells[(y / 0.05) as usize * 240 + (x / 0.05) as usize];
        assert!(at(6.0, 2.0) && at(6.0, 2.9) && !at(6.0, 3.1) && !at(6.0, 0.5));
        assert!(at(0.2, 2.0) && !at(0.3, 2.9) && !at(11.9, 2.9));
    }
}

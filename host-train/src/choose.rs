//! Which localiser a config's default weight file holds, chosen on the
//! survey (`[floor] localiser = "auto"`, the default).
//!
//! Each candidate (the place filter, the path filter, the floor localiser),
//! with its parameters as chosen on the whole survey, is scored the same
//! way: the survey's walks with ground truth are dealt into at most
//! [`FOLDS`] folds (walk `i` into fold `i % FOLDS`: one walk a fold where
//! the survey has no more), each fold's walks are located on a map made
//! from the other folds', as walked and played backwards facing the way
//! walked ([`crate::attitude::turned_round`]: the same corridors the other
//! way, which a user's walkers take as often as the survey's way), from
//! their first ground truth moved by the config's start noise, each walk
//! from [`START_DRAWS`] draws (the same draws for every candidate), and
//! the mean distance to the truth once a second is the candidate's error.
//! The least error wins. No test walk is read.

use anyhow::Result;

use crate::import::OwnedTrace;

/// The most folds the survey's walks are dealt into.
pub const FOLDS: usize = 10;

/// The start draws each walk is located from, each way. One draw let a
/// single start far off decide: on IPIN floor 0 with trial 2's route left
/// out, one walk's one draw put the place filter 15.7 m off on it and
/// 1.35 m off overall, against the floor localiser's 1.24 m, though the
/// place filter is the better of the two on that route's own walk
/// (`docs/localisers.md`).
pub const START_DRAWS: usize = 3;

/// A localiser's estimates on one walk: `(trace, first sample, start,
/// samples)` -> an estimate at each of the samples.
pub type Locate<'m> =
    Box<dyn Fn(&OwnedTrace, usize, Option<[f32; 2]>, &[usize]) -> Result<Vec<[f32; 2]>> + 'm>;

/// The survey's walks dealt into folds, each as walked and backwards facing
/// the way walked, with their start draws: made once, for every candidate.
pub struct Folds<'t> {
    traces: &'t [OwnedTrace],
    /// Each fold's walks: the survey index, and the walk both ways, each
    /// with its first sample with ground truth and its start.
    folds: Vec<Vec<Walk>>,
}

struct Walk {
    index: usize,
    /// The walk each way, its first sample with ground truth, and its
    /// [`START_DRAWS`] starts.
    ways: Vec<(OwnedTrace, usize, Vec<[f32; 2]>)>,
}

impl<'t> Folds<'t> {
    /// The folds of `traces` (None: fewer than two walks with ground
    /// truth), starts drawn `start_noise_m` about the first ground truth.
    pub fn new(traces: &'t [OwnedTrace], start_noise_m: f64) -> Option<Self> {
        let with_truth: Vec<usize> = (0..traces.len())
            .filter(|&i| traces[i].samples.iter().any(|s| s.position.is_some()))
            .collect();
        if with_truth.len() < 2 {
            return None;
        }
        let k = with_truth.len().min(FOLDS);
        let mut folds: Vec<Vec<Walk>> = (0..k).map(|_| Vec::new()).collect();
        for (j, &i) in with_truth.iter().enumerate() {
            let mut rng = crate::sim::rng::Rng::new(0xc405e ^ i as u64);
            let mut ways: Vec<(OwnedTrace, usize, Vec<[f32; 2]>)> = [
                traces[i].clone(),
                crate::attitude::turned_round(&traces[i].played_backwards()),
            ]
            .into_iter()
            .filter_map(|t| {
                let from = t.samples.iter().position(|s| s.position.is_some())?;
                Some((t, from, Vec::with_capacity(START_DRAWS)))
            })
            .collect();
            // Draw by draw, each way in turn: the first draws are what a
            // single draw would be.
            for _ in 0..START_DRAWS {
                for (t, from, starts) in &mut ways {
                    if let Some(truth) = t.samples[*from].position {
                        starts.push(rng.around(truth, start_noise_m));
                    }
                }
            }
            folds[j % k].push(Walk { index: i, ways });
        }
        Some(Folds { traces, folds })
    }

    /// How many folds.
    pub fn len(&self) -> usize {
        self.folds.len()
    }

    /// Whether there are none (never: see [`Folds::new`]).
    pub fn is_empty(&self) -> bool {
        self.folds.is_empty()
    }

    /// The error of the localiser `build` makes from each fold's others,
    /// over a point a second of the fold's walks both ways.
    ///
    /// # Errors
    /// `build`'s and its localiser's.
    pub fn error<'m>(
        &self,
        mut build: impl FnMut(&[OwnedTrace]) -> Result<Locate<'m>>,
    ) -> Result<Score> {
        // Sums and counts as walked, backwards.
        let mut sum = [(0.0f64, 0usize); 2];
        for fold in &self.folds {
            let others: Vec<OwnedTrace> = (0..self.traces.len())
                .filter(|i| fold.iter().all(|w| w.index != *i))
                .map(|i| self.traces[i].clone())
                .collect();
            let locate = build(&others)?;
            for w in fold {
                for ((t, from, starts), way) in w.ways.iter().zip(&mut sum) {
                    for start in starts {
                        add_walk_error(t, *from, |at| locate(t, *from, Some(*start), at), way)?;
                    }
                }
            }
        }
        let mean = |(s, n): (f64, usize)| s / n.max(1) as f64;
        Ok(Score {
            mean: mean((sum[0].0 + sum[1].0, sum[0].1 + sum[1].1)),
            walked: mean(sum[0]),
            backwards: mean(sum[1]),
        })
    }
}

/// A walk's error as a localiser's fit and choice score it: `locate` gives
/// the estimates at a sample a second with ground truth from `from`; their
/// distances to the truth, metres, are added to `sum.0`, their count to
/// `sum.1`.
///
/// # Errors
/// `locate`'s.
pub fn add_walk_error(
    t: &OwnedTrace,
    from: usize,
    locate: impl FnOnce(&[usize]) -> Result<Vec<[f32; 2]>>,
    sum: &mut (f64, usize),
) -> Result<()> {
    let every = (t.sample_rate_hz.round() as usize).max(1);
    let at: Vec<usize> = (from..t.samples.len())
        .step_by(every)
        .filter(|&i| t.samples[i].position.is_some())
        .collect();
    for (&i, e) in at.iter().zip(locate(&at)?) {
        let p = t.samples[i].position.expect("filtered");
        sum.0 += f64::from((e[0] - p[0]).hypot(e[1] - p[1]));
        sum.1 += 1;
    }
    Ok(())
}

/// A localiser's survey error, metres: the mean over every point, and over
/// the walks as walked and backwards alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Over every point.
    pub mean: f64,
    /// The walks as walked.
    pub walked: f64,
    /// Played backwards facing the way walked.
    pub backwards: f64,
}

impl std::fmt::Display for Score {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.2} m ({:.2} as walked / {:.2} backwards)",
            self.mean, self.walked, self.backwards
        )
    }
}

//! Traces to model inputs: sliding windows of the world-frame field, turned
//! into the feature spec's `C x S x S` images by `magloc-shared` (the code
//! the board runs), plus level channels, with the position at each window's
//! end as the target.
//!
//! Level channels: RP and GAF rescale every window on its own and so throw
//! away the absolute field level, which on real data carries most of the
//! information. The levels are the window's `|m_h|`, `m_z` and `|m|` after PAA
//! to `S` points, standardised with the training set's mean and deviation
//! (one pair per projection, stored with the model), never per window.

use anyhow::{bail, Context, Result};
use magloc_shared::pipeline::attitude::{quat, rotate, MahonyConfig};
use magloc_shared::{FeatureSpec, Projection};
use serde::{Deserialize, Serialize};

use crate::import::OwnedTrace;
use crate::sim::rng::Rng;

/// Which attitude brings the field into the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AttitudeSource {
    /// magloc's own Mahony filter (what the board runs).
    #[default]
    Mahony,
    /// The recording device's own orientation (IPIN `AHRS`, ILC rotation vector).
    Phone,
}

/// The projections the level channels use.
pub const LEVELS: [Projection; 3] = magloc_shared::transforms::levels::PROJECTIONS;

/// One window.
#[derive(Debug, Clone)]
pub struct Window {
    /// Index of its trace in [`Dataset::traces`].
    pub trace: usize,
    /// Sample index of its last sample.
    pub end: usize,
    /// Time of its end in the recording's own time base, seconds.
    pub t: f64,
    /// Position at its end, metres.
    pub target: [f32; 2],
    /// `C x S x S` images, row-major per channel.
    pub images: Vec<f32>,
    /// `3 x S` level values (`|m_h|`, `m_z`, `|m|`), not standardised.
    pub levels: Vec<f32>,
    /// Motion cues of the last step ([`magloc_shared::pipeline::motion::cues`]).
    pub cues: [f32; magloc_shared::pipeline::motion::CUES],
    /// The barometer's height at its end above the walk's start, metres,
    /// where a run computed one (`magloc predict`, a board's run).
    pub height_m: Option<f32>,
    /// The floor a run said at its end, where the weights name floors.
    pub floor: Option<i16>,
    /// The ground-truth floor at its end, where the trace names one a sample.
    pub true_floor: Option<i16>,
    /// Whether the run's floor has no map in the weights (the position is
    /// dead reckoning by steps).
    pub unmapped: bool,
}

/// A trace's windows, in time order.
#[derive(Debug, Clone)]
pub struct TraceWindows {
    /// The trace's name.
    pub name: String,
    /// The trace's `t0`.
    pub t0: f64,
    /// The trace's geodetic origin.
    pub origin: Option<magloc_shared::format::trace::Geodetic>,
    /// Indices into [`Dataset::windows`].
    pub windows: Vec<usize>,
}

/// Windows of several traces.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// Every window.
    pub windows: Vec<Window>,
    /// Per trace.
    pub traces: Vec<TraceWindows>,
}

/// How windows are cut and featurised.
#[derive(Debug, Clone)]
pub struct WindowSpec {
    /// The images.
    pub features: FeatureSpec,
    /// Attitude used to rotate the field into the world frame.
    pub attitude: AttitudeSource,
}

/// The device-to-world attitude of every sample (identity for a world-frame trace).
pub fn attitudes(t: &OwnedTrace, attitude: AttitudeSource) -> Result<Vec<[f32; 4]>> {
    if t.frame == magloc_shared::format::trace::Frame::World {
        return Ok(vec![[1.0, 0.0, 0.0, 0.0]; t.samples.len()]);
    }
    match attitude {
        AttitudeSource::Mahony => Ok(crate::attitude::orientations(
            t,
            MahonyConfig::default(),
            true,
        )),
        AttitudeSource::Phone => {
            // Samples outside the orientation stream's span (its first reading
            // can come after the clock's start) take the nearest orientation.
            let first = t.samples.iter().find_map(|s| s.orientation);
            let Some(mut last) = first else {
                bail!(
                    "{}: attitude = \"phone\" but the trace has no orientation",
                    t.recording
                )
            };
            Ok(t.samples
                .iter()
                .map(|s| {
                    if let Some(q) = s.orientation {
                        last = q;
                    }
                    last
                })
                .collect())
        }
    }
}

/// The `3 x S` level values of a window of world-frame readings
/// ([`magloc_shared::transforms::levels::levels`]).
///
/// # Errors
/// The shared function's (a size of 0 or longer than the window).
pub fn levels(window: &[[f32; 3]], size: usize) -> Result<Vec<f32>> {
    let mut out = vec![0.0f32; LEVELS.len() * size];
    let mut series = vec![0.0f32; window.len()];
    magloc_shared::transforms::levels::levels(window, size, &mut series, &mut out)
        .context("levels")?;
    Ok(out)
}

impl Dataset {
    /// Cuts every trace into windows ending at a sample with ground truth.
    ///
    /// # Errors
    /// A window longer than a trace (naming it), a feature-spec error, or a
    /// phone-attitude request on a trace without orientation.
    pub fn build(traces: &[OwnedTrace], spec: &WindowSpec) -> Result<Self> {
        Self::build_with(traces, spec, true)
    }

    /// As [`Dataset::build`], and each trace once more walked backwards:
    /// the same places in the opposite order (data augmentation by reversing
    /// tracks). The world-frame field does not depend on which way the walker
    /// faces; the device's heading turns by 180 degrees.
    ///
    /// # Errors
    /// As [`Dataset::build`].
    pub fn build_augmented(traces: &[OwnedTrace], spec: &WindowSpec) -> Result<Self> {
        let half_turn = nalgebra::UnitQuaternion::from_axis_angle(
            &nalgebra::Vector3::z_axis(),
            core::f32::consts::PI,
        );
        let mut reversed: Vec<OwnedTrace> = Vec::new();
        for t in traces {
            let mut r = t.clone();
            r.recording = format!("{}-reversed", t.recording);
            r.samples.reverse();
            let last = t.samples.last().map_or(0.0, |s| s.t);
            let att = attitudes(t, spec.attitude)?;
            for (s, q) in r.samples.iter_mut().zip(att.iter().rev()) {
                s.t = last - s.t;
                s.gyro = s.gyro.map(|v| -v);
                // The field in the world frame stays as it was; it is stored
                // with the attitude turned by half a turn about the vertical.
                let world = rotate(quat(*q), s.mag);
                let turned = half_turn * quat(*q);
                s.mag = rotate(turned.inverse(), world);
                s.orientation = Some([turned.w, turned.i, turned.j, turned.k]);
            }
            r.has_orientation = true;
            reversed.push(r);
        }
        let mut ds = Self::build_with(traces, spec, true)?;
        // The reversed copies carry their attitude: use it.
        let carried = WindowSpec {
            features: spec.features.clone(),
            attitude: AttitudeSource::Phone,
        };
        let rev = Self::build_with(&reversed, &carried, true)?;
        let offset = ds.windows.len();
        let toff = ds.traces.len();
        for mut w in rev.windows {
            w.trace += toff;
            ds.windows.push(w);
        }
        for mut tw in rev.traces {
            tw.windows.iter_mut().for_each(|i| *i += offset);
            ds.traces.push(tw);
        }
        Ok(ds)
    }

    /// As [`Dataset::build`]; with `require_truth = false` every window is
    /// kept, and one without ground truth has a NaN target.
    ///
    /// # Errors
    /// As [`Dataset::build`].
    pub fn build_with(
        traces: &[OwnedTrace],
        spec: &WindowSpec,
        require_truth: bool,
    ) -> Result<Self> {
        let f = &spec.features;
        f.validate().context("feature spec")?;
        let mut ds = Dataset {
            windows: Vec::new(),
            traces: Vec::new(),
        };
        let mut scratch = vec![0.0f32; f.scratch_len()];
        for (ti, t) in traces.iter().enumerate() {
            if t.samples.len() < f.window_len {
                // Too short for one window: it contributes nothing. Only when
                // no trace is long enough is the config refused (below).
                eprintln!(
                    "warning: {}: the window ({} samples) is longer than the trace ({} samples); skipped",
                    t.recording,
                    f.window_len,
                    t.samples.len()
                );
                ds.traces.push(TraceWindows {
                    name: t.recording.clone(),
                    t0: t.t0,
                    origin: t.origin,
                    windows: Vec::new(),
                });
                continue;
            }
            let att = attitudes(t, spec.attitude)?;
            let world: Vec<[f32; 3]> = t
                .samples
                .iter()
                .zip(&att)
                .map(|(s, q)| rotate(quat(*q), s.mag))
                .collect();
            let acc: Vec<[f32; 3]> = t.samples.iter().map(|s| s.acc).collect();
            let mut tw = TraceWindows {
                name: t.recording.clone(),
                t0: t.t0,
                origin: t.origin,
                windows: Vec::new(),
            };
            let mut end = f.window_len - 1;
            while end < t.samples.len() {
                let truth = t.samples[end]
                    .position
                    .or((!require_truth).then_some([f32::NAN; 2]));
                if let Some(p) = truth {
                    let w = &world[end + 1 - f.window_len..=end];
                    let mut images = vec![0.0f32; f.image_len()];
                    f.compute(w, &mut scratch, &mut images)
                        .with_context(|| format!("{} at sample {end}", t.recording))?;
                    tw.windows.push(ds.windows.len());
                    ds.windows.push(Window {
                        trace: ti,
                        end,
                        t: t.t0 + t.samples[end].t as f64,
                        target: p,
                        images,
                        levels: levels(w, f.image_size)?,
                        cues: magloc_shared::pipeline::motion::cues(
                            &att[end + 1 - f.step.min(end + 1)..=end],
                            &acc[end + 1 - f.step.min(end + 1)..=end],
                        ),
                        height_m: None,
                        floor: None,
                        true_floor: t.samples[end].floor,
                        unmapped: false,
                    });
                }
                end += f.step;
            }
            ds.traces.push(tw);
        }
        if !traces.is_empty() && traces.iter().all(|t| t.samples.len() < f.window_len) {
            bail!(
                "the window ({} samples) is longer than the trace{}: no window fits",
                f.window_len,
                if traces.len() == 1 {
                    ""
                } else {
                    "s, every one of them"
                }
            );
        }
        Ok(ds)
    }
}

impl Dataset {
    /// The same windows without those before each trace's first window with
    /// ground truth.
    pub fn from_first_truth(self) -> Self {
        let mut out = Dataset {
            windows: Vec::new(),
            traces: Vec::new(),
        };
        for mut tw in self.traces {
            let first = tw
                .windows
                .iter()
                .position(|&i| !self.windows[i].target[0].is_nan())
                .unwrap_or(tw.windows.len());
            let kept: Vec<usize> = tw.windows[first..].to_vec();
            tw.windows = Vec::new();
            for i in kept {
                tw.windows.push(out.windows.len());
                out.windows.push(self.windows[i].clone());
            }
            out.traces.push(tw);
        }
        out
    }
}

/// Mean and standard deviation of each level projection over the training
/// set (the type is shared with the board).
pub use magloc_shared::transforms::levels::LevelNorm;

/// Fits the level standardisation on the training windows.
pub fn fit_level_norm(ds: &Dataset, size: usize) -> LevelNorm {
    let k = LEVELS.len();
    let mut sum = vec![0.0f64; k];
    let mut sq = vec![0.0f64; k];
    let mut n = 0usize;
    for w in &ds.windows {
        for p in 0..k {
            for v in &w.levels[p * size..(p + 1) * size] {
                sum[p] += *v as f64;
                sq[p] += (*v as f64).powi(2);
            }
        }
        n += size;
    }
    let n = n.max(1) as f64;
    let mut norm = LevelNorm {
        mean: [0.0; 3],
        std: [1.0; 3],
    };
    for p in 0..k {
        norm.mean[p] = (sum[p] / n) as f32;
        norm.std[p] = ((sq[p] / n - (sum[p] / n).powi(2)).max(0.0).sqrt() as f32).max(1e-3);
    }
    norm
}

/// Standardised copy of a window's levels.
pub fn standardised(norm: &LevelNorm, levels: &[f32], size: usize) -> Vec<f32> {
    let mut v = levels.to_vec();
    norm.apply(&mut v, size);
    v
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
            Some(rng.around(t0, start_noise_m))
        })
        .collect()
}

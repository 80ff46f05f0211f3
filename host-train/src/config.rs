//! Training configurations (`configs/*.toml`): which recordings, which
//! features, which model, how to train. Checked for consistency before any
//! work starts, with errors that name the field.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use magloc_shared::rp::RpParams;
use magloc_shared::{FeatureSpec, Metric, Projection, Transform};
use serde::{Deserialize, Serialize};

use crate::dataset::AttitudeSource;
use crate::import::Format;

/// A whole configuration.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// A name for reports.
    pub name: String,
    /// The recordings.
    pub data: Data,
    /// The windows and images.
    #[serde(default)]
    pub features: Features,
    /// The network.
    #[serde(default = "default_model")]
    pub model: crate::model::ModelConfig,
    /// The training.
    #[serde(default)]
    pub train: crate::training::TrainConfig,
    /// The path filter (`magloc pathfilter`, and the GRU fused with it).
    #[serde(default)]
    pub filter: crate::pathfilter::FilterConfig,
}

fn default_model() -> crate::model::ModelConfig {
    crate::model::ModelConfig {
        kind: crate::model::ModelKind::Gru,
        conv: [8, 16],
        embedding: 64,
        hidden: 64,
        max_steps: 16,
    }
}

/// Where the recordings are and how they split.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Data {
    /// `ipin`, `ilc`, `aalto`, or `sim` (simulated with `seed`).
    pub format: String,
    /// Root of the datasets (default `../shared/data`, or `$MAGLOC_DATA`).
    #[serde(default)]
    pub root: Option<PathBuf>,
    /// Folder under the root.
    #[serde(default)]
    pub dir: String,
    /// File-name patterns (`*`, `?`) of the training recordings.
    #[serde(default)]
    pub train: Vec<String>,
    /// File-name patterns of the validation recordings.
    #[serde(default)]
    pub test: Vec<String>,
    /// Instead of `test`: every n-th recording by file name is test.
    #[serde(default)]
    pub test_every: Option<usize>,
    /// Rate of the traces' common clock, Hz.
    #[serde(default = "default_rate")]
    pub rate: f64,
    /// Simulator seed (`format = "sim"`).
    #[serde(default)]
    pub seed: Option<u64>,
    /// Simulator protocol (`format = "sim"`): `walkers` (passes 1-2 of the
    /// walker's route train, pass 3 tests) or `robots` (the robots share one
    /// route; robot 0's passes 1-2 train, robot 1's pass 3 tests: a map made
    /// by one robot, used by another).
    #[serde(default)]
    pub sim: Option<String>,
}

fn default_rate() -> f64 {
    50.0
}

/// Windows and images.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Features {
    /// Window length, seconds (the paper: 7-10).
    pub window_s: f64,
    /// Step between windows, seconds (the paper: 0.2-1).
    pub step_s: f64,
    /// Image side.
    pub image_size: usize,
    /// The paper's channel sets: 1, 3, 9 or 12; 0 for no images (levels only).
    pub channels: usize,
    /// RP distance.
    pub metric: String,
    /// MTF bins.
    pub bins: usize,
    /// Add the level channels.
    pub levels: bool,
    /// Attitude for the world frame.
    pub attitude: AttitudeSource,
    /// Feed the GRU the IMU's motion cues (heading, heading change, step
    /// intensity) as well: beyond the paper.
    #[serde(default)]
    pub motion: bool,
}

impl Default for Features {
    fn default() -> Self {
        Features {
            window_s: 7.0,
            step_s: 1.0,
            image_size: 16,
            channels: 9,
            metric: "canberra".into(),
            bins: 8,
            levels: true,
            attitude: AttitudeSource::Mahony,
            motion: false,
        }
    }
}

impl Config {
    /// Reads and checks a config file.
    ///
    /// # Errors
    /// Unreadable file, TOML errors (with line and column), inconsistent fields.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let cfg: Config = toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        cfg.check().with_context(|| format!("{}", path.display()))?;
        Ok(cfg)
    }

    /// Checks the fields against each other.
    ///
    /// # Errors
    /// The first inconsistency, naming the field.
    pub fn check(&self) -> Result<()> {
        self.filter.validate()?;
        let f = &self.features;
        if !(f.window_s > 0.0 && f.step_s > 0.0) {
            bail!("features.window_s and features.step_s must be positive");
        }
        if ![0, 1, 3, 9, 12].contains(&f.channels) {
            bail!("features.channels = {}: the paper's channel sets are 1, 3, 9 or 12 (0: levels only)", f.channels);
        }
        if f.channels == 0 && !f.levels {
            bail!("features.channels = 0 and features.levels = false leave the model no input");
        }
        Metric::from_name(&f.metric).map_err(|_| {
            anyhow::anyhow!("features.metric = {:?} is not a known distance", f.metric)
        })?;
        if self.data.format != "sim" {
            self.data.format.parse::<Format>().context("data.format")?;
            if self.data.train.is_empty() {
                bail!("data.train lists no recordings");
            }
            if self.data.test.is_empty() && self.data.test_every.is_none() {
                bail!("data.test lists no recordings (or set data.test_every)");
            }
        }
        self.feature_spec()?;
        if self.features.channels > 0 && self.features.image_size % 4 != 0 {
            bail!(
                "features.image_size = {}: the CNN pools twice by 2, so it must be a multiple of 4",
                self.features.image_size
            );
        }
        if !(1..=64).contains(&self.model.max_steps) {
            bail!(
                "model.max_steps = {} is not in 1..=64",
                self.model.max_steps
            );
        }
        if self.train.epochs == 0 || self.train.batch == 0 {
            bail!("train.epochs and train.batch must be at least 1");
        }
        // Every number finite and inside its range, named by its key.
        let positive = [
            ("data.rate", self.data.rate, 1e4),
            ("features.window_s", self.features.window_s, 600.0),
            ("features.step_s", self.features.step_s, 600.0),
            ("train.lr", self.train.lr, 1.0),
        ];
        for (key, v, max) in positive {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                bail!("{key} = {v}: must be > 0 and at most {max}");
            }
        }
        for (key, v) in [
            ("train.start_noise_m", self.train.start_noise_m),
            ("train.prev_noise_m", self.train.prev_noise_m),
        ] {
            if !(v.is_finite() && (0.0..=1000.0).contains(&v)) {
                bail!("{key} = {v}: must be between 0 and 1000 m");
            }
        }
        for (key, v) in [
            ("model.embedding", self.model.embedding),
            ("model.hidden", self.model.hidden),
            ("model.max_steps", self.model.max_steps),
            ("model.conv[0]", self.model.conv[0]),
            ("model.conv[1]", self.model.conv[1]),
        ] {
            if !(1..=4096).contains(&v) {
                bail!("{key} = {v}: must be between 1 and 4096");
            }
        }
        if !(0.0..=1.0).contains(&self.train.p_teach) {
            bail!(
                "train.p_teach = {} is not a probability",
                self.train.p_teach
            );
        }
        Ok(())
    }

    /// Window length and step in samples.
    pub fn window_samples(&self) -> (usize, usize) {
        let r = self.data.rate;
        (
            (self.features.window_s * r).round() as usize,
            (self.features.step_s * r).round().max(1.0) as usize,
        )
    }

    /// The feature spec of `magloc-shared`.
    ///
    /// # Errors
    /// Inconsistent sizes (a window shorter than the image, bad bins).
    pub fn feature_spec(&self) -> Result<FeatureSpec> {
        let f = &self.features;
        let (w, s) = self.window_samples();
        let mut spec = if f.channels == 0 {
            // No images; a one-channel RP stands in for the size checks and is not used.
            FeatureSpec::paper(1, w, s, f.image_size)
        } else {
            FeatureSpec::paper(f.channels, w, s, f.image_size)
        }
        .context("features")?;
        spec.rp = RpParams {
            metric: Metric::from_name(&f.metric).expect("checked"),
            ..spec.rp
        };
        spec.bins = f.bins;
        spec.validate().context("features")?;
        if f.channels == 0 {
            spec.transforms.clear();
            spec.transforms.push(Transform::Rp).ok();
            spec.projections.clear();
            spec.projections.push(Projection::Xyz).ok();
        }
        Ok(spec)
    }

    /// The dataset root: `data.root`, else `$MAGLOC_DATA`, else `../shared/data`.
    pub fn data_root(&self) -> PathBuf {
        self.data
            .root
            .clone()
            .or_else(|| std::env::var_os("MAGLOC_DATA").map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from("../shared/data"))
    }

    /// The training and test recordings.
    ///
    /// # Errors
    /// An unreadable folder, or a pattern that matches nothing.
    pub fn split(&self) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
        let dir = self.data_root().join(&self.data.dir);
        let matching = |patterns: &[String]| -> Result<Vec<PathBuf>> {
            let mut out = Vec::new();
            for p in patterns {
                let (sub, file) = match p.rsplit_once('/') {
                    Some((s, f)) => (dir.join(s), f.to_string()),
                    None => (dir.clone(), p.clone()),
                };
                let mut found: Vec<PathBuf> = std::fs::read_dir(&sub)
                    .with_context(|| format!("reading {}", sub.display()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|path| {
                        path.file_name()
                            .is_some_and(|n| glob_match(&file, &n.to_string_lossy()))
                    })
                    .collect();
                if found.is_empty() {
                    bail!("data: pattern {p:?} matches nothing in {}", sub.display());
                }
                found.sort();
                out.extend(found);
            }
            Ok(out)
        };
        let train = matching(&self.data.train)?;
        let test = match self.data.test_every {
            Some(n) if n > 0 => {
                let (mut tr, mut te) = (Vec::new(), Vec::new());
                for (i, p) in train.into_iter().enumerate() {
                    if (i + 1) % n == 0 {
                        te.push(p)
                    } else {
                        tr.push(p)
                    }
                }
                return Ok((tr, te));
            }
            Some(_) => bail!("data.test_every must be at least 1"),
            None => matching(&self.data.test)?,
        };
        if let Some(p) = train.iter().find(|p| test.contains(p)) {
            bail!("data: {} is in both train and test", p.display());
        }
        Ok((train, test))
    }
}

/// Shell-style matching of `*` and `?`.
pub fn glob_match(pattern: &str, name: &str) -> bool {
    fn rec(p: &[char], n: &[char]) -> bool {
        match (p.first(), n.first()) {
            (None, None) => true,
            (Some('*'), _) => rec(&p[1..], n) || (!n.is_empty() && rec(p, &n[1..])),
            (Some('?'), Some(_)) => rec(&p[1..], &n[1..]),
            (Some(a), Some(b)) if a == b => rec(&p[1..], &n[1..]),
            _ => false,
        }
    }
    let p: Vec<char> = pattern.chars().collect();
    let n: Vec<char> = name.chars().collect();
    rec(&p, &n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs() {
        assert!(glob_match("Trial0?_rep*.txt", "Trial01_rep03.txt"));
        assert!(!glob_match("Trial0?_rep*.txt", "Trial21_rep03.txt"));
        assert!(glob_match("*", ""));
    }
}

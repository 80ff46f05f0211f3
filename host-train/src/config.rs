//! Training configurations (`configs/*.toml`): which recordings, which
//! features, which model, how to train. Checked for consistency before any
//! work starts, with errors that name the field.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use magloc_shared::transforms::rp::RpParams;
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
    /// The optional sections ([`SECTIONS`]) this config takes at their
    /// defaults, on purpose: a section neither written nor named here is
    /// an error, so that a forgotten `[train]` is not trained with
    /// defaults unawares.
    #[serde(default)]
    pub defaults: Vec<String>,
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
    pub train: crate::config::TrainConfig,
    /// The path filter (`magloc pathfilter`, and the GRU fused with it).
    #[serde(default)]
    pub filter: crate::config::FilterConfig,
    /// The floor localiser's map and filter (`magloc localise`).
    #[serde(default)]
    pub floor: crate::floor::FloorConfig,
    /// The place filter's parameters set by hand; the others are chosen on
    /// the survey when its weight file is made (`placefilter::fit`). Optional: its defaults are what the
    /// fit starts from.
    #[serde(default)]
    pub places: PlaceConfig,
    /// The `[places]` fields the file sets (kept out of the fit).
    #[serde(skip)]
    pub places_set: Vec<String>,
    /// The building's floors (`[building]`, optional): written into the
    /// weight file (version 12), so that the barometer says the floor.
    #[serde(default)]
    pub building: Option<BuildingConfig>,
}

/// The building a survey's floor is in (`[building]` in a config): its
/// floors by number, and their levels: `levels_m`, one a floor, or
/// `floor_height_m` between any two (floor `f` at `f * floor_height_m`).
/// The survey's floor (its traces') must be among them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuildingConfig {
    /// The floors, by number upwards (a basement negative).
    pub floors: Vec<i16>,
    /// Floor to floor, metres (without `levels_m`).
    pub floor_height_m: Option<f32>,
    /// Each floor's level, metres, in the order of `floors`.
    pub levels_m: Option<Vec<f32>>,
    /// The building's other floors that have a survey: each floor's own
    /// config (relative to this one's folder), whose default localiser's
    /// map goes into this config's weight file beside its own (version
    /// 13, [`magloc_shared::format::weights::Storeys`]). A floor of
    /// `floors` with no config here has no map: the board carries the
    /// walker there by steps.
    #[serde(default)]
    pub maps: Vec<PathBuf>,
    /// Where the floors connect: stairs, lifts, escalators, each `[x, y]`
    /// in metres in this config's frame (its survey's ground truth's). At
    /// a floor change the board starts again at the one nearest its last
    /// position, within 10 m (weight file version 14,
    /// [`magloc_shared::format::weights::Connectors`]).
    #[serde(default)]
    pub connectors: Vec<[f32; 2]>,
}

impl BuildingConfig {
    /// The connectors, checked as the weight file checks them.
    ///
    /// # Errors
    /// Naming the field: more than the file holds, or a point not finite
    /// or beyond 1,000 km.
    pub fn connectors(&self) -> Result<Vec<[f32; 2]>> {
        use magloc_shared::format::weights::{Connectors, MAX_CONNECTORS};
        if self.connectors.len() > MAX_CONNECTORS {
            bail!(
                "building.connectors: {} points, the weight file holds at most {MAX_CONNECTORS}",
                self.connectors.len()
            );
        }
        for (k, p) in self.connectors.iter().enumerate() {
            let one = Connectors::encode(&[*p]);
            if !(Connectors { records: &one }).is_valid() {
                bail!("building.connectors[{k}]: {p:?} is not a point in metres (finite, within 1,000 km)");
            }
        }
        Ok(self.connectors.clone())
    }

    /// Each floor with its level.
    ///
    /// # Errors
    /// Naming the field: both or neither of `levels_m` and
    /// `floor_height_m`, levels not one a floor, or floors the weight file
    /// refuses (`magloc_shared::pipeline::baro::Floors::is_valid`: 1 to 16,
    /// numbers rising, levels finite and rising at least 1.5 m a floor).
    pub fn levels(&self) -> Result<Vec<(i16, f32)>> {
        use magloc_shared::pipeline::baro::{Floors, FloorsFault, MAX_FLOORS, MIN_FLOOR_M};
        let levels: Vec<f32> = match (&self.levels_m, self.floor_height_m) {
            (Some(l), None) => {
                if l.len() != self.floors.len() {
                    bail!(
                        "building.levels_m: {} levels for {} floors, one a floor",
                        l.len(),
                        self.floors.len()
                    );
                }
                l.clone()
            }
            (None, Some(h)) => {
                if !(h.is_finite() && (MIN_FLOOR_M..=50.0).contains(&h)) {
                    bail!("building.floor_height_m: {h} m, not from {MIN_FLOOR_M} to 50");
                }
                self.floors.iter().map(|&f| f32::from(f) * h).collect()
            }
            (Some(_), Some(_)) => {
                bail!("building: levels_m and floor_height_m both given: one or the other")
            }
            (None, None) => bail!("building: give levels_m (one a floor) or floor_height_m"),
        };
        let out: Vec<(i16, f32)> = self.floors.iter().copied().zip(levels).collect();
        let rec = Floors::encode(&out);
        match (Floors { records: &rec }).fault(None) {
            None => {}
            Some(FloorsFault::Count(n)) => {
                bail!("building.floors: {n} floors, not 1 to {MAX_FLOORS}")
            }
            Some(FloorsFault::Order(k)) => bail!(
                "building.floors: {} after {}: by number upwards",
                out[k].0,
                out[k - 1].0
            ),
            Some(FloorsFault::Rise(k)) => bail!(
                "building.levels_m: floor {} at {} m, floor {} at {} m: levels rise at least {MIN_FLOOR_M} m a floor",
                out[k - 1].0,
                out[k - 1].1,
                out[k].0,
                out[k].1
            ),
            Some(FloorsFault::Level(k)) => bail!(
                "building.levels_m: floor {} at {} m: a level not finite or beyond 1 km",
                out[k].0,
                out[k].1
            ),
            // Whole records, and no own floor asked for: not found here.
            Some(f @ (FloorsFault::Partial | FloorsFault::Own(_))) => bail!("building: {f:?}"),
        }
        Ok(out)
    }
}

fn default_model() -> crate::model::ModelConfig {
    crate::model::ModelConfig {
        kind: crate::model::ModelKind::Gru,
        conv: [8, 16],
        embedding: 64,
        hidden: 64,
        max_steps: 16,
        carry: false,
        restart: 0,
    }
}

/// Where the recordings are and how they split.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Data {
    /// `ipin`, `ilc`, `aalto` (raw recordings), `mlt` (traces written by
    /// `magloc import` or `magloc simulate`, read as they are), or `sim`
    /// (simulated with `seed`).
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
    /// by one robot, used by another) or `new-routes` (four walkers survey
    /// their own routes twice; the test walks take new routes through the
    /// same corridors, and one survey route backwards) or `building`
    /// (three floors, each surveyed by its own four walkers, twice; the
    /// test walks ride the lift between floors: [`crate::sim::building_protocol`]).
    #[serde(default)]
    pub sim: Option<String>,
    /// The floor whose survey a `building` simulation's config maps (0, 1
    /// or 2; 0 by default).
    #[serde(default)]
    pub sim_floor: Option<usize>,
    /// Play the validation recordings backwards
    /// ([`crate::import::OwnedTrace::played_backwards`]): the survey's
    /// corridors walked the other way, a protocol of its own.
    #[serde(default)]
    pub backwards: bool,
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

/// The sections a config may leave out, when its `defaults` names them.
pub const SECTIONS: [&str; 5] = ["features", "model", "train", "filter", "floor"];

impl Config {
    /// Reads and checks a config file.
    ///
    /// # Errors
    /// Unreadable file, TOML errors (with line and column), a section
    /// neither written nor named in `defaults`, inconsistent fields.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let table: toml::Table =
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        let mut cfg: Config =
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?;
        if let Some(toml::Value::Table(t)) = table.get("places") {
            cfg.places_set = t.keys().cloned().collect();
        }
        for d in &cfg.defaults {
            if !SECTIONS.contains(&d.as_str()) {
                bail!(
                    "{}: defaults names {d:?}, not an optional section (those are {})",
                    path.display(),
                    SECTIONS.join(", ")
                );
            }
            if table.contains_key(d) {
                bail!(
                    "{}: defaults names {d:?}, and the file has a [{d}] section too: one or the other",
                    path.display()
                );
            }
        }
        for sec in SECTIONS {
            if !table.contains_key(sec) && !cfg.defaults.iter().any(|d| d == sec) {
                bail!(
                    "{}: no [{sec}] section: write one, or take its defaults on purpose with `defaults = [\"{sec}\"]` (docs in host-train/src/config.rs)",
                    path.display()
                );
            }
        }
        cfg.check().with_context(|| format!("{}", path.display()))?;
        if let Some(b) = &cfg.building {
            b.levels().with_context(|| format!("{}", path.display()))?;
        }
        Ok(cfg)
    }

    /// Checks the fields against each other.
    ///
    /// # Errors
    /// The first inconsistency, naming the field.
    pub fn check(&self) -> Result<()> {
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
        let f = &self.features;
        if !(2..=magloc_shared::MAX_IMAGE_SIZE).contains(&f.image_size) {
            bail!(
                "features.image_size = {}: must be from 2 to {}",
                f.image_size,
                magloc_shared::MAX_IMAGE_SIZE
            );
        }
        if !(2..=magloc_shared::MAX_BINS).contains(&f.bins) {
            bail!(
                "features.bins = {}: must be from 2 to {}",
                f.bins,
                magloc_shared::MAX_BINS
            );
        }
        if !["mse", "mae", "huber"].contains(&self.train.loss.as_str()) {
            bail!(
                "train.loss = {:?}: must be \"mse\", \"mae\" or \"huber\"",
                self.train.loss
            );
        }
        self.filter.validate()?;
        self.places.validate()?;
        self.floor.validate()?;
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
        if self.data.format != "sim" && self.data.format != "mlt" {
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
        if self.model.restart == 1 || self.model.restart > 4096 {
            bail!(
                "model.restart = {}: 0 (none) or between 2 and 4096 windows",
                self.model.restart
            );
        }
        if self.model.restart > 0
            && (self.model.carry || self.model.kind != crate::model::ModelKind::Gru)
        {
            bail!("model.restart is for a GRU trained as the paper's (model.kind = \"gru\", model.carry = false)");
        }
        if self.train.epochs == 0 || self.train.batch == 0 {
            bail!("train.epochs and train.batch must be at least 1");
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

    /// Whether `other` reads the same recordings as this config (format,
    /// folder, simulator protocol and seed): a map or a calibration from it
    /// is of the same building.
    pub fn same_recordings(&self, other: &Config) -> bool {
        let (a, b) = (&self.data, &other.data);
        (&a.format, &a.dir, &a.sim, a.seed) == (&b.format, &b.dir, &b.sim, b.seed)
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

    /// Where the dataset keeps the floor plan of the config's floor (ILC's
    /// `floor_info.json` and `floor_image.png` beside its traces), if it does.
    pub fn floor_plan_dir(&self) -> Option<PathBuf> {
        crate::floor::floor_plan_dir(&self.data.format, &self.data_root().join(&self.data.dir))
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
    /// Standard deviation of a block's turn rate about its node's, rad/s
    /// (0: the field alone weighs; the map then keeps the layout of weight
    /// format versions 2 to 4).
    pub turn_sigma: f32,
    /// Blocks a turn rate is averaged over, the node's and the ones before
    /// it (1 to 8).
    pub turn_blocks: usize,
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
            turn_sigma: 0.15,
            turn_blocks: 3,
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
        if !(1..=magloc_shared::pipeline::pathfilter::MAX_TURN_BLOCKS).contains(&self.turn_blocks) {
            bail!(
                "filter.turn_blocks: must be from 1 to {}, is {}",
                magloc_shared::pipeline::pathfilter::MAX_TURN_BLOCKS,
                self.turn_blocks
            );
        }
        if !(self.turn_sigma.is_finite() && self.turn_sigma >= 0.0) {
            bail!(
                "filter.turn_sigma: must be 0 (off) or positive, is {}",
                self.turn_sigma
            );
        }
        Ok(())
    }
}

/// How to train.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Passes over the training windows.
    pub epochs: usize,
    /// Windows (FC) or sequences (GRU) per step.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: f64,
    /// `mse`, `mae` or `huber`.
    pub loss: String,
    /// Seed of initialisation, shuffling and noise.
    pub seed: u64,
    /// Probability of feeding the true previous position while training (GRU).
    pub p_teach: f64,
    /// Standard deviation of the start position's noise, metres (GRU; the
    /// paper's stand-in for a Wi-Fi fix).
    pub start_noise_m: f64,
    /// Standard deviation of an offset added to all previous positions of a
    /// training sequence, metres (GRU): it stands for the drift the model
    /// meets when it runs on its own predictions, and teaches it to correct
    /// towards what the field says. One sequence in five gets four times as much.
    #[serde(default = "default_prev_noise")]
    pub prev_noise_m: f64,
    /// Add every training trace walked backwards (data augmentation).
    #[serde(default)]
    pub reverse: bool,
}

fn default_prev_noise() -> f64 {
    2.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 30,
            batch: 32,
            lr: 1e-3,
            loss: "mse".into(),
            seed: 1,
            p_teach: 0.5,
            start_noise_m: 3.0,
            prev_noise_m: default_prev_noise(),
            reverse: false,
        }
    }
}

/// One `--set NAME=VALUE` override: the name and the TOML value.
///
/// # Errors
/// No `=`, or a value that is not TOML, naming the override.
pub fn parse_override(s: &str) -> Result<(String, toml::Value)> {
    let Some((k, v)) = s.split_once('=') else {
        bail!("--set {s:?}: expected NAME=VALUE");
    };
    let mut v: toml::Table =
        toml::from_str(&format!("v = {v}")).with_context(|| format!("--set {s:?}"))?;
    let v = v
        .remove("v")
        .with_context(|| format!("--set {s:?}: no value"))?;
    Ok((k.trim().to_string(), v))
}

/// The floor localiser's config with `--set NAME=VALUE` overrides
/// (`filter.NAME` for the particle filter's).
///
/// # Errors
/// A malformed override or an unknown field.
pub fn floor_with_overrides(
    cfg: &crate::floor::FloorConfig,
    set: &[String],
) -> Result<crate::floor::FloorConfig> {
    let mut table = toml::Table::try_from(cfg)?;
    for s in set {
        let (k, v) = parse_override(s)?;
        let k = k.as_str();
        let into = match k.strip_prefix("filter.") {
            Some(f) => match table.get_mut("filter") {
                Some(toml::Value::Table(ft)) => (ft, f),
                _ => bail!("--set {s:?}: no filter table"),
            },
            None => (&mut table, k),
        };
        into.0.insert(into.1.to_string(), v);
    }
    table.try_into().with_context(|| format!("--set {set:?}"))
}

/// The place filter's parameters (`[places]` in a config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlaceConfig {
    /// Metres between places along a walk, and the radius that pools
    /// visits into one place.
    pub spacing_m: f32,
    /// Visits this near a place another pass made join it, metres (at
    /// least the spacing).
    pub merge_m: f32,
    /// Readings per update.
    pub block: usize,
    /// Blocks a turn rate is averaged over (1 to 8).
    pub turn_blocks: usize,
    /// The walker's speed, m/s (0: the survey's own, distance over time).
    pub speed_mps: f32,
    /// Spread of the distance gone in a block, as a share of it.
    pub progress_spread: f32,
    /// Probability per block of turning round.
    pub p_turn_round: f32,
    /// Steps move the belief (their model fitted on the survey); off: the
    /// speed alone.
    pub steps: bool,
    /// Time constant of the speed followed from the steps, seconds.
    pub speed_tau_s: f32,
    /// Concentration of the steps' heading about a state's direction of
    /// travel (0: not weighed; needs `steps`).
    pub heading_kappa: f32,
    /// The off-map state's likelihood, a constant against a place's perfect
    /// match, added to `off_rel`'s share (both 0: no off-map state; needs
    /// `steps`).
    pub off_like: f32,
    /// The off-map state's likelihood as a share of the mean state's in
    /// each block (needs `steps`).
    pub off_rel: f32,
    /// Probability per block of leaving the map.
    pub p_leave: f32,
    /// Probability per block of coming back onto it.
    pub p_enter: f32,
    /// Spread of where the walker comes back about the off-map position,
    /// metres.
    pub enter_sigma_m: f32,
    /// Spread of the places about the steps' track per block, metres (0:
    /// not weighed).
    pub track_sigma_m: f32,
    /// Standard deviation of a place's standardised field.
    pub sigma: f32,
    /// Standard deviation of a block's averaged turn rate, rad/s.
    pub turn_sigma: f32,
    /// Standard deviation of the start position, metres.
    pub start_sigma_m: f32,
    /// Standard deviation of an external position fix, metres.
    pub fix_sigma_m: f32,
    /// The estimate averages the places this near the most probable one.
    pub mode_radius_m: f32,
    /// Where a state puts the walker on the way from its place to the next,
    /// 0 to 1 (0.5 halfway, 1 at the next place).
    pub state_at: f32,
    /// Time constant of the walk's field offset, seconds (0: none).
    pub bias_tau_s: f32,
    /// Largest offset followed, uT.
    pub bias_max: f32,
}

impl Default for PlaceConfig {
    fn default() -> Self {
        PlaceConfig {
            spacing_m: 0.5,
            merge_m: 1.0,
            block: 25,
            turn_blocks: 3,
            speed_mps: 0.0,
            progress_spread: 0.5,
            p_turn_round: 0.01,
            steps: true,
            speed_tau_s: 1.0,
            heading_kappa: 2.0,
            off_like: 0.0,
            off_rel: 1.0,
            p_leave: 0.01,
            p_enter: 0.05,
            enter_sigma_m: 3.0,
            track_sigma_m: 0.0,
            sigma: 0.7,
            turn_sigma: 0.15,
            start_sigma_m: 3.0,
            fix_sigma_m: 6.0,
            mode_radius_m: 4.0,
            state_at: 0.5,
            bias_tau_s: 30.0,
            bias_max: 8.0,
        }
    }
}

impl PlaceConfig {
    /// Refuses parameters the filter cannot run with, naming the field.
    ///
    /// # Errors
    /// The first field out of range.
    pub fn validate(&self) -> Result<()> {
        if self.block == 0 || self.block > usize::from(u16::MAX) {
            bail!(
                "places.block: 1 to {} readings, is {}",
                u16::MAX,
                self.block
            );
        }
        if !(1..=8).contains(&self.turn_blocks) {
            bail!("places.turn_blocks: 1 to 8, is {}", self.turn_blocks);
        }
        for (name, v) in [
            ("places.spacing_m", self.spacing_m),
            ("places.progress_spread", self.progress_spread),
            ("places.speed_tau_s", self.speed_tau_s),
            ("places.sigma", self.sigma),
            ("places.turn_sigma", self.turn_sigma),
            ("places.start_sigma_m", self.start_sigma_m),
            ("places.fix_sigma_m", self.fix_sigma_m),
            ("places.mode_radius_m", self.mode_radius_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name}: must be positive, is {v}");
            }
        }
        for (name, v) in [
            ("places.speed_mps", self.speed_mps),
            ("places.bias_tau_s", self.bias_tau_s),
            ("places.bias_max", self.bias_max),
            ("places.heading_kappa", self.heading_kappa),
            ("places.track_sigma_m", self.track_sigma_m),
            ("places.off_rel", self.off_rel),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                bail!("{name}: must be 0 or positive, is {v}");
            }
        }
        for (name, v) in [
            ("places.p_turn_round", self.p_turn_round),
            ("places.off_like", self.off_like),
            ("places.p_leave", self.p_leave),
            ("places.p_enter", self.p_enter),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                bail!("{name}: 0 to 1 (not 1), is {v}");
            }
        }
        if !(self.enter_sigma_m.is_finite() && self.enter_sigma_m > 0.0) {
            bail!(
                "places.enter_sigma_m: must be positive, is {}",
                self.enter_sigma_m
            );
        }
        let most = magloc_shared::pipeline::placefilter::MAX_OFF_REL;
        if self.off_rel > most {
            bail!("places.off_rel: at most {most}, is {}", self.off_rel);
        }
        if !(self.state_at.is_finite() && (0.0..=1.0).contains(&self.state_at)) {
            bail!("places.state_at: 0 to 1, is {}", self.state_at);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `configs/sim-tiny.toml` with `key = value` in `[section]` (the key
    /// replaced, or the section added), read as a file.
    fn read_with(section: &str, key: &str, value: &str) -> Result<Config> {
        let base = std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sim-tiny.toml"),
        )
        .unwrap();
        let header = format!("[{section}]");
        let mut text = String::new();
        let mut in_section = false;
        let mut done = false;
        for line in base.lines() {
            if line.starts_with('[') {
                in_section = line == header;
            }
            if in_section && line.split('=').next().is_some_and(|k| k.trim() == key) {
                text.push_str(&format!("{key} = {value}\n"));
                done = true;
            } else {
                text.push_str(line);
                text.push('\n');
            }
        }
        if !done {
            // An optional section the base takes at its defaults.
            let top = section.split('.').next().unwrap();
            text = text.replace(
                "defaults = [\"filter\", \"floor\"]",
                &format!(
                    "defaults = [{}]",
                    ["filter", "floor"]
                        .iter()
                        .filter(|s| **s != top)
                        .map(|s| format!("{s:?}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            );
            text.push_str(&format!("\n{header}\n{key} = {value}\n"));
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(&p, text).unwrap();
        Config::read(&p)
    }

    /// One bad value for every key of every section: each refused, the
    /// message naming the key.
    #[test]
    fn every_config_key_with_a_bad_value_is_refused_by_name() {
        let cases: &[(&str, &str, &str)] = &[
            ("data", "format", "\"nope\""),
            ("data", "rate", "0.0"),
            ("data", "rate", "nan"),
            ("data", "rate", "1e9"),
            ("features", "window_s", "-1.0"),
            ("features", "window_s", "inf"),
            ("features", "step_s", "nan"),
            ("features", "image_size", "6"),
            ("features", "image_size", "1000"),
            ("features", "channels", "5"),
            ("features", "metric", "\"nope\""),
            ("features", "bins", "1"),
            ("features", "bins", "1000"),
            ("features", "attitude", "\"nope\""),
            ("model", "kind", "\"nope\""),
            ("model", "conv", "[0, 8]"),
            ("model", "embedding", "0"),
            ("model", "hidden", "0"),
            ("model", "hidden", "5000"),
            ("model", "max_steps", "0"),
            ("train", "epochs", "0"),
            ("train", "batch", "0"),
            ("train", "lr", "-1.0"),
            ("train", "lr", "nan"),
            ("train", "loss", "\"nope\""),
            ("train", "p_teach", "2.0"),
            ("train", "start_noise_m", "nan"),
            ("train", "prev_noise_m", "-1.0"),
            ("filter", "block", "0"),
            ("filter", "sigma", "0.0"),
            ("filter", "moves", "[0.0, 0.0, 0.0, 0.0]"),
            ("filter", "p_jump", "1.0"),
            ("filter", "jump_radius_m", "nan"),
            ("filter", "start_sigma_m", "-1.0"),
            ("filter", "fix_sigma_m", "0.0"),
            ("filter", "mode_radius_m", "inf"),
            ("filter", "bias_tau_s", "-1.0"),
            ("filter", "bias_max", "nan"),
            ("floor", "localiser", "\"nope\""),
            ("floor", "field", "\"nope\""),
            ("floor", "cell_m", "0.0"),
            ("floor", "walk_cell_m", "nan"),
            ("floor", "length_m", "1e9"),
            ("floor", "coverage_m", "-1.0"),
            ("floor", "block", "0"),
            ("floor", "neighbours", "0"),
            ("floor", "max_field_bytes", "0"),
            ("floor.filter", "particles", "0"),
            ("floor.filter", "wall_weight", "2.0"),
            ("floor.filter", "step_noise", "nan"),
            ("floor.filter", "estimate_radius_m", "0.0"),
        ];
        let mut wrong = Vec::new();
        for (section, key, value) in cases {
            match read_with(section, key, value) {
                Ok(_) => wrong.push(format!("[{section}] {key} = {value}: accepted")),
                Err(e) => {
                    let m = format!("{e:#}");
                    if !m.contains(key) {
                        wrong.push(format!("[{section}] {key} = {value}: {m}"));
                    }
                }
            }
        }
        assert!(
            wrong.is_empty(),
            "{} of {}:\n{}",
            wrong.len(),
            cases.len(),
            wrong.join("\n")
        );
    }

    /// Seeded mutations of every checked-in config (a line dropped,
    /// duplicated, or its value replaced by a hostile one): each reads to a
    /// config that passes its checks or to an error naming the file, and
    /// never panics.
    #[test]
    fn mutated_configs_never_panic() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        let hostile = [
            "nan",
            "inf",
            "-inf",
            "-1",
            "0",
            "1e308",
            "18446744073709551616",
            "\"\"",
            "[]",
            "{}",
            "true",
            "\"nope\"",
            "[1e308, -1e308]",
            "-0.0",
        ];
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("m.toml");
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            rng as usize
        };
        let (mut ok, mut refused) = (0, 0);
        for round in 0..600 {
            let base = std::fs::read_to_string(&files[round % files.len()]).unwrap();
            let mut lines: Vec<String> = base.lines().map(String::from).collect();
            let i = next() % lines.len();
            match round % 3 {
                0 => {
                    lines.remove(i);
                }
                1 => {
                    let l = lines[i].clone();
                    lines.insert(i, l);
                }
                _ => {
                    if let Some((k, _)) = lines[i].split_once('=') {
                        lines[i] = format!("{k}= {}", hostile[next() % hostile.len()]);
                    }
                }
            }
            std::fs::write(&p, lines.join("\n")).unwrap();
            match Config::read(&p) {
                Ok(_) => ok += 1,
                Err(e) => {
                    assert!(format!("{e:#}").contains("m.toml"), "{e:#}");
                    refused += 1;
                }
            }
        }
        assert!(refused > 200, "only {refused} of 600 refused ({ok} read)");
    }

    #[test]
    fn globs() {
        assert!(glob_match("Trial0?_rep*.txt", "Trial01_rep03.txt"));
        assert!(!glob_match("Trial0?_rep*.txt", "Trial21_rep03.txt"));
        assert!(glob_match("*", ""));
    }
}

#[cfg(test)]
mod building_tests {
    use super::*;

    fn building(text: &str) -> Result<Vec<(i16, f32)>> {
        let b: BuildingConfig = toml::from_str(text)?;
        b.levels()
    }

    #[test]
    fn a_building_s_levels_come_from_its_height_or_its_list() {
        assert_eq!(
            building("floors = [-2, -1, 0]\nfloor_height_m = 3.5").unwrap(),
            [(-2, -7.0), (-1, -3.5), (0, 0.0)]
        );
        assert_eq!(
            building("floors = [0, 1]\nlevels_m = [0.0, 5.5]").unwrap(),
            [(0, 0.0), (1, 5.5)]
        );
        for (text, says) in [
            ("floors = [0, 1]", "give levels_m"),
            (
                "floors = [0, 1]\nfloor_height_m = 3.0\nlevels_m = [0.0, 3.0]",
                "both given",
            ),
            ("floors = [0, 1]\nlevels_m = [0.0]", "1 levels for 2 floors"),
            ("floors = [1, 0]\nfloor_height_m = 3.0", "by number upwards"),
            (
                "floors = [0, 1]\nlevels_m = [0.0, 1.0]",
                "rise at least 1.5 m",
            ),
            (
                "floors = [0, 1]\nfloor_height_m = 0.5",
                "floor_height_m: 0.5 m",
            ),
            ("floors = []\nfloor_height_m = 3.0", "0 floors"),
            ("floors = [0, 1]\nlevels_m = [0.0, 5000.0]", "beyond 1 km"),
        ] {
            let e = format!("{:#}", building(text).unwrap_err());
            assert!(e.contains(says), "{text}: {e}");
        }
        assert!(toml::from_str::<BuildingConfig>("floors = [0]\nheight = 3.0").is_err());
    }
}

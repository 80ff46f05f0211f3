//! Saved models, and predictions with them (`magloc predict`, `magloc eval`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::dataset::noisy_starts;
use crate::dataset::{AttitudeSource, Dataset, WindowSpec};
use crate::eval::Errors;
use crate::import::OwnedTrace;
use crate::model::{inputs, to_vec2, ModelMeta, Trained};
use crate::model::{FcNet, GruNet, ModelKind};
use crate::pathfilter::PathMap;

/// What `model.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SavedModel {
    /// The config's name.
    pub name: String,
    /// Network metadata.
    pub meta: ModelMeta,
    /// The feature spec the windows are made with.
    pub features: magloc_shared::FeatureSpec,
    /// Whether images are used (false: levels only).
    pub images: bool,
    /// Attitude for the world frame.
    pub attitude: AttitudeSource,
    /// Start-position noise, metres, and the seed it is drawn with.
    pub start_noise_m: f64,
    /// Seed.
    pub seed: u64,
    /// The geodetic origin of the training traces' local frame.
    pub origin: Option<magloc_shared::format::trace::Geodetic>,
    /// Sample rate of the traces it was trained on, Hz.
    pub rate: f64,
    /// Whether the training traces were in the world frame already (a robot's
    /// fixed mount): no attitude filter then.
    #[serde(default)]
    pub world_frame: bool,
    /// The training config, for calibrating the quantization on its
    /// training windows (`magloc export`).
    #[serde(default)]
    pub config: Option<crate::config::Config>,
    /// CRC-32 of `model.bpk` (the parameters), checked when the model is
    /// read: a `model.json` beside another training's parameters, or a
    /// damaged file, is refused, and so is a `model.json` without it.
    #[serde(default)]
    pub bpk_crc32: Option<u32>,
    /// Where its training recordings were made (absent in models saved
    /// before it: nothing to check a trace against).
    #[serde(default)]
    pub site: Option<crate::site::SiteInfo>,
}

impl SavedModel {
    /// What a network trained by `cfg` on the survey `tr` saves beside its
    /// parameters: `meta`, its windows' `features`, and the config's
    /// facts.
    ///
    /// # Errors
    /// The survey's site.
    pub fn of_training(
        cfg: &crate::config::Config,
        meta: ModelMeta,
        features: magloc_shared::FeatureSpec,
        tr: &[OwnedTrace],
    ) -> Result<Self> {
        Ok(SavedModel {
            name: cfg.name.clone(),
            meta,
            features,
            images: cfg.features.channels > 0,
            attitude: cfg.features.attitude,
            start_noise_m: cfg.train.start_noise_m,
            seed: cfg.train.seed,
            origin: tr.iter().find_map(|t| t.origin),
            rate: cfg.data.rate,
            world_frame: tr
                .iter()
                .all(|t| t.frame == magloc_shared::format::trace::Frame::World),
            config: Some(cfg.clone()),
            bpk_crc32: None,
            site: Some(crate::site::SiteInfo::of_survey(tr)?),
        })
    }
}

/// A loaded model.
pub struct Model {
    /// Metadata.
    pub saved: SavedModel,
    /// The network.
    pub net: Trained,
}

impl Model {
    /// Writes `model.json` and `model.bpk` into `dir`.
    ///
    /// # Errors
    /// I/O errors with the path.
    pub fn save(saved: &SavedModel, net: &Trained, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        // The parameters first (to a temporary name), so that model.json
        // can carry their CRC; then model.json, then the rename: a cut
        // anywhere leaves a pair that load refuses or the previous pair.
        let tmp = dir.join("model.bpk.tmp");
        let record = match net {
            Trained::Fc(n) | Trained::Landmarks(n) => n.clone().into_record(),
            Trained::Gru(n) => n.clone().into_record(),
        };
        record
            .save(&tmp)
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", tmp.display()))?;
        let bytes = std::fs::read(&tmp).with_context(|| format!("reading {}", tmp.display()))?;
        let mut saved = saved.clone();
        saved.bpk_crc32 = Some(magloc_shared::format::crc::crc32(&bytes));
        let json = serde_json::to_string_pretty(&saved)?;
        crate::atomic::write_atomically(&dir.join("model.json"), |w| {
            Ok(w.write_all(json.as_bytes())?)
        })?;
        std::fs::rename(&tmp, dir.join("model.bpk"))
            .with_context(|| format!("writing {}", dir.join("model.bpk").display()))?;
        Ok(())
    }

    /// Reads a model directory.
    ///
    /// # Errors
    /// Missing or malformed files, with their paths.
    pub fn load(dir: &Path) -> Result<Self> {
        if dir.is_file() {
            bail!(
                "{}: a file; this needs a model directory (model.json and model.bpk, from magloc train)",
                dir.display()
            );
        }
        if !dir.exists() {
            bail!("{}: no such model directory", dir.display());
        }
        let jp = dir.join("model.json");
        let text =
            std::fs::read_to_string(&jp).with_context(|| format!("reading {}", jp.display()))?;
        let saved: SavedModel =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", jp.display()))?;
        let bp = dir.join("model.bpk");
        {
            let want = saved.bpk_crc32.ok_or_else(|| {
                anyhow::anyhow!(
                    "{}: no bpk_crc32, so {} cannot be checked (saved by an older magloc, or edited): train it again",
                    jp.display(),
                    bp.display()
                )
            })?;
            let bytes = std::fs::read(&bp).with_context(|| format!("reading {}", bp.display()))?;
            let got = magloc_shared::format::crc::crc32(&bytes);
            if got != want {
                bail!(
                    "{}: CRC-32 {got:#010x}, {} says {want:#010x}: the parameters are of another training, or damaged",
                    bp.display(),
                    jp.display()
                );
            }
        }
        let record = burn::store::ModuleRecord::load(&bp)
            .map_err(|e| anyhow::anyhow!("reading {}: {e}", bp.display()))?;
        let device = Device::default();
        let m = &saved.meta;
        let net = match m.model.kind {
            ModelKind::Fc => {
                Trained::Fc(FcNet::new(&m.model, m.shape, 2, &device).load_record(record))
            }
            ModelKind::Gru => {
                Trained::Gru(GruNet::new(&m.model, m.shape, &device).load_record(record))
            }
            ModelKind::Landmarks => Trained::Landmarks(
                FcNet::new(&m.model, m.shape, m.landmarks.len(), &device).load_record(record),
            ),
        };
        Ok(Model { saved, net })
    }

    /// Positions for every window of `traces` (deployable mode). The GRU
    /// starts from each trace's first ground-truth position plus the model's
    /// start noise (fixed seed), or from `start`.
    ///
    /// # Errors
    /// A trace too short for one window, or a GRU trace with neither ground
    /// truth at its first window nor `start`.
    pub fn predict(
        &self,
        traces: &[OwnedTrace],
        start: Option<[f32; 2]>,
    ) -> Result<(Dataset, Vec<[f32; 2]>)> {
        self.predict_on(traces, start, None)
    }

    /// As [`Model::predict`], a CNN+GRU fused with the path filter on `map`
    /// ([`crate::inference::predict_fused`]).
    ///
    /// # Errors
    /// As [`Model::predict`]; a model that is not a CNN+GRU.
    pub fn predict_fused(
        &self,
        traces: &[OwnedTrace],
        start: Option<[f32; 2]>,
        map: &crate::pathfilter::PathMap,
    ) -> Result<(Dataset, Vec<[f32; 2]>)> {
        self.gru()?;
        self.predict_on(traces, start, Some(map))
    }

    /// The CNN+GRU, which the path filter fuses with.
    ///
    /// # Errors
    /// Another kind of model, named.
    pub fn gru(&self) -> Result<&crate::model::GruNet> {
        match &self.net {
            Trained::Gru(n) => Ok(n),
            _ => bail!(
                "{}: a {} model; the path filter fuses with a CNN+GRU",
                self.saved.name,
                self.saved.meta.model.kind
            ),
        }
    }

    fn predict_on(
        &self,
        traces: &[OwnedTrace],
        start: Option<[f32; 2]>,
        map: Option<&crate::pathfilter::PathMap>,
    ) -> Result<(Dataset, Vec<[f32; 2]>)> {
        let s = &self.saved;
        check_rate(traces, s.rate, "the model was trained at")?;
        // A levels-only model (`images = false`) ignores the images: its
        // input shape has no channels.
        let spec = WindowSpec {
            features: s.features.clone(),
            attitude: s.attitude,
        };
        let mut ds = Dataset::build_with(traces, &spec, false)?;
        if let Some(tw) = ds.traces.iter().find(|tw| tw.windows.is_empty()) {
            let t = traces.iter().find(|t| t.recording == tw.name);
            bail!(
                "{}: no position: {} readings, shorter than one window ({} readings)",
                tw.name,
                t.map_or(0, |t| t.samples.len()),
                s.features.window_len
            );
        }
        if start.is_none() && matches!(self.net, Trained::Gru(_)) {
            // The GRU starts at a trace's first ground-truth position: the
            // windows before it (the walker not yet at the first reference
            // point) are left out.
            ds = ds.from_first_truth();
        }
        let truth_targets: Vec<[f32; 2]> = ds.windows.iter().map(|w| w.target).collect();
        let mut noise = s.start_noise_m;
        if let Some(p) = start {
            // An explicit start: every trace begins there, without added noise.
            for tw in &ds.traces {
                if let Some(&i) = tw.windows.first() {
                    ds.windows[i].target = p;
                }
            }
            noise = 0.0;
        } else if matches!(self.net, Trained::Gru(_)) {
            for tw in &ds.traces {
                if let Some(&i) = tw.windows.first() {
                    if ds.windows[i].target[0].is_nan() {
                        bail!("{}: no ground truth at the first window to start from; give --start X,Y", tw.name);
                    }
                }
            }
        }
        let p = match (map, &self.net) {
            (Some(map), Trained::Gru(net)) => crate::inference::predict_fused(
                map,
                traces,
                net,
                &s.meta,
                &ds,
                noise,
                s.seed,
                &Device::default(),
            )?,
            _ => predict(
                &self.net,
                &s.meta,
                &ds,
                Deploy {
                    start_noise_m: noise,
                    seed: s.seed,
                    restart_from_truth: false,
                },
                &Device::default(),
            ),
        };
        for (w, t) in ds.windows.iter_mut().zip(truth_targets) {
            w.target = t;
        }
        Ok((ds, p))
    }
}

/// A quantized model: a weight file, run by `magloc-shared`'s pipeline
/// exactly as the board runs it.
pub struct QuantModel {
    /// Where it was read from.
    pub path: PathBuf,
    /// The weight file's bytes (the decoded weights borrow from them),
    /// without a signature trailer.
    pub bytes: Vec<u8>,
    /// The file as read: `bytes`, and its signature trailer when signed.
    pub file: Vec<u8>,
    /// The signed release and key, when signed (not verified here:
    /// `magloc verify` and the board verify).
    pub signed: Option<(u32, magloc_shared::format::signature::KeyId)>,
    /// The floor walks start on, where the file names the building's
    /// floors (None: the survey's); [`QuantModel::set_start_floor`].
    start_floor: Option<i16>,
}

/// Either kind of model `magloc predict` and `magloc eval` take.
pub enum AnyModel {
    /// A model directory from `magloc train` (burn, f32).
    Float(Box<Model>),
    /// A weight file from `magloc export` (int8, via `magloc-shared`).
    Int8(QuantModel),
}

impl AnyModel {
    /// A weight file when `path` is a file, a model directory otherwise.
    ///
    /// # Errors
    /// The loaders', naming the path.
    pub fn load(path: &Path) -> Result<Self> {
        if path.is_file() {
            Ok(AnyModel::Int8(QuantModel::load(path)?))
        } else {
            Ok(AnyModel::Float(Box::new(Model::load(path)?)))
        }
    }

    /// The model's name.
    pub fn name(&self) -> String {
        match self {
            AnyModel::Float(m) => m.saved.name.clone(),
            AnyModel::Int8(q) => q.weights().name.to_string(),
        }
    }

    /// The sample rate raw recordings are imported at, and the frame's origin.
    pub fn rate_and_origin(&self) -> (f64, Option<magloc_shared::format::trace::Geodetic>) {
        match self {
            AnyModel::Float(m) => (m.saved.rate, m.saved.origin),
            AnyModel::Int8(q) => {
                let w = q.weights();
                (w.sample_rate_hz as f64, w.origin)
            }
        }
    }

    /// The frame its positions are in and the site its map is of.
    pub fn frame(&self) -> crate::site::Frame {
        match self {
            AnyModel::Float(m) => crate::site::Frame {
                name: m.saved.name.clone(),
                origin: m.saved.origin,
                site: m.saved.site.clone(),
            },
            AnyModel::Int8(q) => q.frame(),
        }
    }

    /// Positions in the deployable mode (see [`Model::predict`] and
    /// [`QuantModel::predict`]).
    ///
    /// # Errors
    /// The predictors'.
    pub fn predict(
        &self,
        traces: &[OwnedTrace],
        start: Start,
        seed: Option<u64>,
    ) -> Result<(Dataset, Vec<[f32; 2]>)> {
        match self {
            AnyModel::Float(m) => m.predict(
                traces,
                match start {
                    Start::Noisy => None,
                    Start::At(p) => Some(p),
                    Start::Unknown => bail!(
                        "--no-start: a model directory's network needs a start; export a weight file with a path filter or a floor map"
                    ),
                },
            ),
            AnyModel::Int8(q) => q.predict(
                traces,
                start,
                DEFAULT_START_NOISE_M,
                seed.unwrap_or(DEFAULT_SEED),
            ),
        }
    }

    /// How the report names the mode.
    pub fn mode(&self) -> &'static str {
        match self {
            AnyModel::Float(_) => "deployable, float (start position with noise, then the model's own predictions)",
            AnyModel::Int8(q) if q.weights().place_map.is_some() => "deployable, the place filter via magloc-shared as on the board (places walkable both ways, steps; start position with noise)",
            AnyModel::Int8(q) if q.weights().floor_map.is_some() => "deployable, the floor localiser via magloc-shared as on the board (steps, walls and the field's map; from the first ground truth with noise)",
            AnyModel::Int8(q) if q.weights().path_map.is_some() && matches!(q.weights().head, magloc_shared::format::weights::Head::None) => "deployable, the path filter alone via magloc-shared as on the board (start position with noise)",
            AnyModel::Int8(q) if q.weights().path_map.is_some() => "deployable, int8 via magloc-shared as on the board, fused with the weight file's path filter map (start position with noise, then the fused estimates)",
            AnyModel::Int8(_) => "deployable, int8 via magloc-shared as on the board (start position with noise, then the model's own predictions)",
        }
    }
}

/// Refuses the first of `traces` sampled at another rate than `rate_hz`,
/// naming the trace and the rate (`whose`: "the weights expect", ...).
///
/// # Errors
/// That trace, with both rates.
pub fn check_rate(traces: &[OwnedTrace], rate_hz: f64, whose: &str) -> Result<()> {
    for t in traces {
        if (t.sample_rate_hz as f64 - rate_hz).abs() > 1e-3 {
            bail!(
                "{}: sampled at {} Hz, {whose} {rate_hz} Hz (import it with --rate {rate_hz})",
                t.recording,
                t.sample_rate_hz
            );
        }
    }
    Ok(())
}

/// Start-position noise of a weight file's GRU, metres (the paper's 3 m).
pub const DEFAULT_START_NOISE_M: f64 = 3.0;
/// Seed of that noise (the training configs' seed).
pub const DEFAULT_SEED: u64 = 1;

impl QuantModel {
    /// Reads and checks a weight file.
    ///
    /// # Errors
    /// I/O errors and the decoder's, naming the file.
    pub fn load(path: &Path) -> Result<Self> {
        let file = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        Self::from_file(path, file)
    }

    /// A weight file's bytes, signed or not, read from `path`.
    ///
    /// # Errors
    /// The decoder's, and a signature trailer that does not fit the file,
    /// naming `path`.
    pub fn from_file(path: &Path, file: Vec<u8>) -> Result<Self> {
        use magloc_shared::format::signature::{split, SignatureError};
        let (bytes, signed) = match split(&file) {
            Ok(s) => (s.body.to_vec(), Some((s.release, s.key))),
            Err(SignatureError::Unsigned) => (file.clone(), None),
            Err(e) => bail!("{}: {e}", path.display()),
        };
        // Decoded once, and checked against the host's buffers without
        // building a pipeline.
        let w = magloc_shared::format::weights::Weights::from_bytes(&bytes)
            .with_context(|| format!("{}", path.display()))?;
        magloc_shared::pipeline::locator::HostLocator::fits(&w)
            .with_context(|| format!("{}", path.display()))?;
        Ok(QuantModel {
            path: path.to_path_buf(),
            bytes,
            file,
            signed,
            start_floor: None,
        })
    }

    /// Walks start on floor `f` (`--start-floor`), one the file names.
    ///
    /// # Errors
    /// A file that names no floor `f`, saying which it names.
    pub fn set_start_floor(&mut self, f: i16) -> Result<()> {
        let named: Vec<i16> = self
            .weights()
            .floors
            .map(|fl| fl.iter().map(|(g, _)| g).collect())
            .unwrap_or_default();
        anyhow::ensure!(
            named.contains(&f),
            "--start-floor {f}: the weight file {} names {}; nothing run, nothing written",
            self.path.display(),
            if named.is_empty() {
                "no floors (its config has no [building])".to_string()
            } else {
                format!("the floors {named:?}")
            }
        );
        self.start_floor = Some(f);
        Ok(())
    }

    /// The floor walks start on, where set ([`QuantModel::set_start_floor`]).
    pub fn start_floor(&self) -> Option<i16> {
        self.start_floor
    }

    /// The decoded weights.
    pub fn weights(&self) -> magloc_shared::format::weights::Weights<'_> {
        magloc_shared::format::weights::Weights::from_bytes(&self.bytes).expect("checked by load")
    }

    /// The frame its positions are in and the site its map is of.
    pub fn frame(&self) -> crate::site::Frame {
        let w = self.weights();
        crate::site::Frame {
            name: w.name.to_string(),
            origin: w.origin,
            site: w.site.as_ref().map(crate::site::SiteInfo::of),
        }
    }

    /// Why the board cannot run this file (the buffer its map or network
    /// needs more of than the firmware holds, or a flash slot), or None
    /// when it can.
    pub fn board_misfit(&self) -> Option<String> {
        crate::fit::board_misfit(&self.weights(), self.file.len())
    }

    /// Runs every trace through a fresh [`magloc_shared::pipeline::locator::Locator`]
    /// from its first reading, or, for a GRU without `start`, from the
    /// first window that ends at a ground-truth position, which starts the
    /// GRU with `start_noise_m` of Gaussian noise (drawn as the float
    /// model's evaluation draws it, so both start from the same point).
    ///
    /// # Errors
    /// A trace at another sample rate than the weights', a GRU trace with
    /// no ground truth to start from and no `start`, or a trace that gives
    /// no position (what was dropped, counted).
    pub fn predict(
        &self,
        traces: &[OwnedTrace],
        start: Start,
        start_noise_m: f64,
        seed: u64,
    ) -> Result<(Dataset, Vec<[f32; 2]>)> {
        self.predict_with_gaps(traces, start, start_noise_m, seed, &[])
    }

    /// [`QuantModel::predict`] with readings lost: `gaps[i]` the runs of
    /// readings of trace `i` (counted from the first fed, as a board run's
    /// `lost FIRST+COUNT` lines count them) that are taken as readings the
    /// sensors did not give, as the board took them. Traces past the end of
    /// `gaps` lose none.
    ///
    /// # Errors
    /// As [`QuantModel::predict`].
    pub fn predict_with_gaps(
        &self,
        traces: &[OwnedTrace],
        start: Start,
        start_noise_m: f64,
        seed: u64,
        gaps: &[Vec<magloc_shared::board::contract::GapLine>],
    ) -> Result<(Dataset, Vec<[f32; 2]>)> {
        use magloc_shared::board::sensors::BAROMETER_RATE;
        use magloc_shared::board::sensors::{barometer_due, lps22hb, replayed, Settings};
        use magloc_shared::pipeline::locator::{HostLocator, Reading};
        let w = self.weights();
        let mut rng = crate::sim::rng::Rng::new(seed ^ 0x5eed);
        let mut ds = Dataset {
            windows: Vec::new(),
            traces: Vec::new(),
        };
        let mut pred = Vec::new();
        check_rate(traces, w.sample_rate_hz as f64, "the weights expect")?;
        for (ti, t) in traces.iter().enumerate() {
            let mut tw = crate::dataset::TraceWindows {
                name: t.recording.clone(),
                t0: t.t0,
                origin: t.origin,
                windows: Vec::new(),
            };
            let plan = StartPlan::of(t, &w, start, &mut rng, start_noise_m)?;
            let offset = plan.offset;
            let mut loc = Box::new(HostLocator::new(w.clone())?);
            if let Some(p) = plan.start {
                loc.set_start(p);
            }
            if plan.unknown {
                loc.clear_start();
            }
            if let Some(f) = self.start_floor.or(plan.floor) {
                // Checked by set_start_floor, or by the plan, against these
                // weights.
                anyhow::ensure!(loc.set_start_floor(f), "the weights name no floor {f}");
            }
            let mut refused = 0usize;
            // The board's checks: readings it would drop are dropped here too.
            let sensors = magloc_shared::pipeline::health::Sensors::of_trace(
                t.has_imu,
                t.mag_unit,
                w.alignment.is_some(),
            );
            let mut health =
                magloc_shared::pipeline::health::Health::new(w.features.window_len, sensors);
            let lost = gaps.get(ti).map_or(&[][..], |g| g.as_slice());
            for (k, s) in t.samples[offset..].iter().enumerate() {
                if lost.iter().any(|g| g.covers(k as u32)) {
                    health.missed(&mut loc);
                    continue;
                }
                // The barometer's pressure where the board's converts one
                // (at its rate, counted from the first reading fed), as its
                // driver reads it, before the reading.
                if let Some(p) = s.pressure {
                    if barometer_due(k as u32, t.sample_rate_hz, BAROMETER_RATE.hz()) {
                        loc.push_pressure(lps22hb::round_trip(p));
                    }
                }
                // What the board's drivers read for this sample (a trace in
                // another sensor's own unit, Aalto's Trivisio, is taken as it is).
                let raw = Reading {
                    acc: s.acc,
                    gyro: s.gyro,
                    mag: s.mag,
                };
                let r = replayed(&raw, sensors, Settings::BOARD);
                if !health.admit(&r, &mut loc) {
                    continue;
                }
                match loc.push(r) {
                    Ok(Some(fix)) => {
                        let _degraded = health.fix(fix.position);
                        let end = offset + k;
                        tw.windows.push(ds.windows.len());
                        ds.windows.push(crate::dataset::Window {
                            trace: ti,
                            end,
                            t: t.t0 + t.samples[end].t as f64,
                            target: t.samples[end].position.unwrap_or([f32::NAN; 2]),
                            images: Vec::new(),
                            levels: Vec::new(),
                            cues: [0.0; magloc_shared::pipeline::motion::CUES],
                            height_m: fix.height_m,
                            floor: fix.floor,
                            true_floor: t.samples[end].floor,
                            unmapped: fix.unmapped,
                        });
                        pred.push(fix.position);
                    }
                    Ok(None) => {}
                    Err(_) => refused += 1,
                }
            }
            if refused > 0 {
                eprintln!(
                    "warning: {}: {refused} readings refused (NaN or infinite); each restarted the window",
                    t.recording
                );
            }
            let b = loc.barometer();
            if b.refused > 0 {
                eprintln!(
                    "warning: {}: {} of {} pressures refused (not a number, or outside the barometer's 260 to 1260 hPa); the height goes on from the others",
                    t.recording,
                    b.refused,
                    b.refused + b.readings
                );
            }
            let c = health.counters;
            if tw.windows.is_empty() {
                bail!(
                    "{}: no position: of {} readings, {} dropped as implausible, {} as stuck, {refused} refused (NaN or infinite); a window needs {} readings in a row ({} window restarts)",
                    t.recording,
                    t.samples.len() - offset,
                    c.implausible,
                    c.stuck,
                    w.features.window_len,
                    c.restarts
                );
            }
            if c.stuck + c.implausible > 0 {
                eprintln!(
                    "warning: {}: {} readings dropped as stuck, {} as implausible ({} window restarts)",
                    t.recording, c.stuck, c.implausible, c.restarts
                );
            }
            ds.traces.push(tw);
        }
        Ok((ds, pred))
    }
}

/// Where a run starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// The recording's ground truth plus the start noise (the deployable
    /// mode; see [`StartPlan::of`]).
    Noisy,
    /// This position, as given (no noise).
    At([f32; 2]),
    /// No start at all (`--no-start`): a path filter begins uniform over
    /// its nodes, the floor localiser over the walkable area.
    Unknown,
}

impl Start {
    /// The start of `--start X,Y` / `--no-start`.
    pub fn of_args(start: Option<[f32; 2]>, no_start: bool) -> Self {
        match (start, no_start) {
            (_, true) => Start::Unknown,
            (Some(p), false) => Start::At(p),
            (None, false) => Start::Noisy,
        }
    }
}

/// Where a trace's run starts and from which position: for a GRU (or a path
/// filter alone) without an explicit start, at the first window that ends
/// at a ground-truth position, from that position plus Gaussian noise; for
/// the floor localiser, at the first reading, from the first ground truth
/// plus noise; otherwise at the first reading, from `start` (or the
/// weights' default), or from nowhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StartPlan {
    /// Readings skipped at the start of the trace.
    pub offset: usize,
    /// The start position, when one is set.
    pub start: Option<[f32; 2]>,
    /// No start at all: the pipeline's start is cleared.
    pub unknown: bool,
    /// The floor the walk starts on, with a start drawn about the ground
    /// truth's: the truth's floor there, where the weights name the
    /// building's floors and it is one of them (a start is a place and
    /// its floor; `--start-floor` sets it for every walk instead).
    pub floor: Option<i16>,
}

impl StartPlan {
    /// The plan for `t`; draws two normals from `rng` when it adds noise
    /// (the float evaluation draws the same, trace by trace).
    ///
    /// # Errors
    /// A GRU trace with no ground truth at any window's end and no `start`.
    pub fn of(
        t: &OwnedTrace,
        w: &magloc_shared::format::weights::Weights<'_>,
        start: Start,
        rng: &mut crate::sim::rng::Rng,
        start_noise_m: f64,
    ) -> Result<Self> {
        let mut plan = Self::of_place(t, w, start, rng, start_noise_m)?;
        if start == Start::Noisy && plan.start.is_some() {
            let named = |f: &i16| w.floors.is_some_and(|fl| fl.level_of(*f).is_some());
            plan.floor = t.samples[plan.offset..]
                .iter()
                .find_map(|s| s.floor)
                .filter(named);
        }
        Ok(plan)
    }

    fn of_place(
        t: &OwnedTrace,
        w: &magloc_shared::format::weights::Weights<'_>,
        start: Start,
        rng: &mut crate::sim::rng::Rng,
        start_noise_m: f64,
    ) -> Result<Self> {
        use magloc_shared::format::weights::Head;
        // No start runs the same stretch of the walk as a noisy one, from
        // nowhere: the walk, not what the recording holds before it (IPIN's
        // logs begin with the phone's calibration).
        let unknown = start == Start::Unknown;
        let plan = |offset, start| StartPlan {
            offset,
            start,
            unknown,
            floor: None,
        };
        if unknown && w.path_map.is_none() && w.floor_map.is_none() && w.place_map.is_none() {
            bail!(
                "--no-start: the weight file {} holds a network alone, with no path filter's map or floor map for a belief that begins everywhere; run it with a start (the default) or --start X,Y",
                w.name
            );
        }
        let mut noisy = |p: [f32; 2]| Some(rng.around(p, start_noise_m));
        if let Start::At(p) = start {
            return Ok(plan(0, Some(p)));
        }
        if w.floor_map.is_some() {
            if unknown {
                return Ok(plan(0, None));
            }
            let Some(p) = t.samples.iter().find_map(|s| s.position) else {
                bail!(
                    "{}: no ground truth to start from; give --start X,Y or --no-start",
                    t.recording
                );
            };
            return Ok(plan(0, noisy(p)));
        }
        // A place map starts its belief at the first window's end, with a
        // place recogniser too.
        let windowed = matches!(w.head, Head::Gru { .. } | Head::GruCarried { .. })
            || w.place_map.is_some()
            || (matches!(w.head, Head::None) && w.path_map.is_some());
        let (wl, step) = (w.features.window_len, w.features.step);
        let n = t.samples.len();
        if !windowed || n < wl {
            return Ok(plan(0, None));
        }
        let Some(e) = (wl - 1..n)
            .step_by(step)
            .find(|&e| t.samples[e].position.is_some())
        else {
            if unknown {
                return Ok(plan(0, None));
            }
            bail!(
                "{}: no ground truth at any window's end to start from; give --start X,Y",
                t.recording
            );
        };
        if unknown {
            return Ok(plan(e + 1 - wl, None));
        }
        let p = t.samples[e].position.expect("found");
        Ok(plan(e + 1 - wl, noisy(p)))
    }
}

/// Reads traces given as `.mlt` files, or raw recordings with `format`
/// (imported in the model's frame).
///
/// # Errors
/// The reader's or the importer's.
pub fn read_inputs(
    inputs: &[PathBuf],
    format: Option<crate::import::Format>,
    rate: f64,
    origin: Option<magloc_shared::format::trace::Geodetic>,
) -> Result<Vec<OwnedTrace>> {
    inputs
        .iter()
        .map(|p| match format {
            None => OwnedTrace::read(p),
            Some(f) => {
                let opts = crate::import::Options {
                    rate,
                    ..Default::default()
                };
                crate::import::parse(f, p, &opts)?
                    .to_trace(rate, origin)
                    .with_context(|| format!("{}", p.display()))
            }
        })
        .collect()
}

/// Writes `trace,t,x,y` (and `lat,lon` where the trace has an origin, and
/// `height_m`, the barometer's height above the walk's start, and
/// `floor` and `unmapped` (1 where the floor has no map and the position
/// is the steps' alone, else 0), where a window has a floor) for every
/// window.
///
/// # Errors
/// I/O errors with the path.
pub fn write_predictions(
    path: &Path,
    traces: &[OwnedTrace],
    ds: &Dataset,
    pred: &[[f32; 2]],
) -> Result<()> {
    crate::atomic::write_atomically(path, |w| {
        let geo = traces.iter().any(|t| t.origin.is_some());
        let height = ds.windows.iter().any(|w| w.height_m.is_some());
        let floor = ds.windows.iter().any(|w| w.floor.is_some());
        writeln!(
            w,
            "{}{}{}{}",
            if geo {
                "trace,t,x,y,lat,lon"
            } else {
                "trace,t,x,y"
            },
            if height { ",height_m" } else { "" },
            if floor { ",floor" } else { "" },
            if floor { ",unmapped" } else { "" }
        )?;
        for (win, p) in ds.windows.iter().zip(pred) {
            let t = &traces[win.trace];
            let mut line = format!("{},{:.4},{:.3},{:.3}", t.recording, win.t, p[0], p[1]);
            if geo {
                match t.origin {
                    Some(o) => {
                        let g = crate::geo::to_geodetic(o, p[0] as f64, p[1] as f64);
                        line.push_str(&format!(",{:.9},{:.9}", g.lat, g.lon));
                    }
                    None => line.push_str(",,"),
                }
            }
            if height {
                line.push(',');
                if let Some(h) = win.height_m {
                    line.push_str(&format!("{h:.3}"));
                }
            }
            if floor {
                line.push(',');
                if let Some(f) = win.floor {
                    line.push_str(&f.to_string());
                }
                line.push_str(if win.unmapped { ",1" } else { ",0" });
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    })
}

/// Error statistics per trace and overall, for windows with ground truth.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// The model's name.
    pub model: String,
    /// Mode of evaluation.
    pub mode: String,
    /// All windows.
    pub overall: Errors,
    /// By trace name.
    pub per_trace: Vec<(String, Errors)>,
    /// The floors said against the ground truth's, where both are known
    /// (left out of the JSON where none are).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub floors: Option<FloorShare>,
}

/// How often a run said the right floor, and its error there.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct FloorShare {
    /// Windows with a floor said and a ground-truth floor.
    pub scored: usize,
    /// Of those, on the right floor.
    pub right: usize,
    /// The mean position error over those on the right floor (with
    /// ground-truth positions), metres.
    pub error_on_right_m: f64,
    /// Of those on the right floor, where the weights have no map of it
    /// (the steps alone), and their mean error (0 where there are none).
    pub unmapped: usize,
    /// The mean error on the right floor where it has a map (as
    /// `error_on_right_m` where every floor has one), metres.
    pub error_on_mapped_m: f64,
    /// The mean error on the right floor where it has none, metres.
    pub error_on_unmapped_m: f64,
    /// Walks with a floor said and a ground-truth floor.
    pub walks: usize,
    /// Of those, the ones whose last such window is on the right floor.
    pub walks_right_at_end: usize,
    /// The walks that change floor: their windows on the right floor (with
    /// ground truth) before their first change, and the mean error there
    /// (0 and 0 where no walk changes floor).
    pub before_change: (usize, f64),
    /// The same from their first change on.
    pub after_change: (usize, f64),
}

impl FloorShare {
    /// The share on the right floor.
    pub fn share(&self) -> f64 {
        self.right as f64 / self.scored.max(1) as f64
    }

    /// The sentence the reports give: the share, the error on the right
    /// floor, and where some floors have no map, the error on each kind.
    pub fn sentence(&self, of: &str) -> String {
        let mut s = format!(
            "right floor at {} of {} {of} ({:.1}%); on it, a mean error of {:.2} m",
            self.right,
            self.scored,
            100.0 * self.share(),
            self.error_on_right_m
        );
        if self.unmapped > 0 {
            s.push_str(&format!(
                " ({:.2} m at {} on floors with a map, {:.2} m at {} on floors without one, by steps alone)",
                self.error_on_mapped_m,
                self.right - self.unmapped,
                self.error_on_unmapped_m,
                self.unmapped
            ));
        }
        if self.walks > 1 {
            s.push_str(&format!(
                "; the right floor at the walk's end in {} of {} walks",
                self.walks_right_at_end, self.walks
            ));
        }
        if self.after_change.0 > 0 {
            s.push_str(&format!(
                "; the walks that change floor, on the right one: {:.2} m before their first change ({} windows), {:.2} m from it on ({})",
                self.before_change.1, self.before_change.0, self.after_change.1, self.after_change.0
            ));
        }
        s
    }
}

/// The mean of `v` (0 for none).
fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

impl Report {
    /// Compares predictions with the ground truth.
    pub fn of(model: &str, ds: &Dataset, pred: &[[f32; 2]]) -> Self {
        // Window i's distance from the ground truth.
        let error = |i: usize| {
            let (p, t) = (pred[i], ds.windows[i].target);
            ((p[0] - t[0]) as f64).hypot((p[1] - t[1]) as f64)
        };
        let mut all = Vec::new();
        let mut per_trace = Vec::new();
        for tw in &ds.traces {
            let d: Vec<f64> = tw
                .windows
                .iter()
                .filter(|&&i| !ds.windows[i].target[0].is_nan())
                .map(|&i| error(i))
                .collect();
            all.extend(d.iter().copied());
            per_trace.push((tw.name.clone(), Errors::of_distances(&d)));
        }
        let (mut scored, mut right, mut unmapped) = (0, 0, 0);
        let (mut on_right, mut mapped, mut steps) = (Vec::new(), Vec::new(), Vec::new());
        for (i, w) in ds.windows.iter().enumerate() {
            let (Some(f), Some(t)) = (w.floor, w.true_floor) else {
                continue;
            };
            scored += 1;
            if f == t {
                right += 1;
                unmapped += usize::from(w.unmapped);
                if !w.target[0].is_nan() {
                    let e = error(i);
                    on_right.push(e);
                    if w.unmapped { &mut steps } else { &mut mapped }.push(e);
                }
            }
        }
        let (mut walks, mut walks_right_at_end) = (0, 0);
        let (mut before, mut after) = (Vec::new(), Vec::new());
        for tw in &ds.traces {
            // The walk's first floor: its first window's that has one (IPIN's
            // windows before the first reference point have none).
            let first = tw.windows.iter().find_map(|&i| ds.windows[i].true_floor);
            let changes = tw
                .windows
                .iter()
                .any(|&i| ds.windows[i].true_floor.is_some() && ds.windows[i].true_floor != first);
            let mut changed = false;
            for &i in tw.windows.iter().filter(|_| changes) {
                let w = &ds.windows[i];
                changed |= w.true_floor.is_some() && w.true_floor != first;
                if w.floor.is_some() && w.floor == w.true_floor && !w.target[0].is_nan() {
                    if changed { &mut after } else { &mut before }.push(error(i));
                }
            }
            let last = tw.windows.iter().rev().find_map(|&i| {
                let w = &ds.windows[i];
                Some(w.floor? == w.true_floor?)
            });
            if let Some(right) = last {
                walks += 1;
                walks_right_at_end += usize::from(right);
            }
        }
        let floors = (scored > 0).then(|| FloorShare {
            walks,
            walks_right_at_end,
            before_change: (before.len(), mean_of(&before)),
            after_change: (after.len(), mean_of(&after)),
            scored,
            right,
            error_on_right_m: mean_of(&on_right),
            unmapped,
            error_on_mapped_m: mean_of(&mapped),
            error_on_unmapped_m: mean_of(&steps),
        });
        Report {
            model: model.into(),
            mode: "deployable (start position with noise, then the model's own predictions)".into(),
            overall: Errors::of_distances(&all),
            per_trace,
            floors,
        }
    }

    /// A Markdown table.
    pub fn markdown(&self) -> String {
        let mut s = format!("Model `{}`, {}.\n\n| trace | windows | mean | median | p75 | p90 |\n|---|---:|---:|---:|---:|---:|\n", self.model, self.mode);
        for (name, e) in self
            .per_trace
            .iter()
            .map(|(n, e)| (n.as_str(), e))
            .chain([("all", &self.overall)])
        {
            s.push_str(&format!(
                "| {name} | {} | {:.2} m | {:.2} m | {:.2} m | {:.2} m |\n",
                e.n, e.mean, e.median, e.p75, e.p90
            ));
        }
        if let Some(f) = &self.floors {
            let line = f.sentence("windows");
            s.push_str(&format!("\nR{}.\n", &line[1..]));
        }
        s
    }
}

/// Where the deployable loop starts each trace, and what it feeds back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deploy {
    /// Metres of noise on each trace's first true position ([`noisy_starts`]).
    pub start_noise_m: f64,
    /// The noise's seed.
    pub seed: u64,
    /// Feed back the true previous positions instead of the model's own: a
    /// diagnostic only, never a result.
    pub restart_from_truth: bool,
}

/// Predictions in the deployable mode: only each trace's start is known
/// (with noise); every later step runs on the model's own predictions
/// (unless `deploy.restart_from_truth`).
pub fn predict(
    net: &Trained,
    meta: &ModelMeta,
    ds: &Dataset,
    deploy: Deploy,
    device: &Device,
) -> Vec<[f32; 2]> {
    let mut out = vec![[0.0f32; 2]; ds.windows.len()];
    match net {
        Trained::Fc(n) => {
            let all: Vec<usize> = (0..ds.windows.len()).collect();
            for chunk in all.chunks(256) {
                let (im, lv) = inputs(ds, chunk, meta, device);
                for (i, p) in chunk.iter().zip(to_vec2(n.forward(im, lv))) {
                    out[*i] = meta.denorm(p);
                }
            }
        }
        Trained::Landmarks(n) => {
            let all: Vec<usize> = (0..ds.windows.len()).collect();
            for chunk in all.chunks(256) {
                let (im, lv) = inputs(ds, chunk, meta, device);
                let classes = n.forward(im, lv).argmax(1).into_data();
                let classes: Vec<i64> = classes
                    .convert::<i64>()
                    .try_to_vec::<i64>()
                    .expect("int tensor");
                for (i, c) in chunk.iter().zip(classes) {
                    out[*i] = meta.landmarks[c as usize];
                }
            }
        }
        Trained::Gru(n) => {
            return predict_gru_with(n, meta, ds, deploy, device, |_, _, p| p);
        }
    }
    out
}

/// The GRU's deployable loop, with `feedback(trace, step, p)` turning the
/// network's prediction `p` at a trace's window `step` into the position
/// reported and fed back at the next step (the plain model returns `p`; the
/// path filter fuses it with its belief). `trace` indexes `ds.traces`; each
/// trace starts at its [`noisy_starts`] position.
pub fn predict_gru_with(
    n: &GruNet,
    meta: &ModelMeta,
    ds: &Dataset,
    deploy: Deploy,
    device: &Device,
    mut feedback: impl FnMut(usize, usize, [f32; 2]) -> [f32; 2],
) -> Vec<[f32; 2]> {
    let Deploy {
        start_noise_m,
        seed,
        restart_from_truth,
    } = deploy;
    let mut out = vec![[0.0f32; 2]; ds.windows.len()];
    let starts = noisy_starts(ds, start_noise_m, seed);
    for ((ti, tw), start) in ds.traces.iter().enumerate().zip(starts) {
        let idx = &tw.windows;
        let Some(start) = start else {
            continue;
        };
        let (im, lv) = inputs(ds, idx, meta, device);
        let emb = n.encoder.forward(im, lv); // [T, E]
        let e = meta.model.embedding;
        let mut preds: Vec<[f32; 2]> = Vec::with_capacity(idx.len());
        // The carried GRU's states, left by the last window.
        let mut state: Option<[Tensor<2>; 2]> = None;
        for t in 0..idx.len() {
            // The windows this step runs over: the carried GRU one, from its
            // states; the pair (as the re-run GRU) the older instance's; the
            // paper's GRU the last `max_steps`.
            let k = if meta.model.carry {
                1
            } else {
                match magloc_shared::pipeline::locator::pair_age(
                    t as u32,
                    meta.model.restart as u16,
                ) {
                    Some(age) => age as usize,
                    None => (t + 1).min(meta.model.max_steps),
                }
            };
            let first = t + 1 - k;
            let mut prev = Vec::with_capacity(k * 2);
            for j in first..=t {
                let p = if j == 0 {
                    start
                } else if restart_from_truth {
                    ds.windows[idx[j - 1]].target
                } else {
                    preds[j - 1]
                };
                prev.extend(meta.norm(p));
                prev.extend_from_slice(&ds.windows[idx[j]].cues[..meta.shape.cues]);
            }
            let seq = emb.clone().narrow(0, first, k).reshape([1, k, e]);
            let prev =
                Tensor::<3>::from_data(TensorData::new(prev, [1, k, 2 + meta.shape.cues]), device);
            let p = if meta.model.carry {
                let (out, h1, h2) = n.forward_carried(seq, prev, state.take());
                let h = meta.model.hidden;
                state = Some([h1.reshape([1, h]), h2.reshape([1, h])]);
                to_vec2(out.reshape([1, 2]))[0]
            } else {
                to_vec2(n.forward_embedded(seq, prev))[0]
            };
            preds.push(feedback(ti, t, meta.denorm(p)));
        }
        for (i, p) in idx.iter().zip(preds) {
            out[*i] = p;
        }
    }
    out
}

/// The CNN+GRU fused with the filter, in the deployable mode: at every
/// window the filter takes in the blocks up to the window's end, is weighed
/// by the network's prediction (`fix_sigma_m`), and its estimate is both
/// the answer and the previous position the network is fed next. Both start
/// at [`crate::dataset::noisy_starts`].
///
/// # Errors
/// An attitude a trace cannot give.
#[allow(clippy::too_many_arguments)]
pub fn predict_fused(
    map: &PathMap,
    traces: &[OwnedTrace],
    net: &crate::model::GruNet,
    meta: &crate::model::ModelMeta,
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
    device: &burn::tensor::Device,
) -> Result<Vec<[f32; 2]>> {
    fused_with(
        traces,
        net,
        meta,
        ds,
        start_noise_m,
        seed,
        device,
        |t, from, start| map.track(t, from, Some(start)),
        |tr, end, p| {
            tr.advance_to(end);
            tr.fix(p);
            tr.estimate()
        },
    )
}

/// The CNN+GRU in the deployable mode with a filter beside it: one tracker
/// a trace (`make(trace, first sample, start)`, made up front so that its
/// errors surface here, at the starts the GRU loop draws), and at every
/// window `step(tracker, window's end, network's position)` gives the
/// position reported and fed back.
#[allow(clippy::too_many_arguments)]
fn fused_with<T>(
    traces: &[OwnedTrace],
    net: &crate::model::GruNet,
    meta: &crate::model::ModelMeta,
    ds: &crate::dataset::Dataset,
    start_noise_m: f64,
    seed: u64,
    device: &burn::tensor::Device,
    mut make: impl FnMut(&OwnedTrace, usize, [f32; 2]) -> Result<T>,
    mut step: impl FnMut(&mut T, usize, [f32; 2]) -> [f32; 2],
) -> Result<Vec<[f32; 2]>> {
    let starts = crate::dataset::noisy_starts(ds, start_noise_m, seed);
    let mut trackers = Vec::with_capacity(ds.traces.len());
    for ((tw, t), start) in ds.traces.iter().zip(traces).zip(starts) {
        let from = tw.windows.first().map_or(0, |&i| ds.windows[i].end + 1);
        trackers.push(make(t, from, start.unwrap_or_default())?);
    }
    Ok(crate::inference::predict_gru_with(
        net,
        meta,
        ds,
        Deploy {
            start_noise_m,
            seed,
            restart_from_truth: false,
        },
        device,
        |ti, k, p| {
            step(
                &mut trackers[ti],
                ds.windows[ds.traces[ti].windows[k]].end,
                p,
            )
        },
    ))
}

/// The floor localiser fused with a float CNN+GRU at every window of `ds`
/// (built from `traces`): each window's GRU position weighs the particles
/// (a Gaussian of `sigma_m`; `None`: not at all, the filter alone on the
/// same windows and starts) and the filter's estimate is the position
/// reported and fed back to the GRU. The filter starts at the first
/// window's end, where the GRU's noisy start is.
///
/// # Errors
/// The trackers'.
#[allow(clippy::too_many_arguments)]
pub fn predict_floor_fused(
    floor: &crate::floor::Floor,
    traces: &[OwnedTrace],
    net: &crate::model::GruNet,
    meta: &crate::model::ModelMeta,
    ds: &crate::dataset::Dataset,
    attitude: crate::dataset::AttitudeSource,
    start_noise_m: f64,
    seed: u64,
    sigma_m: Option<f32>,
) -> Result<Vec<[f32; 2]>> {
    fused_with(
        traces,
        net,
        meta,
        ds,
        start_noise_m,
        seed,
        &burn::tensor::Device::default(),
        |t, from, start| {
            crate::floor::FloorTracker::new(floor, t, attitude, from, Some(start), seed as u32)
        },
        |tr, end, p| {
            tr.advance_to(end);
            if let Some(s) = sigma_m {
                tr.fix(p, s);
            }
            tr.estimate()
        },
    )
}

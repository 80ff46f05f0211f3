//! `magloc export`: a trained model -> calibration -> int8 -> a weight file;
//! or, without a model, a config's default localiser (chosen on the
//! survey, or its `[floor] localiser`, or `--localiser`) as a weight file
//! with no network.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context as _;

use crate::dataset::{Dataset, WindowSpec};
use crate::import::OwnedTrace;
use crate::inference::Model;

/// What to export (`magloc export`'s arguments).
#[derive(Debug, Clone, clap::Args)]
pub struct ExportOptions {
    /// Model directory (from magloc train). Without one, the config's
    /// default localiser alone (chosen on the survey; see `--localiser`).
    #[arg(long, required_unless_present = "config")]
    pub model: Option<PathBuf>,
    /// Training config to calibrate on (default: the one stored with the
    /// model); without --model, the config whose survey makes the map.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Training windows to calibrate on (evenly spread).
    #[arg(long, default_value_t = 2000, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1_000_000))]
    pub windows: usize,
    /// Weight file to write (.mlw).
    #[arg(long)]
    pub output: PathBuf,
    /// Add the path filter's map, built from the config's training
    /// recordings with its `[filter]` parameters: the board then fuses
    /// the network with it.
    #[arg(long)]
    pub path_filter: bool,
    /// Without --model: the localiser to write, whatever the config's
    /// `[floor] localiser` says (`auto`: chosen on the survey).
    #[arg(long, value_enum, conflicts_with_all = ["model", "path_filter"])]
    pub localiser: Option<crate::floor::Localiser>,
    /// Sign the file with this secret key (from magloc keygen): boards
    /// take only files signed by a key they trust.
    #[arg(long, requires = "release")]
    pub sign: Option<PathBuf>,
    /// The release number signed into the file (from 1; a board refuses a
    /// release lower than the highest it has confirmed).
    #[arg(long, requires = "sign", value_parser = clap::value_parser!(u32).range(1..))]
    pub release: Option<u32>,
    /// Write a file the board cannot hold (its map or network needs more
    /// than the firmware's buffers, or the file more than a flash slot):
    /// for the host alone. Without it such a file is an error.
    #[arg(long)]
    pub force: bool,
}

/// Quantizes a trained model into a weight file for the board (with the
/// path filter's map when `path_filter`), calibrated on up to `windows` of
/// the config's training windows; writes the file's summary to `summary`.
///
/// # Errors
/// The model's, the config's, the recordings', quantization's and the write's.
pub fn export(opts: &ExportOptions, summary: &mut dyn Write) -> anyhow::Result<()> {
    export_to(opts, summary).with_context(|| format!("{}: nothing written", opts.output.display()))
}

fn export_to(opts: &ExportOptions, summary: &mut dyn Write) -> anyhow::Result<()> {
    // The key is read first: a bad key costs no calibration.
    let signer = match (&opts.sign, opts.release) {
        (Some(k), Some(r)) => Some((crate::keys::SecretKey::read(k)?, r)),
        _ => None,
    };
    let signer = signer.as_ref();
    let Some(model) = opts.model.as_deref() else {
        let config = opts
            .config
            .as_deref()
            .ok_or_else(|| anyhow::anyhow!("give --model DIR or --config FILE"))?;
        let which = if opts.path_filter {
            Some(crate::floor::Localiser::Path)
        } else {
            opts.localiser
        };
        let (bytes, which) = localiser_file(config, which)?;
        writeln!(summary, "{which}")?;
        return write_and_summarise(&bytes, &opts.output, signer, opts.force, summary);
    };
    let (config, windows, output, path_filter) = (
        opts.config.as_deref(),
        opts.windows,
        opts.output.as_path(),
        opts.path_filter,
    );
    let m = Model::load(model)?;
    let cfg = match config {
        Some(p) => crate::config::Config::read(p)?,
        None => m.saved.config.clone().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: model.json does not carry its training config (trained by an older magloc); give --config FILE",
                model.display()
            )
        })?,
    };
    if let (Some(mc), Some(given)) = (&m.saved.config, config) {
        if !mc.same_recordings(&cfg) {
            anyhow::bail!(
                "--config {}: its recordings ({:?} in {:?}) are not the ones the model {} was trained on ({:?} in {:?}): calibration and the path filter's map must come from the model's building",
                given.display(),
                cfg.data.format,
                cfg.data.dir,
                model.display(),
                mc.data.format,
                mc.data.dir
            );
        }
    }
    let (tr, _) = crate::split::load_split(&cfg)?;
    let spec = WindowSpec {
        features: m.saved.features.clone(),
        attitude: m.saved.attitude,
    };
    let ds = Dataset::build(&tr, &spec)?;
    let ranges = crate::quantize::calibrate(&m, &ds, windows);
    eprintln!(
        "calibrated on {} of {} training windows: {ranges:?}",
        windows.min(ds.windows.len()),
        ds.windows.len()
    );
    let map = if path_filter {
        let pm = crate::pathfilter::PathMap::build(&tr, m.saved.attitude, cfg.filter)?;
        eprintln!(
            "path filter: {} nodes from {} training recordings",
            pm.len(),
            tr.len()
        );
        Some(pm)
    } else {
        None
    };
    let bytes = crate::quantize::export(&m, &ranges, map.as_ref().map(|p| p.view()))?;
    let site = crate::site::SiteInfo::of_survey(&tr)?.in_building(&cfg, &tr)?;
    let bytes = crate::site::stamp(&bytes, &site)?;
    write_and_summarise(&bytes, output, signer, opts.force, summary)
}

/// The default localiser of the config at `config` as a weight file with no
/// network: `localiser`, or else its `[floor] localiser` (`auto`: chosen
/// on the survey, [`crate::choose`]).
///
/// # Errors
/// The config's, the recordings', the map's.
pub fn export_localiser(
    config: &std::path::Path,
    localiser: Option<crate::floor::Localiser>,
) -> anyhow::Result<Vec<u8>> {
    Ok(localiser_file(config, localiser)?.0)
}

/// A localiser made from a survey, before it is written.
enum Made {
    Places(crate::placefilter::PlaceFilter),
    Path(crate::pathfilter::PathMap),
    Floor(crate::floor::Floor),
}

/// What a localiser's file takes from its survey besides the map: the
/// features, the rate, the origin, the mean position and the site.
struct Survey<'c> {
    cfg: &'c crate::config::Config,
    features: magloc_shared::FeatureSpec,
    rate: f32,
    origin: Option<magloc_shared::format::trace::Geodetic>,
    mean: [f32; 2],
    site: crate::site::SiteInfo,
}

impl<'c> Survey<'c> {
    /// The facts of `cfg`'s survey `tr`.
    ///
    /// # Errors
    /// The config's features, a survey without ground truth, its site.
    fn of(cfg: &'c crate::config::Config, tr: &[OwnedTrace]) -> anyhow::Result<Self> {
        let rate = tr
            .first()
            .map_or(cfg.data.rate as f32, |t| t.sample_rate_hz);
        let origin = tr.iter().find_map(|t| t.origin);
        let positions: Vec<[f32; 2]> = tr
            .iter()
            .flat_map(|t| t.samples.iter().filter_map(|s| s.position))
            .collect();
        anyhow::ensure!(
            !positions.is_empty(),
            "the survey has no ground truth to build a map from"
        );
        let n = positions.len() as f32;
        let mean = [
            positions.iter().map(|p| p[0]).sum::<f32>() / n,
            positions.iter().map(|p| p[1]).sum::<f32>() / n,
        ];
        Ok(Survey {
            cfg,
            features: cfg.feature_spec()?,
            rate,
            origin,
            mean,
            site: crate::site::SiteInfo::of_survey(tr)?.in_building(cfg, tr)?,
        })
    }

    /// The weight file of `m`.
    ///
    /// # Errors
    /// As [`crate::quantize::export_localiser`].
    fn file(&self, m: &Made) -> anyhow::Result<Vec<u8>> {
        use magloc_shared::pipeline::attitude::MahonyConfig;
        use magloc_shared::pipeline::floormap::PackedGrids;
        // A floor map's grids packed (version 13: the same lookups).
        let packed = match m {
            Made::Floor(fl) => PackedGrids::of(&fl.map()),
            _ => None,
        };
        let (pm, fm, place, mahony) = match m {
            Made::Places(pf) => (None, None, Some(pf.view()), MahonyConfig::default()),
            Made::Path(pm) => (Some(pm.view()), None, None, MahonyConfig::default()),
            Made::Floor(fl) => {
                let fm = match &packed {
                    Some(p) => p.view(fl.map()),
                    None => fl.map(),
                };
                (None, Some(fm), None, fl.mahony)
            }
        };
        crate::quantize::export_localiser(
            &self.cfg.name,
            self.rate,
            self.features.clone(),
            self.origin,
            self.mean,
            pm,
            fm,
            place,
            mahony,
        )
        .and_then(|b| crate::site::stamp(&b, &self.site))
    }

    /// Why the board cannot hold the file of `m` (None: it can).
    ///
    /// # Errors
    /// As [`Survey::file`].
    fn misfit(&self, m: &Made) -> anyhow::Result<Option<String>> {
        let bytes = self.file(m)?;
        let w = magloc_shared::format::weights::Weights::from_bytes(&bytes)
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(crate::fit::board_misfit(&w, bytes.len()))
    }
}

/// The weight file of the place filter `pf` made from `cfg`'s survey `tr`,
/// as `magloc export --config` writes it.
///
/// # Errors
/// The survey's facts, the encoding's.
pub fn place_file(
    cfg: &crate::config::Config,
    tr: &[OwnedTrace],
    pf: &crate::placefilter::PlaceFilter,
) -> anyhow::Result<Vec<u8>> {
    Survey::of(cfg, tr)?.file(&Made::Places(pf.clone()))
}

/// Why the board cannot hold a place filter made from `cfg`'s survey `tr`,
/// in the file `magloc export` would write (None: it can): what
/// [`crate::placefilter::fit`] asks of each map it tries. The survey's
/// facts are taken once, for every map asked about.
///
/// # Errors
/// As [`localiser_file`], when the survey's facts are taken.
pub fn place_misfit<'c>(
    cfg: &'c crate::config::Config,
    tr: &[OwnedTrace],
) -> anyhow::Result<impl Fn(&crate::placefilter::PlaceFilter) -> anyhow::Result<Option<String>> + 'c>
{
    let survey = Survey::of(cfg, tr)?;
    Ok(move |pf: &crate::placefilter::PlaceFilter| survey.misfit(&Made::Places(pf.clone())))
}

/// [`export_localiser`], with a line saying which localiser the file holds
/// and, where the survey chose it, each candidate's survey error.
///
/// # Errors
/// As [`export_localiser`].
pub fn localiser_file(
    config: &std::path::Path,
    localiser: Option<crate::floor::Localiser>,
) -> anyhow::Result<(Vec<u8>, String)> {
    let cfg = crate::config::Config::read(config)?;
    let (home, line) = floor_file(config, &cfg, localiser, None)?;
    let maps = cfg.building.as_ref().map_or(&[][..], |b| &b.maps[..]);
    if maps.is_empty() {
        return Ok((home, line));
    }
    let mut lines = vec![line];
    let mut files = Vec::new();
    let home_w = magloc_shared::format::weights::Weights::from_bytes(&home)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let floor_text = |f: Option<i16>| f.map_or("?".to_string(), |f| f.to_string());
    // Each floor and its bytes, for the summary.
    let mut floors = vec![format!(
        "{} ({} B)",
        floor_text(home_w.site.and_then(|s| s.floor)),
        home.len()
    )];
    let dir = config.parent().unwrap_or(std::path::Path::new(""));
    for m in maps {
        let path = dir.join(m);
        let other = crate::config::Config::read(&path)
            .with_context(|| format!("{}: building.maps", config.display()))?;
        anyhow::ensure!(
            other.building.as_ref().is_none_or(|b| b.maps.is_empty()),
            "{}: building.maps: {} names maps of its own; one config holds the building",
            config.display(),
            path.display()
        );
        // Every floor's map in the frame of this one's.
        let (bytes, line) = floor_file(&path, &other, localiser, home_w.origin)?;
        let mut w = magloc_shared::format::weights::Weights::from_bytes(&bytes)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        let floor = w.site.and_then(|s| s.floor);
        // What the board takes from the building's file on every floor
        // (it does not compare them: their comparison is 1.5 KB of its
        // code); each floor's attitude filter's gains are its own.
        for (differs, what) in [
            (
                std::mem::discriminant(&w.attitude) != std::mem::discriminant(&home_w.attitude),
                "an attitude filter",
            ),
            (w.calibration != home_w.calibration, "the calibration"),
            (w.alignment != home_w.alignment, "the alignment"),
        ] {
            anyhow::ensure!(
                !differs,
                "{}: building.maps: {} makes a file with other {what} than this config's; one building, one sensor's pipeline",
                config.display(),
                path.display()
            );
        }
        // The building's floors are the enclosing file's.
        w.floors = None;
        w.version = w.layout_version();
        let file = w.to_bytes().context("encoding a floor's map")?;
        floors.push(format!("{} ({} B)", floor_text(floor), file.len()));
        files.push(file);
        lines.push(format!("floor {}: {line}", floor_text(floor)));
    }
    let mut w = home_w;
    let packed = magloc_shared::format::weights::Storeys::encode(&files);
    w.storeys = Some(magloc_shared::format::weights::Storeys { files: &packed });
    w.version = w.layout_version();
    let out = w
        .to_bytes()
        .context("encoding the building's weight file")?;
    magloc_shared::format::weights::Weights::from_bytes(&out).map_err(|e| {
        anyhow::anyhow!(
            "{}: the building's floors do not go into one file: {e} (each floor's config must share this one's rate, features, kind of attitude filter and site)",
            config.display()
        )
    })?;
    lines.push(format!(
        "building: the maps of floors {} in one file; {}",
        floors.join(", "),
        match w.climb {
            Some(c) => format!(
                "steps on stairs from the barometer (the survey's climb rate on its floor: {:.3} m/s spread)",
                c.flat_sigma_mps
            ),
            None => "no steps on stairs (the survey has no pressure)".to_string(),
        }
    ));
    Ok((out, lines.join("\n")))
}

/// One floor's default localiser: [`localiser_file`] without the
/// building's other floors; its survey brought into the frame of
/// `origin` where given (another floor's, whose file this one's map
/// joins).
fn floor_file(
    config: &std::path::Path,
    cfg: &crate::config::Config,
    localiser: Option<crate::floor::Localiser>,
    origin: Option<magloc_shared::format::trace::Geodetic>,
) -> anyhow::Result<(Vec<u8>, String)> {
    use crate::floor::Localiser;
    let (mut tr, _) = crate::split::load_split(cfg)?;
    if let Some(to) = origin {
        for t in &mut tr {
            if let Some(from) = t.origin.filter(|o| *o != to) {
                crate::site::reproject(t, from, to);
            }
        }
    }
    let attitude = cfg.features.attitude;
    if let Some(w) = crate::workflow::survey::thin_places(cfg, &tr)
        .with_context(|| format!("{}", config.display()))?
    {
        eprintln!("{}: {w}", config.display());
    }
    let survey = Survey::of(cfg, &tr).with_context(|| format!("{}", config.display()))?;
    let plan = cfg.floor_plan_dir();
    let make = |l: Localiser| -> anyhow::Result<Made> {
        Ok(match l {
            Localiser::Places => {
                let started = std::time::Instant::now();
                let fits =
                    |pf: &crate::placefilter::PlaceFilter| survey.misfit(&Made::Places(pf.clone()));
                let (pc, line) = crate::placefilter::fit(
                    &tr,
                    attitude,
                    cfg.places,
                    &cfg.places_set,
                    false,
                    &fits,
                )?;
                eprintln!(
                    "place filter: ({:.0} s) {line}",
                    started.elapsed().as_secs_f64()
                );
                let pf = crate::placefilter::PlaceFilter::build(&tr, attitude, pc)?;
                eprintln!(
                    "place filter: {} places, {} states, {} B from {} survey recordings",
                    pf.places(),
                    pf.len(),
                    pf.stored_bytes(),
                    tr.len()
                );
                Made::Places(pf)
            }
            Localiser::Path => {
                let pm = crate::pathfilter::PathMap::build(&tr, attitude, cfg.filter)?;
                eprintln!(
                    "path filter: {} nodes from {} survey recordings",
                    pm.len(),
                    tr.len()
                );
                Made::Path(pm)
            }
            Localiser::Auto => anyhow::bail!("auto chooses a localiser; it is not one"),
            Localiser::Floor => {
                let fl = crate::floor::Floor::build(&tr, attitude, &cfg.floor, plan.as_deref())?;
                eprintln!(
                    "floor map from {} survey recordings: {}",
                    tr.len(),
                    fl.summary
                );
                Made::Floor(fl)
            }
        })
    };
    let file = |m: &Made| survey.file(m);
    let which = localiser.unwrap_or(cfg.floor.localiser);
    if which != Localiser::Auto {
        let bytes = file(&make(which)?)?;
        let how = if localiser.is_some() {
            "as given"
        } else {
            "as the config says"
        };
        return Ok((bytes, format!("localiser: {which} ({how})")));
    }
    // Chosen on the survey: every candidate that can be made and fits the
    // board, scored on the same folds.
    let folds = crate::choose::Folds::new(&tr, cfg.train.start_noise_m);
    let mut scored: Vec<(Localiser, Vec<u8>, f64)> = Vec::new();
    let mut lines = Vec::new();
    for l in [Localiser::Places, Localiser::Path, Localiser::Floor] {
        let made = match make(l) {
            Ok(m) => m,
            Err(e) => {
                lines.push(format!("{l}: not made ({e:#})"));
                continue;
            }
        };
        let bytes = file(&made)?;
        let w = magloc_shared::format::weights::Weights::from_bytes(&bytes)
            .map_err(|e| anyhow::anyhow!("{l}: {e}"))?;
        if let Some(why) = crate::fit::board_misfit(&w, bytes.len()) {
            lines.push(format!("{l}: does not fit the board ({why})"));
            continue;
        }
        let Some(folds) = &folds else {
            scored.push((l, bytes, f64::NAN));
            break;
        };
        let started = std::time::Instant::now();
        let error = match &made {
            Made::Places(pf) => {
                let pc = *pf.config();
                folds.error(|others| {
                    let m = crate::placefilter::PlaceFilter::build(others, attitude, pc)?;
                    Ok(Box::new(move |t, from, start, at| {
                        m.locate(t, from, start, at)
                    }))
                })
            }
            Made::Path(_) => folds.error(|others| {
                let m = crate::pathfilter::PathMap::build(others, attitude, cfg.filter)?;
                Ok(Box::new(move |t, from, start, at| {
                    crate::pathfilter::locate(&m, t, from, start, at)
                }))
            }),
            Made::Floor(fl) => folds.error(|others| {
                let m = crate::floor::Floor::build_like(
                    others,
                    attitude,
                    &cfg.floor,
                    plan.as_deref(),
                    fl,
                )?;
                Ok(Box::new(move |t, from, start, at| {
                    crate::floor::locate_at(&m, t, attitude, from, start, 1, at)
                }))
            }),
        };
        match error {
            Ok(e) => {
                eprintln!(
                    "{l}: survey error {e} ({:.0} s)",
                    started.elapsed().as_secs_f64()
                );
                lines.push(format!("{l} {e}"));
                scored.push((l, bytes, e.mean));
            }
            Err(e) => lines.push(format!("{l}: not scored ({e:#})")),
        }
    }
    // The first of the least (NaN, the one candidate of a survey too
    // small to score, stands alone).
    let best = scored
        .iter()
        .enumerate()
        .min_by(|a, b| a.1 .2.total_cmp(&b.1 .2).then(a.0.cmp(&b.0)))
        .map(|(i, _)| i)
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{}: no localiser could be made from the survey for the board: {} (--localiser L --force writes one for the host alone)",
                config.display(),
                lines.join("; ")
            )
        })?;
    let (l, bytes, _) = scored.swap_remove(best);
    let how = match &folds {
        Some(f) => format!(
            "chosen on the survey ({} folds, each located on a map of the others, as walked and backwards facing the way walked, from {} start draws): {}",
            f.len(),
            crate::choose::START_DRAWS,
            lines.join(", ")
        ),
        None => "fewer than two survey walks with ground truth: the first that could be made".to_string(),
    };
    Ok((bytes, format!("localiser: {l} {how}")))
}

/// Writes `bytes` to `output` (atomically; signed by `signer` for its
/// release when given) and its summary; a file the board cannot hold is
/// refused, nothing written, unless `force`.
fn write_and_summarise(
    bytes: &[u8],
    output: &std::path::Path,
    signer: Option<&(crate::keys::SecretKey, u32)>,
    force: bool,
    summary: &mut dyn Write,
) -> anyhow::Result<()> {
    let file = match signer {
        Some((key, release)) => key.sign(bytes, *release)?,
        None => bytes.to_vec(),
    };
    let w = magloc_shared::format::weights::Weights::from_bytes(bytes)
        .map_err(|e| anyhow::anyhow!("{}: {e}", output.display()))?;
    let misfit = crate::fit::board_misfit(&w, file.len());
    if let (Some(why), false) = (&misfit, force) {
        anyhow::bail!(
            "does not fit the board: {why} (a coarser [filter] block, a smaller survey or network makes one that does; --force writes it for the host alone)"
        );
    }
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    crate::atomic::write_atomically(output, |w| Ok(w.write_all(&file)?))?;
    if let Some((key, release)) = signer {
        writeln!(
            summary,
            "{}: signed by key {} for release {release}",
            output.display(),
            key.id()
        )?;
    }
    writeln!(
        summary,
        "{}: {} bytes ({:.1} KiB; weights, biases and scales {:.1} KiB, budget 128 KiB); {}",
        output.display(),
        bytes.len(),
        bytes.len() as f64 / 1024.0,
        w.parameter_bytes() as f64 / 1024.0,
        match misfit {
            None => "fits the board's buffers".to_string(),
            Some(e) => format!("does NOT fit the board (written with --force): {e}"),
        }
    )?;
    Ok(())
}

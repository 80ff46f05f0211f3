//! `magloc predict` and `magloc eval`: a model (fused with the path filter
//! when asked) on recordings, and what an evaluation writes.

use std::io::Write;

use crate::inference::{write_predictions, AnyModel, Report};

/// Refuses a path filter's map from config `cfg` (given as `option path`)
/// for a model trained on other recordings: the map must be of the model's
/// building.
///
/// # Errors
/// As said, naming the option, the config and the model.
pub fn map_of_the_models_building(
    saved: &crate::inference::SavedModel,
    cfg: &crate::config::Config,
    option: &str,
    path: &std::path::Path,
) -> anyhow::Result<()> {
    if let Some(mc) = &saved.config {
        if !mc.same_recordings(cfg) {
            anyhow::bail!(
                "{option} {}: its recordings ({:?} in {:?}) are not the ones the model {} was trained on ({:?} in {:?}): a path filter's map must be of the model's building",
                path.display(),
                cfg.data.format,
                cfg.data.dir,
                saved.name,
                mc.data.format,
                mc.data.dir
            );
        }
    }
    Ok(())
}

/// The model's predictions, fused with the path filter when `map` names a
/// config (its training recordings make the map); and the report's mode.
///
/// # Errors
/// The model's, the config's and the map's; a weight file with `map`.
pub fn predict_maybe_fused(
    m: &AnyModel,
    traces: &[crate::import::OwnedTrace],
    start: crate::inference::Start,
    map: Option<&std::path::Path>,
    seed: Option<u64>,
) -> anyhow::Result<(crate::dataset::Dataset, Vec<[f32; 2]>, String)> {
    let Some(config) = map else {
        let (ds, pred) = m.predict(traces, start, seed)?;
        return Ok((ds, pred, m.mode().into()));
    };
    let AnyModel::Float(f) = m else {
        anyhow::bail!(
            "--map: the path filter runs on the host with a model directory (from magloc train), not a weight file"
        );
    };
    let cfg = crate::config::Config::read(config)?;
    map_of_the_models_building(&f.saved, &cfg, "--map", config)?;
    let (train, _) = crate::split::load_split(&cfg)?;
    let pm = crate::pathfilter::PathMap::build(&train, cfg.features.attitude, cfg.filter)?;
    let start = match start {
        crate::inference::Start::Noisy => None,
        crate::inference::Start::At(p) => Some(p),
        crate::inference::Start::Unknown => anyhow::bail!("--no-start with --map: not built"),
    };
    let (ds, pred) = f.predict_fused(traces, start, &pm)?;
    Ok((
        ds,
        pred,
        format!(
            "deployable, float CNN+GRU fused with the path filter (map: {}'s training recordings; start position with noise, then the fused estimates)",
            cfg.name
        ),
    ))
}

/// What `eval` writes into `dir`: predictions.csv, report.json, report.md,
/// cdf.png and paths.png (over the floor's walkable cells when `floor` is
/// given); writes the Markdown table to `out`.
///
/// # Errors
/// No position at a ground-truth position, and the writes'.
// The evaluation's inputs and its labels, each needed; a struct would only
// rename them.
#[allow(clippy::too_many_arguments)]
pub fn write_evaluation(
    summary: &mut dyn Write,
    dir: &std::path::Path,
    traces: &[crate::import::OwnedTrace],
    ds: &crate::dataset::Dataset,
    pred: &[[f32; 2]],
    name: &str,
    mode: String,
    floor: Option<&magloc_shared::pipeline::floormap::FloorMap<'_>>,
) -> anyhow::Result<()> {
    // Nothing to evaluate is an error, not a report of 0 m.
    anyhow::ensure!(
        ds.windows.iter().any(|w| !w.target[0].is_nan()),
        "no position to evaluate: {} positions, none at a ground-truth position",
        pred.len()
    );
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("creating the output folder {}: {e}", dir.display()))?;
    write_predictions(&dir.join("predictions.csv"), traces, ds, pred)?;
    let mut report = Report::of(name, ds, pred);
    report.mode = mode;
    let json = serde_json::to_string_pretty(&report)?;
    crate::atomic::write_atomically(&dir.join("report.json"), |w| {
        Ok(w.write_all(json.as_bytes())?)
    })?;
    let md = report.markdown();
    crate::atomic::write_atomically(&dir.join("report.md"), |w| Ok(w.write_all(md.as_bytes())?))?;
    crate::plot::error_cdf(ds, pred, &dir.join("cdf.png"))?;
    let backdrop = floor.map_or(crate::plot::Backdrop::Blank, crate::plot::Backdrop::Floor);
    crate::plot::predicted_paths(ds, pred, backdrop, &dir.join("paths.png"))?;
    write!(summary, "{md}")?;
    Ok(())
}

/// The floor localiser's particles at four moments of `t` (its first
/// position, 10 s, half way, the end), from the pipeline itself (a
/// [`magloc_shared::pipeline::locator::HostLocator`] on the weight file,
/// started as `magloc predict` starts a first trace), for
/// [`crate::plot::hypotheses`].
///
/// # Errors
/// The start plan's and the pipeline's.
pub fn floor_moments(
    q: &crate::inference::QuantModel,
    t: &crate::import::OwnedTrace,
    start: crate::inference::Start,
) -> anyhow::Result<Vec<crate::plot::Moment>> {
    use magloc_shared::board::sensors::{round_trip, Settings};
    use magloc_shared::pipeline::locator::{HostLocator, Reading};
    let w = q.weights();
    let mut rng = crate::sim::rng::Rng::new(crate::inference::DEFAULT_SEED ^ 0x5eed);
    let plan = crate::inference::StartPlan::of(
        t,
        &w,
        start,
        &mut rng,
        crate::inference::DEFAULT_START_NOISE_M,
    )?;
    let mut loc = Box::new(HostLocator::new(w.clone())?);
    if let Some(p) = plan.start {
        loc.set_start(p);
    }
    if plan.unknown {
        loc.clear_start();
    }
    let step = w.features.step.max(1);
    let fixes = (t.samples.len() - plan.offset) / step;
    let ten = (10 * w.sample_rate_hz as usize / step).saturating_sub(1);
    let mut at = vec![
        0,
        ten.min(fixes.saturating_sub(1)),
        fixes / 2,
        fixes.saturating_sub(1),
    ];
    at.dedup();
    let mut out = Vec::new();
    let mut k = 0usize;
    for s in &t.samples[plan.offset..] {
        let r = round_trip(
            &Reading {
                acc: s.acc,
                gyro: s.gyro,
                mag: s.mag,
            },
            Settings::BOARD,
        );
        if let Ok(Some(fix)) = loc.push(r) {
            if at.contains(&k) {
                out.push((
                    s.t,
                    s.position.unwrap_or([f32::NAN; 2]),
                    fix.position,
                    loc.particles().collect(),
                ));
            }
            k += 1;
        }
    }
    Ok(out)
}

//! Loading a config's recordings, and training.

use anyhow::{Context, Result};

use crate::config::Config;
use crate::import::{self, Format, OwnedTrace};

/// The training and test traces of a config, imported in memory (one origin
/// for both, so that they share a frame).
///
/// # Errors
/// The split's or the importer's.
pub fn load_split(cfg: &Config) -> Result<(Vec<OwnedTrace>, Vec<OwnedTrace>)> {
    if cfg.data.format == "sim" {
        let sim = crate::sim::simulate(&crate::sim::Config {
            seed: cfg.data.seed.unwrap_or(1),
            ..Default::default()
        });
        let walks: Vec<OwnedTrace> = sim
            .traces
            .into_iter()
            .filter(|t| t.recording.starts_with("walk"))
            .collect();
        // The last pass over each route is the test.
        let (test, train): (Vec<_>, Vec<_>) = walks
            .into_iter()
            .partition(|t| t.recording.ends_with("rep03"));
        return Ok((train, test));
    }
    let format: Format = cfg.data.format.parse()?;
    let (train, test) = cfg.split()?;
    let opts = import::Options {
        rate: cfg.data.rate,
        ..Default::default()
    };
    let parse = |paths: &[std::path::PathBuf]| -> Result<Vec<import::Recording>> {
        paths
            .iter()
            .map(|p| import::parse(format, p, &opts))
            .collect()
    };
    let (tr, te) = (parse(&train)?, parse(&test)?);
    let origin = tr.iter().chain(&te).find_map(|r| r.default_origin());
    let to_traces = |recs: Vec<import::Recording>| -> Result<Vec<OwnedTrace>> {
        recs.into_iter()
            .map(|r| {
                r.to_trace(cfg.data.rate, origin)
                    .with_context(|| r.name.clone())
            })
            .collect()
    };
    Ok((to_traces(tr)?, to_traces(te)?))
}

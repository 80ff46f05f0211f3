//! A config's recordings, split into training and validation traces and
//! imported in memory.

use anyhow::{Context, Result};

use crate::config::Config;
use crate::import::{self, Format, OwnedTrace};

/// The training and test traces of a config, imported in memory (one origin
/// for both, so that they share a frame).
///
/// # Errors
/// The split's or the importer's.
pub fn load_split(cfg: &Config) -> Result<(Vec<OwnedTrace>, Vec<OwnedTrace>)> {
    if cfg.data.format == "sim" && cfg.data.sim.as_deref() == Some("robots") {
        let sim = crate::sim::simulate(&crate::sim::Config {
            seed: cfg.data.seed.unwrap_or(1),
            shared_route: true,
            ..Default::default()
        });
        let (mut train, mut test) = (Vec::new(), Vec::new());
        for t in sim.traces {
            match t.recording.as_str() {
                "robot00-rep01" | "robot00-rep02" => train.push(t),
                "robot01-rep03" => test.push(t),
                _ => {}
            }
        }
        return Ok((train, test));
    }
    if cfg.data.format == "sim" && cfg.data.sim.as_deref() == Some("new-routes") {
        return Ok(crate::sim::new_routes(cfg.data.seed.unwrap_or(1)));
    }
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

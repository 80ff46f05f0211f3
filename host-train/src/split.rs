//! A config's recordings, split into training and validation traces and
//! imported in memory.

use anyhow::{Context, Result};

use crate::config::Config;
use crate::import::{self, Format, OwnedTrace};

/// The training and test traces of a config, imported in memory (one origin
/// for both, so that they share a frame); the test traces played backwards
/// where `[data] backwards`.
///
/// # Errors
/// The split's or the importer's.
pub fn load_split(cfg: &Config) -> Result<(Vec<OwnedTrace>, Vec<OwnedTrace>)> {
    let (train, test) = load_split_as_recorded(cfg)?;
    if cfg.data.backwards {
        return Ok((
            train,
            test.iter().map(OwnedTrace::played_backwards).collect(),
        ));
    }
    Ok((train, test))
}

fn load_split_as_recorded(cfg: &Config) -> Result<(Vec<OwnedTrace>, Vec<OwnedTrace>)> {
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
    if cfg.data.format == "sim" && cfg.data.sim.as_deref() == Some("building") {
        let floor = cfg.data.sim_floor.unwrap_or(0);
        anyhow::ensure!(
            floor < crate::sim::BUILDING_FLOORS,
            "data.sim_floor: {floor}, the simulator's building has floors 0 to {}",
            crate::sim::BUILDING_FLOORS - 1
        );
        return Ok(crate::sim::building_protocol(
            cfg.data.seed.unwrap_or(1),
            floor,
        ));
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
    if cfg.data.format == "mlt" {
        // Traces already imported (`magloc import`, `magloc simulate`): read
        // as they are, at the config's rate, in one frame.
        let (train, test) = cfg.split()?;
        let read = |paths: &[std::path::PathBuf]| -> Result<Vec<OwnedTrace>> {
            paths
                .iter()
                .map(|p| {
                    let t = OwnedTrace::read(p)?;
                    if (f64::from(t.sample_rate_hz) - cfg.data.rate).abs() > 1e-3 {
                        anyhow::bail!(
                            "{}: sampled at {} Hz, the config's data.rate is {} Hz (import it with --rate {})",
                            p.display(),
                            t.sample_rate_hz,
                            cfg.data.rate,
                            cfg.data.rate
                        );
                    }
                    Ok(t)
                })
                .collect()
        };
        let (tr, te) = (read(&train)?, read(&test)?);
        let all: Vec<(&std::path::PathBuf, &OwnedTrace)> =
            train.iter().zip(&tr).chain(test.iter().zip(&te)).collect();
        if let Some(((pa, a), (pb, b))) = all.first().and_then(|first| {
            all.iter()
                .find(|(_, t)| t.origin != first.1.origin)
                .map(|other| (*first, *other))
        }) {
            anyhow::bail!(
                "{} and {}: traces in different frames (origins {:?} and {:?}); import them together, or with the same --origin",
                pa.display(),
                pb.display(),
                a.origin,
                b.origin
            );
        }
        return Ok((tr, te));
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

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(name: &str, rate: f32) -> OwnedTrace {
        let samples = (0..100)
            .map(|k| magloc_shared::format::trace::Sample {
                t: k as f32 / rate,
                acc: [0.0, 0.0, 9.8],
                gyro: [0.0; 3],
                mag: [20.0, 0.0, -40.0],
                orientation: None,
                position: Some([k as f32 * 0.02, 0.0]),
                pressure: None,
                floor: None,
            })
            .collect();
        crate::sim::sim_trace(name.into(), "test", f64::from(rate), samples)
    }

    fn config(dir: &std::path::Path) -> Config {
        let text = format!(
            "name = \"mlt\"\ndefaults = [\"features\", \"model\", \"train\", \"filter\", \"floor\"]\n[data]\nformat = \"mlt\"\nroot = {:?}\ndir = \".\"\ntrain = [\"*.mlt\"]\ntest_every = 3\nrate = 50.0\n",
            dir
        );
        let p = dir.join("c.toml");
        std::fs::write(&p, text).unwrap();
        Config::read(&p).unwrap()
    }

    #[test]
    fn a_config_reads_traces_and_refuses_another_rate_by_name() {
        let dir = tempfile::tempdir().unwrap();
        for n in ["a", "b", "c"] {
            trace(n, 50.0)
                .write(&dir.path().join(format!("{n}.mlt")))
                .unwrap();
        }
        let (train, test) = load_split(&config(dir.path())).unwrap();
        assert_eq!(
            (train.len(), test.len(), test[0].recording.as_str()),
            (2, 1, "c")
        );
        trace("d", 10.0).write(&dir.path().join("d.mlt")).unwrap();
        let e = format!("{:#}", load_split(&config(dir.path())).unwrap_err());
        assert!(e.contains("d.mlt") && e.contains("10 Hz"), "{e}");
    }
}

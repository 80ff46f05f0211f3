//! The argument groups and value parsers that several commands share.

use std::path::PathBuf;

use magloc_shared::format::trace::Geodetic;
use magloc_shared::Metric;
use magloc_train::import::Format;

/// The recordings a model runs on (`predict`, `eval`).
#[derive(clap::Args)]
pub struct Recordings {
    /// Traces, or raw recordings with --format.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Raw recording format (ipin, ilc, aalto).
    #[arg(long)]
    pub format: Option<Format>,
}

impl Recordings {
    /// The model at `model` (a model directory or a weight file) and these
    /// recordings, read at its sample rate in its frame.
    ///
    /// # Errors
    /// The model's and the recordings' read errors.
    pub fn read_for(
        &self,
        model: &std::path::Path,
    ) -> anyhow::Result<(
        magloc_train::inference::AnyModel,
        Vec<magloc_train::import::OwnedTrace>,
    )> {
        let m = magloc_train::inference::AnyModel::load(model)?;
        let (rate, origin) = m.rate_and_origin();
        let traces = magloc_train::inference::read_inputs(&self.input, self.format, rate, origin)?;
        Ok((m, traces))
    }
}

/// The path filter a float CNN+GRU is fused with (`predict`, `eval`).
#[derive(clap::Args)]
pub struct Fusion {
    /// Fuse a CNN+GRU with the path filter, its map built from this
    /// config's training recordings (the model's own config, as a rule).
    #[arg(long)]
    pub map: Option<PathBuf>,
}

pub(crate) fn parse_origin(s: &str) -> Result<Geodetic, String> {
    let (lat, lon) = s.split_once(',').ok_or("expected LAT,LON")?;
    let lat: f64 = lat
        .trim()
        .parse()
        .map_err(|_| format!("latitude {lat:?} is not a number"))?;
    let lon: f64 = lon
        .trim()
        .parse()
        .map_err(|_| format!("longitude {lon:?} is not a number"))?;
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        return Err(format!("{lat},{lon} is not a latitude,longitude"));
    }
    Ok(Geodetic { lat, lon })
}

pub(crate) fn parse_metric(s: &str) -> Result<Metric, String> {
    Metric::from_name(s).map_err(|_| {
        let names: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown metric {s:?} (expected one of {})",
            names.join(", ")
        )
    })
}

pub(crate) fn parse_xy(s: &str) -> Result<[f32; 2], String> {
    let (x, y) = s.split_once(',').ok_or("expected X,Y")?;
    let coordinate = |v: &str| -> Result<f32, String> {
        let c: f32 = v
            .trim()
            .parse()
            .map_err(|_| format!("{v:?} is not a number"))?;
        if c.is_finite() {
            Ok(c)
        } else {
            Err(format!("{v:?} is not a finite number of metres"))
        }
    };
    Ok([coordinate(x)?, coordinate(y)?])
}

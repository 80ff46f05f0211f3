//! The argument groups and value parsers that several commands share.

use anyhow::Context as _;
use std::path::PathBuf;

use magloc_shared::format::trace::Geodetic;
use magloc_shared::Metric;
use magloc_train::import::Format;

/// The recordings a model runs on (`predict`, `eval`).
#[derive(clap::Args)]
pub struct Recordings {
    /// Traces, or raw recordings with --format.
    #[arg(long, num_args = 1.., required_unless_present = "config")]
    pub input: Vec<PathBuf>,
    /// Raw recording format (ipin, ilc, aalto).
    #[arg(long)]
    pub format: Option<Format>,
    /// Instead of --input: the validation walks of this config (its split's
    /// test walks, as `magloc localise` and `magloc places --locate` take
    /// them: a simulator protocol's too).
    #[arg(long, conflicts_with_all = ["input", "format"])]
    pub config: Option<PathBuf>,
    /// Run traces from another site than the model's (another source, or
    /// an origin kilometres away) instead of refusing them.
    #[arg(long)]
    pub any_site: bool,
}

impl Recordings {
    /// The model at `model` (a model directory or a weight file) and these
    /// recordings, read at its sample rate and brought into its frame
    /// ([`magloc_train::site::into_frame`]; a trace from another site is
    /// refused by name unless `--any-site`). Warnings go to stderr.
    ///
    /// # Errors
    /// The model's and the recordings' read errors, and a trace from
    /// another site.
    pub fn read_for(
        &self,
        model: &std::path::Path,
    ) -> anyhow::Result<(
        magloc_train::inference::AnyModel,
        Vec<magloc_train::import::OwnedTrace>,
    )> {
        let m = magloc_train::inference::AnyModel::load(model)?;
        if let magloc_train::inference::AnyModel::Int8(q) = &m {
            if let Some(why) = q.board_misfit() {
                eprintln!(
                    "warning: {}: the board cannot run this file ({why}): these positions are the host's alone",
                    model.display()
                );
            }
        }
        let (rate, origin) = m.rate_and_origin();
        let traces = match &self.config {
            Some(c) => {
                let cfg = magloc_train::config::Config::read(c)?;
                let (_, mut test) = magloc_train::split::load_split(&cfg)?;
                magloc_train::inference::check_rate(&test, rate, "the weights expect")
                    .with_context(|| format!("{}'s validation walks", c.display()))?;
                into_frame_noted(&mut test, &m.frame(), self.any_site)?;
                test
            }
            None => read_for_frame(
                &self.input,
                self.format,
                rate,
                origin,
                &m.frame(),
                self.any_site,
            )?,
        };
        Ok((m, traces))
    }

    /// What names trace `k` of [`Recordings::read_for`]'s: its file, or its
    /// recording's name.
    pub fn name_of(&self, k: usize, t: &magloc_train::import::OwnedTrace) -> String {
        self.input
            .get(k)
            .map_or_else(|| t.recording.clone(), |p| p.display().to_string())
    }
}

/// Recordings read at `rate` (raw ones imported with `origin`) and brought
/// into `frame`, its warnings printed.
///
/// # Errors
/// As [`magloc_train::inference::read_inputs`] and
/// [`magloc_train::site::into_frame`].
pub fn read_for_frame(
    input: &[PathBuf],
    format: Option<Format>,
    rate: f64,
    origin: Option<Geodetic>,
    frame: &magloc_train::site::Frame,
    any_site: bool,
) -> anyhow::Result<Vec<magloc_train::import::OwnedTrace>> {
    let mut traces = magloc_train::inference::read_inputs(input, format, rate, origin)?;
    into_frame_noted(&mut traces, frame, any_site)?;
    Ok(traces)
}

/// [`magloc_train::site::into_frame`], its warnings and notes printed.
fn into_frame_noted(
    traces: &mut [magloc_train::import::OwnedTrace],
    frame: &magloc_train::site::Frame,
    any_site: bool,
) -> anyhow::Result<()> {
    for line in magloc_train::site::into_frame(traces, frame, any_site)? {
        eprintln!("{line}");
    }
    Ok(())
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
    use magloc_shared::limits::{LATITUDE_DEG, LONGITUDE_DEG};
    if !LATITUDE_DEG.contains(lat) || !LONGITUDE_DEG.contains(lon) {
        return Err(format!(
            "{lat},{lon} is not a latitude,longitude ({LATITUDE_DEG}, {LONGITUDE_DEG})"
        ));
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
        let r = magloc_shared::limits::POSITION_M;
        if r.contains(c as f64) {
            Ok(c)
        } else {
            Err(format!(
                "{v:?} is not a finite number of metres in a building's frame ({r})"
            ))
        }
    };
    Ok([coordinate(x)?, coordinate(y)?])
}

/// A value parser for a finite `f64` in `lo..=hi`: NaN, infinities and
/// values outside are refused with the range accepted.
pub(crate) fn f64_in(
    lo: f64,
    hi: f64,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("{s:?} is not a number (accepted: {lo} to {hi})"))?;
        if v.is_finite() && (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{s}: must be a finite number from {lo} to {hi}"))
        }
    }
}

/// [`f64_in`] for `f32` values.
pub(crate) fn f32_in(
    lo: f64,
    hi: f64,
) -> impl Fn(&str) -> Result<f32, String> + Clone + Send + Sync + 'static {
    let p = f64_in(lo, hi);
    move |s: &str| p(s).map(|v| v as f32)
}

/// A value parser for a `usize` in `lo..=hi`.
pub(crate) fn usize_in(
    lo: usize,
    hi: usize,
) -> impl Fn(&str) -> Result<usize, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v: usize = s
            .trim()
            .parse()
            .map_err(|_| format!("{s:?} is not a whole number (accepted: {lo} to {hi})"))?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(format!("{s}: must be from {lo} to {hi}"))
        }
    }
}

/// `--start-floor F` on `m`: a weight file that names its building's
/// floors, one of them `F` ([`magloc_train::inference::QuantModel::set_start_floor`]).
///
/// # Errors
/// A model directory (a network alone says no floor), or a file that
/// names no floor `F`.
pub fn set_start_floor(
    m: &mut magloc_train::inference::AnyModel,
    floor: Option<i16>,
) -> anyhow::Result<()> {
    match (m, floor) {
        (_, None) => Ok(()),
        (magloc_train::inference::AnyModel::Int8(q), Some(f)) => q.set_start_floor(f),
        (magloc_train::inference::AnyModel::Float(_), Some(f)) => anyhow::bail!(
            "--start-floor {f}: a model directory says no floor; give a weight file whose config names its building's floors"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranged_parsers_refuse_nan_infinity_and_out_of_range() {
        let f = f64_in(0.0, 10.0);
        assert_eq!(f("2.5"), Ok(2.5));
        for bad in [
            "nan", "NaN", "inf", "-inf", "1e309", "-0.5", "10.5", "x", "",
        ] {
            let e = f(bad).unwrap_err();
            assert!(
                e.contains("0 to 10") || e.contains("0 to 10)"),
                "{bad}: {e}"
            );
        }
        let u = usize_in(1, 64);
        assert_eq!(u("64"), Ok(64));
        for bad in ["0", "65", "-1", "1.5", "18446744073709551616"] {
            assert!(u(bad).unwrap_err().contains("1 to 64"), "{bad}");
        }
        assert_eq!(f32_in(-1.0, 1.0)("0.25"), Ok(0.25));
    }
}

//! `magloc images`: the image transforms on series from a CSV file.
//!
//! Each input line is one series (comma-separated numbers); each output line
//! is the `S x S` image of that series (PAA for `paa`: `S` values),
//! row-major, comma-separated, printed so that it parses back to the same
//! float. Every line is checked before anything is written; on any error
//! no output file is left behind.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use magloc_shared::transforms::gaf::{self, GafKind};
use magloc_shared::transforms::paa::{self, Segmentation};
use magloc_shared::transforms::rp::{self, RpParams};
use magloc_shared::{transforms::mtf, Metric, Real};

/// The transform to apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Recurrence plot.
    Rp,
    /// Gramian angular summation field.
    Gasf,
    /// Gramian angular difference field.
    Gadf,
    /// Markov transition field.
    Mtf,
    /// Piecewise aggregate approximation alone (`S` values a line).
    Paa,
}

impl std::str::FromStr for Method {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "rp" => Method::Rp,
            "gasf" => Method::Gasf,
            "gadf" => Method::Gadf,
            "mtf" => Method::Mtf,
            "paa" => Method::Paa,
            _ => bail!("unknown method {s:?} (expected rp, gasf, gadf, mtf or paa)"),
        })
    }
}

/// The float type the transforms run in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Precision {
    /// `f32`, what the board computes (bit-identical to it).
    F32,
    /// `f64`.
    #[default]
    F64,
}

impl std::str::FromStr for Precision {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            _ => bail!("unknown precision {s:?} (expected f32 or f64)"),
        }
    }
}

/// What `magloc images` was asked to do.
#[derive(Debug, Clone)]
pub struct Options {
    /// The transform.
    pub method: Method,
    /// Image side `S`.
    pub size: usize,
    /// RP distance.
    pub metric: Metric,
    /// RP time-delay embedding dimension.
    pub dimension: usize,
    /// RP time delay.
    pub time_delay: usize,
    /// MTF bins.
    pub bins: usize,
    /// PAA with overlapping segments (`paa` only).
    pub overlapping: bool,
    /// Float type.
    pub precision: Precision,
}

/// Parses one CSV line into numbers.
///
/// # Errors
/// An empty line, or a field that is not a finite number (named by its 1-based position).
pub fn parse_series(line: &str) -> Result<Vec<f64>> {
    let line = line.trim_end_matches(['\r', '\n']);
    if line.trim().is_empty() {
        bail!("empty line (expected comma-separated numbers)");
    }
    line.split(',')
        .enumerate()
        .map(|(i, f)| {
            let f = f.trim();
            match f.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(anyhow!("field {}: {f:?} is not a finite number", i + 1)),
                Err(_) => Err(anyhow!("field {}: {f:?} is not a number", i + 1)),
            }
        })
        .collect()
}

/// Applies the transform to one series; returns the flattened image.
///
/// # Errors
/// The transform's own error (a size larger than the series, bad bins, ...).
pub fn transform<F: Real>(opts: &Options, series: &[f64]) -> Result<Vec<F>> {
    let x: Vec<F> = series.iter().map(|&v| F::from_f64(v)).collect();
    if let Some(i) = x.iter().position(|v| !v.to_f64().is_finite()) {
        bail!(
            "field {}: {:?} does not fit the {} precision",
            i + 1,
            series[i],
            std::any::type_name::<F>()
        );
    }
    let s = opts.size;
    let mut out = vec![F::ZERO; s * s];
    let len = match opts.method {
        Method::Paa => {
            let mode = if opts.overlapping {
                Segmentation::Overlapping
            } else {
                Segmentation::Disjoint
            };
            paa::paa(&x, s, mode, &mut out)?;
            s
        }
        Method::Rp => {
            let p = RpParams {
                metric: opts.metric,
                dimension: opts.dimension,
                time_delay: opts.time_delay,
            };
            let side = rp::recurrence_plot(&x, s, &p, &mut out)?;
            side * side
        }
        Method::Gasf => {
            gaf::gramian_angular_field(&x, s, GafKind::Summation, &mut out)?;
            s * s
        }
        Method::Gadf => {
            gaf::gramian_angular_field(&x, s, GafKind::Difference, &mut out)?;
            s * s
        }
        Method::Mtf => {
            let mut scratch = vec![F::ZERO; x.len()];
            mtf::markov_transition_field(&x, s, opts.bins, &mut scratch, &mut out)?;
            s * s
        }
    };
    out.truncate(len);
    // Values near the type's limits overflow inside the transforms
    // (differences, squares): refused rather than written as inf or NaN.
    if out.iter().any(|v| !v.to_f64().is_finite()) {
        bail!(
            "the series' values are too large for the {} transform (an image cell overflows); scale them down",
            std::any::type_name::<F>()
        );
    }
    Ok(out)
}

fn format_line<F: Real>(values: &[F], line: &mut String) {
    line.clear();
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            line.push(',');
        }
        // `{:?}` of an f32/f64 is the shortest text that parses back to it.
        let _ = write!(line, "{v:?}");
    }
    line.push('\n');
}

/// Reads `input`, transforms every line, and writes `output` atomically.
/// Returns the number of series transformed.
///
/// # Errors
/// Unreadable input; a line that is empty, holds a non-number, or is too
/// short for the transform (the error names the file and the line); an
/// unwritable output. In every error case no output file is created and an
/// existing one is left as it was.
pub fn run(opts: &Options, input: &Path, output: &Path) -> Result<usize> {
    let text =
        std::fs::read_to_string(input).with_context(|| format!("reading {}", input.display()))?;
    if text.trim().is_empty() {
        bail!("{}: no series (the file is empty)", input.display());
    }
    let mut rendered = Vec::new();
    let mut buf = String::new();
    for (i, line) in text.lines().enumerate() {
        let at = || format!("{}:{}", input.display(), i + 1);
        let series = parse_series(line).with_context(at)?;
        match opts.precision {
            Precision::F32 => {
                format_line(&transform::<f32>(opts, &series).with_context(at)?, &mut buf)
            }
            Precision::F64 => {
                format_line(&transform::<f64>(opts, &series).with_context(at)?, &mut buf)
            }
        }
        rendered.push(buf.clone());
    }
    crate::atomic::write_atomically(output, |w| {
        for line in &rendered {
            w.write_all(line.as_bytes())
                .with_context(|| format!("writing {}", output.display()))?;
        }
        Ok(())
    })?;
    Ok(rendered.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_names_the_bad_field() {
        assert_eq!(parse_series("1, 2.5,-3e2").unwrap(), vec![1.0, 2.5, -300.0]);
        let e = parse_series("1,x,3").unwrap_err().to_string();
        assert!(e.contains("field 2") && e.contains("\"x\""), "{e}");
        assert!(parse_series("  ")
            .unwrap_err()
            .to_string()
            .contains("empty line"));
        assert!(parse_series("1,nan")
            .unwrap_err()
            .to_string()
            .contains("finite"));
        assert!(parse_series("1,,2")
            .unwrap_err()
            .to_string()
            .contains("field 2"));
    }
}

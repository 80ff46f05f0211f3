//! `magloc import`: real recordings to traces.
//!
//! Three formats: IPIN's GetSensorData logfiles ([`ipin`]), Indoor Location
//! Competition 2.0 traces ([`ilc`]) and the Aalto robot magnetometer CSVs
//! ([`aalto`]). Each importer parses a file into a [`Recording`] (raw
//! streams), which [`Recording::to_trace`] puts onto one clock
//! ([`resample`]).
//!
//! Malformed lines: by default a line of a record type the importer uses that
//! has too few fields or a field that is not a number is skipped and counted
//! (the summary names the first ones by line number); with `strict` the first
//! such line refuses the whole file. Either way a trace file is written whole
//! or not at all.

pub mod aalto;
pub mod ilc;
pub mod ipin;
pub mod recording;
pub mod resample;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

pub use recording::{Issues, Options, OwnedTrace, Recording, Unphysical};

/// A trace format to import.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// IPIN GetSensorData logfile.
    Ipin,
    /// Indoor Location Competition 2.0 trace.
    Ilc,
    /// Aalto robot CSVs (`N-mag.csv` with `N-time.csv`, `N-loc.csv` beside it).
    Aalto,
}

impl std::str::FromStr for Format {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "ipin" => Format::Ipin,
            "ilc" => Format::Ilc,
            "aalto" => Format::Aalto,
            _ => bail!("unknown format {s:?} (expected ipin, ilc or aalto)"),
        })
    }
}

/// Parses one file of `format`.
///
/// # Errors
/// The parser's.
pub fn parse(format: Format, path: &Path, opts: &Options) -> Result<Recording> {
    match format {
        Format::Ipin => ipin::parse(path, opts),
        Format::Ilc => ilc::parse(path, opts),
        Format::Aalto => aalto::parse(path, opts),
    }
}

/// What an import did with one file.
#[derive(Debug, Clone)]
pub struct Imported {
    /// The input.
    pub input: PathBuf,
    /// The trace written.
    pub output: PathBuf,
    /// The trace.
    pub trace: OwnedTrace,
    /// Skipped lines.
    pub issues: Issues,
}

/// Imports `inputs` into `out_dir`, one trace per recording, all in one
/// local frame (the first file's origin unless `opts.origin` is given).
/// Every input is parsed and resampled before anything is written.
///
/// # Errors
/// The first file that cannot be parsed or resampled (nothing is written
/// then), or an I/O error writing the traces.
pub fn import(
    format: Format,
    inputs: &[PathBuf],
    out_dir: &Path,
    opts: &Options,
) -> Result<Vec<Imported>> {
    let mut recordings = Vec::new();
    for input in inputs {
        recordings.push((input, parse(format, input, opts)?));
    }
    let origin = opts
        .origin
        .or_else(|| recordings.iter().find_map(|(_, r)| r.default_origin()));
    let mut done = Vec::new();
    for (input, rec) in recordings {
        let trace = rec
            .to_trace(opts.rate, origin)
            .with_context(|| format!("{}", input.display()))?;
        done.push(Imported {
            input: input.clone(),
            output: out_dir.join(format!("{}.mlt", rec.name)),
            trace,
            issues: rec.issues,
        });
    }
    // One output for each input: two recordings of one name (the same
    // file name in two folders) would overwrite each other.
    for (i, d) in done.iter().enumerate() {
        if let Some(e) = done[..i].iter().find(|e| e.output == d.output) {
            bail!(
                "{} and {} both become {}: import them into different --output folders; nothing written",
                e.input.display(),
                d.input.display(),
                d.output.display()
            );
        }
    }
    std::fs::create_dir_all(out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    for d in &done {
        d.trace.write(&d.output)?;
    }
    Ok(done)
}

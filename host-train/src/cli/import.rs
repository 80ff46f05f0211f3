//! `magloc import`: Import real recordings into traces (one .mlt file per
//! recording).

use super::args::f64_in;

use std::path::PathBuf;

use magloc_shared::format::trace::Geodetic;
use magloc_train::import::{self, Format};

use super::args::parse_origin;

/// The arguments of `magloc import` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// ipin (GetSensorData logfile), ilc (Indoor Location Competition 2.0), aalto (N-mag.csv).
    #[arg(long)]
    pub format: Format,
    /// Input files.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub output: PathBuf,
    /// Rate of the common clock, Hz.
    #[arg(long, default_value_t = 50.0, value_parser = f64_in(0.1, 1000.0))]
    pub rate: f64,
    /// Refuse a file at its first malformed line (default: skip and count).
    #[arg(long)]
    pub strict: bool,
    /// Origin LAT,LON of the local frame (default: first reference point, on a 0.001 degree grid).
    #[arg(long, value_parser = parse_origin)]
    pub origin: Option<Geodetic>,
    /// Use the uncalibrated magnetometer stream (ILC).
    #[arg(long)]
    pub uncalibrated_mag: bool,
    /// Also write each trace as CSV beside it.
    #[arg(long)]
    pub csv: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        format,
        input,
        output,
        rate,
        strict,
        origin,
        uncalibrated_mag,
        csv,
    } = args;
    run_import(
        format,
        &input,
        &output,
        rate,
        strict,
        origin,
        uncalibrated_mag,
        csv,
    )
}

#[allow(clippy::too_many_arguments)]
fn run_import(
    format: Format,
    inputs: &[PathBuf],
    out_dir: &std::path::Path,
    rate: f64,
    strict: bool,
    origin: Option<Geodetic>,
    uncalibrated_mag: bool,
    csv: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        rate.is_finite() && rate > 0.0,
        "--rate must be positive (got {rate})"
    );
    let opts = import::Options {
        rate,
        strict,
        origin,
        uncalibrated_mag,
    };
    for d in import::import(format, inputs, out_dir, &opts)? {
        if csv {
            d.trace.write_csv(&d.output.with_extension("csv"))?;
        }
        let s = &d.issues;
        eprintln!(
            "{} -> {}: {} samples, {:.1} s{}{}",
            d.input.display(),
            d.output.display(),
            d.trace.samples.len(),
            d.trace.samples.len() as f64 / d.trace.sample_rate_hz as f64,
            if s.skipped > 0 {
                format!(
                    ", {} malformed lines skipped ({})",
                    s.skipped,
                    s.examples.join("; ")
                )
            } else {
                String::new()
            },
            if s.out_of_order > 0 {
                format!(", {} out-of-order readings dropped", s.out_of_order)
            } else {
                String::new()
            },
        );
    }
    Ok(())
}

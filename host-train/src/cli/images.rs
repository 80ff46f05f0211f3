//! `magloc images`: Turn series (one per CSV line) into images (one per output
//! line, row-major).

use super::args::usize_in;

use std::path::PathBuf;

use magloc_shared::Metric;
use magloc_train::images::{self, Method, Precision};

use super::args::parse_metric;

/// The arguments of `magloc images` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// rp, gasf, gadf, mtf (or paa: the reduced series alone).
    #[arg(long)]
    pub method: Method,
    /// Image side S (at most 64, and at most the series length).
    #[arg(long, value_parser = usize_in(1, magloc_shared::MAX_IMAGE_SIZE))]
    pub size: usize,
    /// RP distance: euclidean, sqeuclidean, canberra, braycurtis, chebyshev, cityblock.
    #[arg(long, default_value = "canberra", value_parser = parse_metric)]
    pub metric: Metric,
    /// RP time-delay embedding dimension (pyts' `dimension`).
    #[arg(long, default_value_t = 1, value_parser = usize_in(1, magloc_shared::MAX_DIMENSION))]
    pub dimension: usize,
    /// RP time delay (pyts' `time_delay`).
    #[arg(long, default_value_t = 1, value_parser = usize_in(1, 1000))]
    pub time_delay: usize,
    /// MTF quantile bins Q.
    #[arg(long, default_value_t = 8, value_parser = usize_in(2, magloc_shared::MAX_BINS))]
    pub bins: usize,
    /// PAA with overlapping segments (paa only).
    #[arg(long)]
    pub overlapping: bool,
    /// Float type: f64, or f32 (what the board computes, bit for bit).
    #[arg(long, default_value = "f64")]
    pub precision: Precision,
    /// Input CSV: one series per line.
    #[arg(long)]
    pub input: PathBuf,
    /// Output CSV: one image per line; written whole or not at all.
    #[arg(long)]
    pub output: PathBuf,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let opts = images::Options {
        method: args.method,
        size: args.size,
        metric: args.metric,
        dimension: args.dimension,
        time_delay: args.time_delay,
        bins: args.bins,
        overlapping: args.overlapping,
        precision: args.precision,
    };
    images::run(&opts, &args.input, &args.output)
        .map(|n| eprintln!("{n} images -> {}", args.output.display()))
}

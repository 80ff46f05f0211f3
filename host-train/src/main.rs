//! `magloc`: the host tool of magloc.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use magloc_shared::Metric;
use magloc_train::images::{self, Method, Precision};

#[derive(Parser)]
#[command(
    name = "magloc",
    version,
    about = "Indoor positioning from the magnetic field: host tool"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Turn series (one per CSV line) into images (one per output line, row-major).
    Images {
        /// rp, gasf, gadf, mtf (or paa: the reduced series alone).
        #[arg(long)]
        method: Method,
        /// Image side S (at most 64, and at most the series length).
        #[arg(long)]
        size: usize,
        /// RP distance: euclidean, sqeuclidean, canberra, braycurtis, chebyshev, cityblock.
        #[arg(long, default_value = "canberra", value_parser = parse_metric)]
        metric: Metric,
        /// RP time-delay embedding dimension (pyts' `dimension`).
        #[arg(long, default_value_t = 1)]
        dimension: usize,
        /// RP time delay (pyts' `time_delay`).
        #[arg(long, default_value_t = 1)]
        time_delay: usize,
        /// MTF quantile bins Q.
        #[arg(long, default_value_t = 8)]
        bins: usize,
        /// PAA with overlapping segments (paa only).
        #[arg(long)]
        overlapping: bool,
        /// Float type: f64, or f32 (what the board computes, bit for bit).
        #[arg(long, default_value = "f64")]
        precision: Precision,
        /// Input CSV: one series per line.
        #[arg(long)]
        input: PathBuf,
        /// Output CSV: one image per line; written whole or not at all.
        #[arg(long)]
        output: PathBuf,
    },
}

fn parse_metric(s: &str) -> Result<Metric, String> {
    Metric::from_name(s).map_err(|_| {
        let names: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown metric {s:?} (expected one of {})",
            names.join(", ")
        )
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Images {
            method,
            size,
            metric,
            dimension,
            time_delay,
            bins,
            overlapping,
            precision,
            input,
            output,
        } => {
            let opts = images::Options {
                method,
                size,
                metric,
                dimension,
                time_delay,
                bins,
                overlapping,
                precision,
            };
            images::run(&opts, &input, &output)
                .map(|n| eprintln!("{n} images -> {}", output.display()))
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("magloc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

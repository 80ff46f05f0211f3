//! `magloc export`: Quantize a trained model to int8 (calibrated on its
//! training windows) and write the weight file the board and `magloc predict`
//! run.

use std::path::PathBuf;

/// The arguments of `magloc export` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Model directory (from magloc train).
    #[arg(long)]
    pub model: PathBuf,
    /// Training config to calibrate on (default: the one stored with the model).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Training windows to calibrate on (evenly spread).
    #[arg(long, default_value_t = 2000)]
    pub windows: usize,
    /// Weight file to write (.mlw).
    #[arg(long)]
    pub output: PathBuf,
    /// Add the path filter's map, built from the config's training
    /// recordings with its `[filter]` parameters: the board then fuses
    /// the network with it.
    #[arg(long)]
    pub path_filter: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        model,
        config,
        windows,
        output,
        path_filter,
    } = args;
    magloc_train::workflow::export::export(
        &magloc_train::workflow::export::ExportOptions {
            model,
            config,
            windows,
            output,
            path_filter,
        },
        &mut std::io::stdout().lock(),
    )
}
